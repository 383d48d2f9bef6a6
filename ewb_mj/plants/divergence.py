"""The exception a run that diverged raises, in a module without MuJoCo or numba (the
command line catches it before it knows whether a command simulates anything)."""

from __future__ import annotations

import math

__all__ = ["SimulationDiverged", "PENETRATION_LIMIT_M", "FORCE_LIMIT_FACTOR", "CHECK_INTERVAL_S"]

#: Contact penetration beyond which the multibody simulation counts as diverged, m
#: (the stiff pad and flank contacts penetrate about 1e-7 m at 10 kN).
PENETRATION_LIMIT_M = 1e-4
#: Clamp force beyond which a simulation counts as diverged, in units of the sensor range.
FORCE_LIMIT_FACTOR = 3.0
#: Simulated time between the full divergence checks (penetration, clamp force), s; every
#: loop and plant checks at this interval.
CHECK_INTERVAL_S = 0.01


class SimulationDiverged(RuntimeError):  # noqa: N818 - the public name predates the rule
    """The multibody simulation produced a non-finite or out-of-range state.

    Attributes
    ----------
    time_s : simulated time at which the check failed, s (NaN if unknown).
    what : what diverged, one phrase (e.g. ``"clamp force 3.1e+07 N beyond 2.7e+05 N"``).
    setting : the setting to change, one phrase (e.g. ``"reduce timestep_s"``).
    partial_series : the time series recorded up to the failure (set by the runner), or None.
    """

    def __init__(self, message: str, *, time_s: float = math.nan, what: str = "", setting: str = "") -> None:
        super().__init__(message)
        self.time_s = float(time_s)
        self.what = what or message
        self.setting = setting
        self.partial_series: dict | None = None
