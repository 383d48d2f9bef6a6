"""``ewb-mj view FILE.rrd``: open a saved Rerun recording in the viewer."""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

from ewb_mj.cli.common import UsageError

#: The first bytes of a Rerun recording file.
RRD_MAGIC = b"RRF2"


def register(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("view", help="open a saved Rerun recording (.rrd) in the Rerun viewer")
    v.add_argument("recording", metavar="FILE.rrd", type=Path, help="recording written with --rerun or record-demo")
    v.add_argument("--dry-run", action="store_true", help="print the viewer command instead of running it")
    v.set_defaults(func=run_view, uses_mujoco=False)


def check_recording(path: Path) -> Path:
    """The path of an existing Rerun recording, or :class:`UsageError`."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"{path}: no such recording")
    try:
        with path.open("rb") as fh:
            head = fh.read(len(RRD_MAGIC))
    except OSError as exc:
        raise UsageError(f"{path}: cannot read ({exc.strerror})") from None
    if head != RRD_MAGIC:
        raise UsageError(f"{path}: not a Rerun recording (.rrd)")
    return path


def viewer_command(path: Path) -> list[str]:
    """The command that opens a recording in the viewer shipped with rerun-sdk (the path made
    absolute, so that a file named like an option, ``-x.rrd``, stays a file name)."""
    return [sys.executable, "-m", "rerun_cli", str(Path(path).resolve())]


def run_view(args: argparse.Namespace) -> int:
    path = check_recording(args.recording)
    cmd = viewer_command(path)
    if args.dry_run:
        print(shlex.join(cmd))
        return 0
    from ewb_mj.viz.viewer import viewer_available

    if not viewer_available():
        raise UsageError(f"no display for the Rerun viewer here (DISPLAY and WAYLAND_DISPLAY are unset): open "
                         f"{path} on a machine with a display, or see `ewb-mj view --dry-run {path}`")
    try:
        code = subprocess.call(cmd, stderr=subprocess.DEVNULL)
    except OSError as exc:
        raise UsageError(f"cannot start the Rerun viewer ({exc.strerror})") from None
    if code != 0:
        raise UsageError(f"the Rerun viewer could not show {path} (it exited with {code})")
    return 0
