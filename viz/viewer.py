"""The Rerun viewer: whether one can open here, and where its launcher is.

Imports neither MuJoCo nor Rerun, so that ``ewb-mj view`` starts quickly.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

__all__ = ["viewer_available", "viewer_executable"]


def viewer_available() -> bool:
    """Whether a viewer window can open here (on Linux: an X11 or Wayland display is set)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def viewer_executable() -> str | None:
    """The ``rerun`` viewer launcher next to this Python (a virtualenv need not be on PATH)."""
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else shutil.which("rerun")
