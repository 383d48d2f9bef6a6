"""What every brake controller looks like to the closed-loop runner.

A controller knows only what a wheel control unit knows: the force demand, the
wheel's direction of rotation, and the measured clamp force, motor angle and
motor current (:class:`ewb_mj.plant.Measurement`). It never sees true states.
Everything is vectorised over a leading batch axis of size ``B``.

The runner calls :meth:`BrakeController.update` once per plant control period
(the base sample time ``base_period_s``, e.g. 1e-4 s); loops that run slower
(rate, force, state feedback) decimate internally, so their sample times stay
parameters of the controller.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ewb_mj.plant import Measurement

__all__ = ["BrakeController"]


class BrakeController(ABC):
    """Base class of the brake controllers.

    Attributes set by :meth:`update` for logging (arrays of shape ``(B,)``):
    ``trajectory_n`` (the trajectory generator's output, N),
    ``diagnosis_flag`` (bool, raised when the measured force and the trajectory
    part for too long) and ``diagnosis_time_s`` (time the flag first rose, NaN
    while it has not).
    """

    #: Registry name, e.g. ``"cascaded"``.
    name: str = ""

    def __init__(self, base_period_s: float) -> None:
        if not np.isfinite(base_period_s) or base_period_s <= 0:
            raise ValueError(f"base_period_s: must be > 0, got {base_period_s}")
        self.base_period_s = float(base_period_s)
        self.batch_size = 0
        self.trajectory_n = np.zeros(0)
        self.diagnosis_flag = np.zeros(0, dtype=bool)
        self.diagnosis_time_s = np.zeros(0)

    def reset(self, batch_size: int) -> None:
        """Clear all internal states for a batch of ``batch_size`` simulations."""
        self.batch_size = int(batch_size)
        self.trajectory_n = np.zeros(self.batch_size)
        self.diagnosis_flag = np.zeros(self.batch_size, dtype=bool)
        self.diagnosis_time_s = np.full(self.batch_size, np.nan)

    @abstractmethod
    def update(self, t_s: float, demand_n: np.ndarray, measurement: Measurement) -> np.ndarray:
        """One base period: return the motor voltage command, V, shape ``(B,)``.

        Parameters
        ----------
        t_s : time of this sample, s.
        demand_n : clamp-force demand from outside the actuator, N, shape ``(B,)``.
        measurement : what the wheel control unit measures now.
        """
