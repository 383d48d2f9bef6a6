"""The ``ewb-mj`` command line.

Each subcommand lives in :mod:`ewb_mj.commands` and registers itself through
``register(subparsers)``. Bad input prints one line on stderr naming the
problem and exits with code 2 (no traceback, nothing written). A diverged
multibody simulation exits with code 3. SIGINT and SIGTERM stop a command
cleanly: they raise an exception in the main thread, so every atomic write in
progress removes its temporary file; the exit code is 128 + the signal number
(130, 143).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
from collections.abc import Iterator

from ewb_mj.cli.common import UsageError

__all__ = ["main", "COMMAND_MODULES", "Interrupted", "interrupt_signals"]

#: Subcommand modules, in the order ``ewb-mj --help`` lists them.
COMMAND_MODULES = (
    "ewb_mj.cli.params",
    "ewb_mj.cli.statics",
    "ewb_mj.cli.statics_table",
    "ewb_mj.cli.build",
    "ewb_mj.cli.validate",
    "ewb_mj.cli.design",
    "ewb_mj.cli.scenario_table",
    "ewb_mj.cli.view",
    "ewb_mj.cli.record_demo",
    "ewb_mj.cli.simulate",
    "ewb_mj.cli.compare",
    "ewb_mj.cli.figures",
    "ewb_mj.cli.sweep",
    "ewb_mj.cli.bench",
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


@contextlib.contextmanager
def interrupt_signals() -> Iterator[None]:
    """While inside, SIGINT and SIGTERM raise :class:`Interrupted` in the main thread (then restored).

    Outside the main thread (where Python cannot install handlers) it does nothing.
    """

    def handler(signum: int, frame) -> None:
        raise Interrupted(signum)

    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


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
    from ewb_mj.plants.divergence import SimulationDiverged

    if getattr(args, "uses_mujoco", True):
        from ewb_mj import tolerate_kernel_cache_errors
        from ewb_mj.plants.multibody import quiet_warnings

        tolerate_kernel_cache_errors()  # a full disk must not fail a run through numba's cache

        warnings = quiet_warnings()
    else:  # no MuJoCo in this command: do not pay for importing it
        warnings = contextlib.nullcontext()
    try:
        with interrupt_signals(), warnings:
            code = int(args.func(args) or 0)
            sys.stdout.flush()  # a closed pipe shows here, inside the handlers
            return code
    except UsageError as exc:
        sys.stderr.write(f"ewb-mj {args.command}: error: {exc}\n")
        return 2
    except SimulationDiverged as exc:
        sys.stderr.write(f"ewb-mj {args.command}: error: {exc}\n")
        return 3
    except ValueError as exc:
        sys.stderr.write(f"ewb-mj {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        sys.stderr.write(f"ewb-mj {args.command}: interrupted ({signal.Signals(signum).name})\n")
        return 128 + int(signum)
    except BrokenPipeError:
        # The reader went away (``ewb-mj params | head``): nothing left to say, and the
        # interpreter must not fail flushing stdout on its way out either.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as exc:  # a full disk, a read-only target, a file that cannot be read
        where = f"{exc.filename}: " if exc.filename else ""
        sys.stderr.write(f"ewb-mj {args.command}: error: {where}{exc.strerror or exc}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
