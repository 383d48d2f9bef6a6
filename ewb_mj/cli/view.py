"""``ewb-mj view FILE.rrd``: open a saved Rerun recording in the viewer.

The recording is checked first: a file that is not a Rerun recording, or one cut short
(no footer: see :func:`ewb_mj.viz.readback.recording_problem`), is refused in one line.
The viewer (``rerun`` from rerun-sdk) serves its gRPC port on ``--bind`` (default
127.0.0.1, this machine only; Rerun's own default is every interface). It exits 0 even
when its window cannot open, so its error output is read: a viewer that could not start
or show the file is one line, exit code 2.
"""

from __future__ import annotations

import argparse
import ipaddress
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

from ewb_mj.cli.common import UsageError

__all__ = ["register", "run_view", "check_recording", "viewer_command", "viewer_error", "RRD_MAGIC"]

#: The first bytes of a Rerun recording file.
RRD_MAGIC = b"RRF2"
#: The viewer's default bind address: this machine only.
DEFAULT_BIND = "127.0.0.1"


def register(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("view", help="open a saved Rerun recording (.rrd) in the Rerun viewer")
    v.add_argument("recording", metavar="FILE.rrd", type=Path, help="recording written with --rerun or record-demo")
    v.add_argument("--bind", default=DEFAULT_BIND, metavar="ADDRESS",
                   help=f"IP address the viewer's server listens on (default {DEFAULT_BIND}, this machine only; "
                        "0.0.0.0 or :: for every interface)")
    v.add_argument("--dry-run", action="store_true", help="print the viewer command instead of running it")
    v.set_defaults(func=run_view, uses_mujoco=False)


def check_recording(path: Path) -> Path:
    """The path of an existing, whole Rerun recording, or :class:`UsageError` (one line)."""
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
    from ewb_mj.viz.readback import recording_problem

    problem = recording_problem(path)
    if problem is not None:
        raise UsageError(f"{path}: {problem}")
    return path


def viewer_command(path: Path, bind: str = DEFAULT_BIND) -> list[str]:
    """The command that opens a recording in the viewer shipped with rerun-sdk (the path made
    absolute, so that a file named like an option, ``-x.rrd``, stays a file name)."""
    return [sys.executable, "-m", "rerun_cli", "--bind", bind, str(Path(path).resolve())]


def viewer_error(stderr_text: str) -> str | None:
    """The viewer's own error line (``Error: ...``) in its stderr, or ``None``."""
    for line in reversed(stderr_text.splitlines()):
        if line.startswith("Error:") or line.startswith("error:"):
            return " ".join(line.split(":", 1)[1].split())[:300]
    return None


def run_view(args: argparse.Namespace) -> int:
    try:
        ipaddress.ip_address(args.bind)
    except ValueError:
        raise UsageError(f"--bind: not an IP address: {args.bind!r}") from None
    path = check_recording(args.recording)
    cmd = viewer_command(path, args.bind)
    if args.dry_run:
        print(shlex.join(cmd))
        return 0
    from ewb_mj.viz.viewer import viewer_available

    if not viewer_available():
        raise UsageError(f"no display for the Rerun viewer here (DISPLAY and WAYLAND_DISPLAY are unset): open "
                         f"{path} on a machine with a display, or see `ewb-mj view --dry-run {path}`")
    with tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace") as log:
        try:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log)
        except OSError as exc:
            raise UsageError(f"cannot start the Rerun viewer ({exc.strerror})") from None
        try:
            code = proc.wait()  # the viewer runs until its window is closed
        except BaseException:  # SIGINT / SIGTERM: the viewer goes too, within 5 s
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            raise
        log.seek(0)
        error = viewer_error(log.read())
    if error is not None:
        raise UsageError(f"the Rerun viewer could not show {path}: {error}")
    if code != 0:
        raise UsageError(f"the Rerun viewer could not show {path} (it exited with {code})")
    return 0
