"""The grids of ``ewb-mj sweep``: ``START:STOP:COUNT`` ranges and ``--set NAME=RANGE`` fields,
parsed and checked before anything runs (:mod:`ewb_mj.studies.sweep` builds the cases)."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import fields

import numpy as np

from ewb_mj.files import InputError
from ewb_mj.model.params import BrakeParameters

__all__ = ["parse_range", "parse_set", "MAX_CASES_LIMIT", "STIFFNESS_FIELDS"]

#: The most values one range, or a whole campaign, may ever have.
MAX_CASES_LIMIT = 1_000_000
#: Fields the stiffness scale multiplies (not settable by ``--set``).
STIFFNESS_FIELDS = ("caliper_stiffness_n_per_m", "caliper_k1_n_per_m", "caliper_k3_n_per_m3")

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def parse_range(text: str, name: str = "range") -> tuple[float, ...]:
    """``START:STOP:COUNT`` (``COUNT`` evenly spaced values, ends included) or one number.

    Raises
    ------
    InputError : bad syntax, a non-finite value, or ``COUNT < 1``.
    """
    text = text.strip()
    if re.fullmatch(_NUMBER, text):
        value = float(text)
        if not math.isfinite(value):
            raise InputError(f"{name}: must be finite, got {text!r}")
        return (value,)
    m = re.fullmatch(rf"({_NUMBER}):({_NUMBER}):([-+]?\d+)", text)
    if m is None:
        raise InputError(f"{name}: expected START:STOP:COUNT or a number, got {text!r}")
    start, stop, count = float(m.group(1)), float(m.group(2)), int(m.group(3))
    if count < 1:
        raise InputError(f"{name}: COUNT must be >= 1, got {count}")
    if count > MAX_CASES_LIMIT:
        raise InputError(f"{name}: COUNT must be at most {MAX_CASES_LIMIT}, got {count}")
    if count == 1:
        return (start,)
    # Rounded to 12 significant digits: 0.6, not linspace's 0.6000000000000001.
    return tuple(float(f"{v:.12g}") for v in np.linspace(start, stop, count))


def parse_set(items: Iterable[str]) -> tuple[tuple[str, tuple], ...]:
    """``NAME=START:STOP:COUNT`` (or ``NAME=VALUE``; text fields: ``NAME=a,b``) per item.

    Raises
    ------
    InputError : bad syntax, an unknown field, a stiffness field (use the stiffness
        scale), a field given twice, or a non-integer value for an integer field.
    """
    types = {f.name: f.type for f in fields(BrakeParameters)}
    out: dict[str, tuple] = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"--set {item!r}: expected NAME=START:STOP:COUNT")
        name, text = (s.strip() for s in item.split("=", 1))
        if name not in types:
            raise InputError(f"--set: unknown parameter field {name!r}")
        if name in STIFFNESS_FIELDS:
            raise InputError(f"--set {name}: swept by --stiffness-scale")
        if name in out:
            raise InputError(f"--set {name}: given twice")
        if types[name] == "str":
            values: tuple = tuple(v.strip() for v in text.split(","))
            if not all(values):
                raise InputError(f"--set {name}: expected VALUE[,VALUE...], got {text!r}")
        else:
            values = parse_range(text, f"--set {name}")
            if types[name] == "int":
                if not all(float(v).is_integer() for v in values):
                    raise InputError(f"--set {name}: must be integers, got {text!r}")
                values = tuple(int(v) for v in values)
        out[name] = values
    return tuple(out.items())
