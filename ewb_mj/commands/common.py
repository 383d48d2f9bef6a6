"""Options and helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

from ..params import BrakeParameters, nominal_parameters

__all__ = ["UsageError", "add_params_options", "params_from_args", "finite_float", "write_atomic", "prepare_out_dir"]


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit code 2."""


def finite_float(text: str) -> float:
    """argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def add_params_options(parser: argparse.ArgumentParser) -> None:
    """``--params FILE.toml`` and ``--set NAME=VALUE`` (repeatable)."""
    parser.add_argument("--params", metavar="FILE.toml", type=Path,
                        help="parameter file: any subset of the nominal set's fields")
    parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                        help="override one parameter field (repeatable)")


def _coerce(name: str, value: Any, source: str) -> Any:
    types = {f.name: f.type for f in fields(BrakeParameters)}
    if name not in types:
        raise UsageError(f"{source}: unknown parameter field {name!r}")
    kind = types[name]
    if kind == "str":
        if not isinstance(value, str):
            raise UsageError(f"{source}: {name}: must be a string, got {value!r}")
        return value
    if isinstance(value, bool):
        raise UsageError(f"{source}: {name}: must be a number, got {value!r}")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise UsageError(f"{source}: {name}: must be a number, got {value!r}") from None
    if not isinstance(value, (int, float)):
        raise UsageError(f"{source}: {name}: must be a number, got {value!r}")
    if kind == "int":
        if not float(value).is_integer():
            raise UsageError(f"{source}: {name}: must be an integer, got {value!r}")
        return int(value)
    return float(value)


def params_from_args(args: argparse.Namespace) -> BrakeParameters:
    """The nominal set, updated from ``--params`` then ``--set``; validated."""
    changes: dict[str, Any] = {}
    path = getattr(args, "params", None)
    if path is not None:
        try:
            data = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise UsageError(f"{path}: no such parameter file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise UsageError(f"{path}: not valid TOML ({exc})") from None
        for name, value in data.items():
            changes[name] = _coerce(name, value, str(path))
    for item in getattr(args, "set", []) or []:
        if "=" not in item:
            raise UsageError(f"--set {item!r}: expected NAME=VALUE")
        name, value = item.split("=", 1)
        changes[name.strip()] = _coerce(name.strip(), value.strip(), "--set")
    try:
        return nominal_parameters().replace(**changes)
    except ValueError as exc:
        src = str(path) if path is not None else "--set"
        raise UsageError(f"{src}: {exc}") from None


def prepare_out_dir(path: Path) -> Path:
    """Create an output directory, or fail with a one-line error if it is not writable."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{path}: cannot create output directory ({exc.strerror})") from None
    if not os.access(path, os.W_OK):
        raise UsageError(f"{path}: output directory is not writable")
    return path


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
