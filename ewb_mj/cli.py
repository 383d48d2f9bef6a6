"""The ``ewb-mj`` command line.

Each subcommand lives in :mod:`ewb_mj.commands` and registers itself through
``register(subparsers)``. Bad input prints one line on stderr naming the
problem and exits with code 2 (no traceback, nothing written).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .commands.common import UsageError

__all__ = ["main", "COMMAND_MODULES"]

#: Subcommand modules, in the order ``ewb-mj --help`` lists them.
COMMAND_MODULES = (
    "ewb_mj.commands.params_cmd",
    "ewb_mj.commands.statics_cmd",
    "ewb_mj.commands.build_cmd",
    "ewb_mj.commands.validate_cmd",
    "ewb_mj.commands.design_cmd",
    "ewb_mj.commands.table_cmd",
    "ewb_mj.commands.view_cmd",
    "ewb_mj.commands.simulate_cmd",
    "ewb_mj.commands.figures_cmd",
    "ewb_mj.commands.sweep_cmd",
    "ewb_mj.commands.bench_cmd",
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ewb-mj", description="Electronic wedge brake simulation workbench (MuJoCo).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # a command module that is not part of this checkout
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        sys.stderr.write(f"ewb-mj {args.command}: error: {exc}\n")
        return 2
    except ValueError as exc:
        sys.stderr.write(f"ewb-mj {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"ewb-mj {args.command}: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
