"""ABS: a wheel-slip controller between the driver's demand and the brake controller.

It turns the driver's clamp-force demand into the demand the brake controller receives
(whose trajectory generator runs in its ``abs`` mode), from what an ECU sees:

* the wheel speed of the wheel-speed sensor (``omega``, rad/s; zero below its threshold),
* a vehicle speed *estimate* ``v_est``: the longitudinal accelerometer integrated
  (with its bias), never below the wheel's circumferential speed ``|omega| R`` (a braked
  wheel does not turn faster than the car rolls),
* the slip estimate ``lambda = (v_est - |omega| R) / max(v_est, v_floor)``.

The law is a slip regulator with a target slip ``lambda*`` near the tyre law's peak
(0.12: between the peaks of ice, 0.03, and dry asphalt, 0.17; the friction there is within
3 % of every surface's peak, and it needs no knowledge of the surface)::

    F_cmd = min(F_driver, F_I - K_p (lambda - lambda*)),   dF_I/dt = -K_i (lambda - lambda*)

with ``F_I`` kept in ``[0, F_driver]`` (anti-windup) and both gains scaled with
``v_est / 27.8 m/s`` (the slip's dynamics speed up as the car slows). The first apply
ramps ``F_I`` at ``build_rate_n_per_s`` until the slip first reaches its target: the
brake's own force loop lags by some 20 ms, and a faster build would overshoot into a
locked wheel. The gains keep the slip loop well damped against that lag
(``K_p k tau`` about 0.5, with ``k = 2 mu r_eff R / (v J)`` the slip's response to force). Below
``off_speed_m_s`` the ABS hands the driver's demand through (the car is all but stopped).
Everything is vectorised over a batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AbsOptions", "SlipController"]


@dataclass(frozen=True)
class AbsOptions:
    """The slip regulator's settings (SI units)."""

    target_slip: float = 0.12
    proportional_n: float = 2.5e4  # N per unit of slip, at the reference speed
    integral_n_per_s: float = 2.5e5  # N/s per unit of slip, at the reference speed
    build_rate_n_per_s: float = 3e5  # the first apply's ramp, until the slip first reaches its target
    reference_speed_m_s: float = 27.8
    off_speed_m_s: float = 1.0
    slip_speed_floor_m_s: float = 0.5
    cycle_slip: float = 0.2  # a slip excursion above this counts one ABS cycle


class SlipController:
    """The ABS of a batch of quarter cars.

    Parameters
    ----------
    wheel_radius_m : rolling radius R, m.
    base_period_s : the loop's base period, s.
    options : :class:`AbsOptions`.
    """

    def __init__(self, wheel_radius_m: float, base_period_s: float = 1e-4, options: AbsOptions | None = None) -> None:
        self.wheel_radius_m = float(wheel_radius_m)
        self.base_period_s = float(base_period_s)
        self.options = options or AbsOptions()

    def reset(self, batch_size: int) -> None:
        """Clear the states of ``batch_size`` cars (the speed estimate starts at the first wheel reading)."""
        self.speed_estimate_m_s = np.full(batch_size, np.nan)
        self.integral_n = np.zeros(batch_size)
        self.building = np.ones(batch_size, dtype=bool)
        self.slip_estimate = np.zeros(batch_size)
        self.cycles = np.zeros(batch_size, dtype=int)
        self._above = np.zeros(batch_size, dtype=bool)

    def update(self, driver_demand_n: np.ndarray, wheel_speed_rad_s: np.ndarray,
               acceleration_m_s2: np.ndarray) -> np.ndarray:
        """One base period: the clamp-force demand for the brake controller, N.

        Parameters
        ----------
        driver_demand_n : the driver's demand, N.
        wheel_speed_rad_s : the wheel-speed sensor's reading, rad/s.
        acceleration_m_s2 : the accelerometer's longitudinal reading, m/s^2 (signed like the travel).
        """
        o, dt = self.options, self.base_period_s
        wheel = np.abs(np.asarray(wheel_speed_rad_s, dtype=float)) * self.wheel_radius_m
        travel = np.sign(np.asarray(wheel_speed_rad_s, dtype=float))
        est = self.speed_estimate_m_s
        est = np.where(np.isnan(est), wheel, est + np.where(travel != 0, travel, 1.0) * acceleration_m_s2 * dt)
        est = np.maximum(est, wheel)
        self.speed_estimate_m_s = est
        slip = (est - wheel) / np.maximum(est, o.slip_speed_floor_m_s)
        self.slip_estimate = slip
        driver = np.asarray(driver_demand_n, dtype=float)
        scale = np.clip(est / o.reference_speed_m_s, 0.05, 2.0)
        error = slip - o.target_slip
        self.building &= error < 0.0
        step = np.where(self.building, o.build_rate_n_per_s, -o.integral_n_per_s * scale * error) * dt
        self.integral_n = np.clip(self.integral_n + step, 0.0, driver)
        regulated = np.clip(self.integral_n - np.where(self.building, 0.0, o.proportional_n * scale * error), 0.0,
                            driver)
        above = slip > o.cycle_slip
        self.cycles += (above & ~self._above).astype(int)
        self._above = above
        return np.where(est > o.off_speed_m_s, regulated, driver)
