"""Reading the files a user brings (parameter files, demand profiles)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["read_user_text"]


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
