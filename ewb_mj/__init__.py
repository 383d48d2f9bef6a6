"""ewb-mj: simulation workbench for the single-motor electronic wedge brake.

The compiled kernels (numba, :mod:`ewb_mj.native`, :mod:`ewb_mj.native_loop` and the
controllers') are cached on disk. numba invalidates a cached function only when its
own file changes, not when a function it calls from another file does, so the cache
lives in a folder named after a hash of all the files with kernels: any change to
any of them starts a fresh cache. A ``NUMBA_CACHE_DIR`` set by the user is left alone.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

#: The source files whose numba kernels call one another.
_KERNEL_SOURCES = ("ewb_mj/native.py", "ewb_mj/native_loop.py", "controllers/cascaded.py",
                   "controllers/trajectory.py", "controllers/state_feedback.py", "controllers/hybrid.py")


def _kernel_cache_dir() -> Path:
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for name in _KERNEL_SOURCES:
        path = root / name
        digest.update(path.read_bytes() if path.is_file() else name.encode())
    return Path(__file__).resolve().parent / "__pycache__" / f"numba-{digest.hexdigest()[:16]}"


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = str(_kernel_cache_dir())
    if "numba" in sys.modules:  # imported first (e.g. by controllers): its config is read already
        sys.modules["numba"].config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
