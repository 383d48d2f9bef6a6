"""Files in and out: reading the files a user brings (parameter files, demand
profiles) and writing outputs atomically.

Every output goes through :func:`write_files_atomic` (:func:`write_atomic` for one
file): a temporary file beside the target, flushed and fsynced, then renamed, so an
interrupted or failed write (a full disk, ``EFBIG``, a read-only directory, SIGTERM)
leaves the earlier file byte-identical and no temporary file. A target that is not a
regular file (a directory, a device node, a FIFO) is refused; a symbolic link is
written through (the file it points to is replaced, the link stays).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import stat
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

__all__ = ["InputError", "read_user_text", "write_atomic", "write_files_atomic", "write_target",
           "NotARegularFileError", "dumps"]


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


class InputError(ValueError):
    """Bad input from the user (an option, a parameter, a file's contents): the message
    names the source and the problem. The command line reports it as one line, exit
    code 2; a :class:`ValueError` that is not an :class:`InputError` is a bug there."""


class NotARegularFileError(OSError):
    """The target of a write exists and is not a regular file (a directory, a device, a FIFO)."""


def _file_kind(mode: int) -> str:
    for test, kind in ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "not a regular file"


def write_target(path: Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or, for a symbolic link, the file
    it points to (resolved; the link stays a link). :class:`NotARegularFileError` when that
    exists and is not a regular file."""
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write ({exc.strerror})", str(path)) from None
    if not stat.S_ISREG(mode):
        raise NotARegularFileError(None, f"exists and is {_file_kind(mode)}, not a file; nothing written", str(path))
    return target


def _named(exc: OSError, path: Path) -> OSError:
    """``exc`` naming the target ``path`` (not a temporary file), as "cannot write (reason)"."""
    if isinstance(exc, NotARegularFileError):
        return exc
    return OSError(exc.errno, f"cannot write ({exc.strerror or exc})", str(path))


def write_files_atomic(files: Mapping[Path, str | bytes]) -> None:
    """Write several files atomically, all or none: each to a temporary file beside its
    target, flushed and fsynced; only when every one is written are they renamed onto
    their targets (with SIGINT and SIGTERM held back during the renames).

    On any failure or interrupt every temporary file is removed and every target is left
    as it was (a file that was there is byte-identical). A replaced file keeps its
    permissions; a new one gets ``0666`` less the umask. A target that is a symbolic
    link is written through, deliberately: the file it points to is replaced (created,
    for a dangling link) and the link stays a link. A target
    that exists and is not a regular file (a directory, a device node, a FIFO) is refused
    with :class:`NotARegularFileError` before anything is written. Other ``OSError`` (a full
    disk, ``EFBIG``, a read-only directory) are raised naming the target.

    Parameters
    ----------
    files : target path -> contents (``str`` written as UTF-8, ``bytes`` as they are).
    """
    items = [(Path(path), write_target(Path(path)), data) for path, data in files.items()]
    staged: list[tuple[str, Path]] = []
    umask = os.umask(0)
    os.umask(umask)
    try:
        for path, target, data in items:
            try:
                with _signals_held():  # an interrupt here must not leave a temporary file unlisted
                    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
                    staged.append((tmp, target))
            except OSError as exc:
                raise _named(exc, path) from None
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data.encode("utf-8") if isinstance(data, str) else data)
                    fh.flush()
                    os.fsync(fh.fileno())
                # mkstemp creates 0600: keep the mode of the file replaced, else ordinary permissions
                try:
                    mode = stat.S_IMODE(os.stat(target).st_mode)
                except FileNotFoundError:
                    mode = 0o666 & ~umask
                os.chmod(tmp, mode)
            except OSError as exc:
                raise _named(exc, path) from None
        with _signals_held():
            for i, (tmp, target) in enumerate(staged):
                try:
                    os.replace(tmp, target)
                except OSError as exc:
                    raise _named(exc, items[i][0]) from None
            staged.clear()
        for directory in {target.parent for _, target, _ in items}:
            _fsync_directory(directory)
    finally:
        for tmp, _ in staged:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write one file atomically (:func:`write_files_atomic`): a temporary file beside it,
    fsynced, then renamed; refuses a target that is not a regular file, writes through a
    symbolic link, and on any failure leaves the earlier file intact and no temporary file."""
    write_files_atomic({Path(path): data})


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back (delivered on exit) while inside, in the main thread."""
    held = {signal.SIGINT, signal.SIGTERM}
    try:
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    except (AttributeError, OSError, ValueError):  # no pthread_sigmask on this platform
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _fsync_directory(directory: Path) -> None:
    """Make the renames in ``directory`` durable (where the platform lets a directory be fsynced)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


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
