"""A clamp-force PI controller written in plain Python: the smallest controller you can plug in.

Run it from the command line (no installation of this file needed)::

    ewb-mj simulate --controller examples/pi_controller.py:make_pi --scenario step --out out/pi

or from Python with ``ewb_mj.controllers.make_controller("examples/pi_controller.py:make_pi", params)``.

The law: the motor voltage is a PI on the clamp-force error, signed by the wheel's
direction of rotation (braking backward drives the wedge onto the other flank), minus a
damping term on the motor speed (the encoder's angle differenced over one period),
which keeps the self-energising wedge from running away at high mu::

    u = s (K_p e + K_i integral(e)) - K_w omega_M,    e = F_demand - F_measured,   s = +/-1

It sees only what a wheel control unit measures (``Measurement``: clamp force, motor
angle, motor current, wheel direction) and works on a batch (arrays of shape (B,)).
"""

from __future__ import annotations

import numpy as np

from ewb_mj.controllers.base import BrakeController
from ewb_mj.model.params import BrakeParameters
from ewb_mj.plants.interface import Measurement

#: Gains, tuned on the reduced plant for 10 kN steps at mu = 0 ... 1 (both directions).
PROPORTIONAL_V_PER_N = 3e-3
INTEGRAL_V_PER_N_S = 3e-2
SPEED_DAMPING_V_S_PER_RAD = 0.04


class PIController(BrakeController):
    """Clamp-force PI with motor-speed damping.

    Parameters
    ----------
    params : parameter set (its supply voltage bounds the command, V).
    base_period_s : the loop's base period, s (the runner calls :meth:`update` once per period).
    """

    name = "example-pi"

    def __init__(self, params: BrakeParameters, base_period_s: float = 1e-4) -> None:
        super().__init__(base_period_s)
        self.supply_voltage_v = params.supply_voltage_v

    def reset(self, batch_size: int) -> None:
        super().reset(batch_size)
        self.integral_n_s = np.zeros(batch_size)
        self.last_angle_rad = np.full(batch_size, np.nan)
        self.direction_sign = np.ones(batch_size)

    def update(self, t_s: float, demand_n: np.ndarray, measurement: Measurement) -> np.ndarray:
        dt = self.base_period_s
        demand = np.broadcast_to(np.asarray(demand_n, dtype=float), (self.batch_size,))
        self.trajectory_n = demand.copy()  # no trajectory generator: the demand itself is logged
        # The wheel's direction: keep the last one while the wheel stands still (0).
        direction = np.asarray(measurement.wheel_direction, dtype=float)
        self.direction_sign = np.where(direction != 0.0, np.sign(direction), self.direction_sign)
        angle = np.asarray(measurement.motor_angle_rad, dtype=float)
        speed = np.where(np.isnan(self.last_angle_rad), 0.0, (angle - self.last_angle_rad) / dt)
        self.last_angle_rad = angle
        error = demand - np.asarray(measurement.clamp_force_n, dtype=float)
        voltage = (self.direction_sign * (PROPORTIONAL_V_PER_N * error + INTEGRAL_V_PER_N_S * self.integral_n_s)
                   - SPEED_DAMPING_V_S_PER_RAD * speed)
        limit = self.supply_voltage_v
        saturated = np.abs(voltage) >= limit
        # Anti-windup: integrate only while the bridge is not saturated.
        self.integral_n_s = self.integral_n_s + np.where(saturated, 0.0, error * dt)
        return np.clip(voltage, -limit, limit)


def make_pi(params: BrakeParameters, base_period_s: float = 1e-4, **options) -> PIController:
    """The factory ``--controller examples/pi_controller.py:make_pi`` calls (options a scenario
    passes, such as a current limit, do not apply to this controller and are ignored)."""
    return PIController(params, base_period_s)
