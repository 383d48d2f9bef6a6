"""A user's force-demand profile: ``simulate --demand-file FILE.csv``.

File format: CSV with a header line and two columns, the time in seconds and
the clamp-force demand in newtons::

    t_s,demand_n
    0.0,0
    0.05,0
    0.05,10000
    0.5,10000

The header must be exactly ``t_s,demand_n`` (blank lines and lines starting
with ``#`` are skipped). Times start at or after 0 and never decrease; two
rows with the same time make a step (the later one holds from that time on).
Between rows the demand is interpolated linearly; after the last row it holds.
Demands lie in ``[0, force_sensor_range_n]`` (the caliper's 90 kN range).
Every problem is a :class:`DemandFileError` naming the file, the line and the field.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from ewb_mj.files import read_user_text
from ewb_mj.loop.scenarios import Profile, Scenario

__all__ = ["DemandFileError", "read_demand_csv", "with_demand", "HEADER"]

#: The header line of a demand file.
HEADER = ("t_s", "demand_n")
#: Most rows a demand file may have.
MAX_ROWS = 1_000_000


class DemandFileError(ValueError):
    """A demand file that cannot be used; the message names the file, line and field."""


def _number(text: str, where: str, name: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DemandFileError(f"{where}: {name}: not a number: {text.strip()!r}") from None
    if math.isnan(value):
        raise DemandFileError(f"{where}: {name}: NaN")
    if math.isinf(value):
        raise DemandFileError(f"{where}: {name}: infinite ({text.strip()})")
    return value


def read_demand_csv(path: str | Path, force_range_n: float) -> Profile:
    """Read and validate a demand file.

    Parameters
    ----------
    path : the CSV file.
    force_range_n : the actuator's force range, N (demands must lie in [0, it]).

    Returns
    -------
    Profile
        The demand against time (piecewise linear).

    Raises
    ------
    DemandFileError
        The file is missing, unreadable, empty, has the wrong header, a malformed
        row, a NaN or infinite value, a negative time, a time that decreases, or
        a demand outside ``[0, force_range_n]``.
    """
    path = Path(path)
    text = read_user_text(path, "demand file", DemandFileError)
    lines = [(i, line.strip()) for i, line in enumerate(text.splitlines(), start=1)]
    lines = [(i, line) for i, line in lines if line and not line.startswith("#")]
    if not lines:
        raise DemandFileError(f"{path}: empty file (expected the header {','.join(HEADER)} and rows)")
    first_line, header = lines[0]
    names = tuple(c.strip() for c in header.split(","))
    if names != HEADER:
        raise DemandFileError(f"{path}:{first_line}: header: expected {','.join(HEADER)}, got {header!r}")
    rows = lines[1:]
    if not rows:
        raise DemandFileError(f"{path}: no data rows after the header")
    if len(rows) > MAX_ROWS:
        raise DemandFileError(f"{path}: {len(rows)} rows, at most {MAX_ROWS}")
    times: list[float] = []
    values: list[float] = []
    for i, line in rows:
        where = f"{path}:{i}"
        cells = line.split(",")
        if len(cells) != 2:
            raise DemandFileError(f"{where}: expected 2 columns ({','.join(HEADER)}), got {len(cells)}")
        t = _number(cells[0], where, "t_s")
        f = _number(cells[1], where, "demand_n")
        if t < 0:
            raise DemandFileError(f"{where}: t_s: must be >= 0 s, got {t:g}")
        if times and t < times[-1]:
            raise DemandFileError(f"{where}: t_s: time goes backwards ({t:g} s after {times[-1]:g} s); "
                                  f"times must not decrease")
        if not 0.0 <= f <= force_range_n:
            raise DemandFileError(f"{where}: demand_n: {f:g} N is outside the actuator's range "
                                  f"[0, {force_range_n:g}] N (force_sensor_range_n)")
        times.append(t)
        values.append(f)
    return Profile(tuple(times), tuple(values))


def with_demand(scenario: Scenario, demand: Profile, source: str, duration_s: float | None = None) -> Scenario:
    """The scenario with its demand replaced by a user's profile.

    The step, hold and ramp windows of the scenario's own demand no longer
    apply (the step metrics are NaN); the summary's ``segments`` still give the
    error of every constant-demand interval. The duration is ``duration_s`` if
    given, else the profile's last time (if > 0), else the scenario's.
    """
    last = demand.times_s[-1]
    duration = duration_s if duration_s is not None else (last if last > 0 else scenario.duration_s)
    return dataclasses.replace(
        scenario, demand_n=demand, duration_s=float(duration), step_time_s=None, hold_window_s=None,
        ramp_window_s=None, description=f"{scenario.description}; demand from {source}",
        extra={**scenario.extra, "demand_file": source})
