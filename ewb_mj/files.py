"""Files in and out: reading the files a user brings (parameter files, demand
profiles) and writing outputs atomically (a temporary file, then a rename, so an
interrupted or failed write leaves the earlier file intact)."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["read_user_text", "write_atomic", "dumps"]


def read_user_text(path: Path, what: str, error: type[Exception] = ValueError) -> str:
    """The text of a user's file, or ``error`` with one line naming the file and the problem.

    Parameters
    ----------
    path : the file.
    what : what the file is, for the message (``"parameter file"``, ``"demand file"``).
    error : the exception type to raise.
    """
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a text (UTF-8) file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write a file atomically: a temporary file in the same directory, then rename."""
    path = Path(path)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file ordinary permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def dumps(obj: Any) -> str:
    """JSON with NaN written as null, stable key order."""

    def clean(o: Any) -> Any:
        if isinstance(o, float) and not math.isfinite(o):
            return None
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if hasattr(o, "item"):
            return clean(o.item())
        return o

    return json.dumps(clean(obj), indent=2, sort_keys=False)
