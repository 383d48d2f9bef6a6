"""Helpers shared by the command-line tests."""

from __future__ import annotations

from ewb_mj.cli.main import main


def run_main(argv: list[str], capsys) -> tuple[int, str]:
    """Run the CLI in this process: (exit code, stderr)."""
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = int(exc.code)
    return rc, capsys.readouterr().err
