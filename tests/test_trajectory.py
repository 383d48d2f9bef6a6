"""Trajectory generator: capability-derived limits, modes, diagnosis (no plant needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ewb_mj.controllers.trajectory import TrajectoryGenerator, motor_travel_table


def _run(tg: TrajectoryGenerator, demand_n: float, duration_s: float, sign: float = 1.0) -> np.ndarray:
    n = int(round(duration_s / tg.sample_time_s))
    out = np.empty(n)
    for k in range(n):
        out[k] = tg.update(k * tg.sample_time_s, np.array([demand_n]), np.array([sign]))[0]
    return out


def test_rate_limit_comes_from_motor_speed_and_travel_per_newton(params):
    tg = TrajectoryGenerator(params, "abs", 1e-3)
    force = np.array([10e3])
    # Largest travel per newton over mu in [0, 1] at 10 kN, forward (from the static model).
    theta = motor_travel_table(params, "forward", np.array([9.9e3, 10.1e3]))
    travel = np.max((theta[:, 1] - theta[:, 0]) / 200.0)
    expected = 0.5 * tg.usable_motor_speed_rad_s / travel
    assert tg.max_force_rate_n_s(force, np.ones(1))[0] == pytest.approx(expected, rel=0.02)
    assert tg.usable_motor_speed_rad_s < params.supply_voltage_v / params.motor_torque_constant_nm_per_a


def test_shaped_step_respects_rate_and_acceleration_and_does_not_overshoot(params):
    for mode in ("comfort", "abs"):
        tg = TrajectoryGenerator(params, mode, 1e-3)
        y = _run(tg, 40e3, 0.6)
        rate = np.diff(y) / 1e-3
        assert y.max() <= 40e3 + 1e-6
        assert y[-1] == pytest.approx(40e3)
        assert np.all(rate <= tg.max_force_rate_n_s(np.array([0.0]), np.ones(1))[0] * 1.0001)
        accel = np.diff(rate) / 1e-3
        assert np.max(accel) <= tg.max_force_acceleration_n_s2(np.array([0.0]), np.ones(1))[0] * 1.01


def test_abs_mode_is_faster_than_comfort(params):
    t95 = {}
    for mode in ("comfort", "abs"):
        y = _run(TrajectoryGenerator(params, mode, 1e-3), 20e3, 0.5)
        t95[mode] = np.argmax(y >= 0.95 * 20e3) * 1e-3
    assert t95["abs"] < 0.6 * t95["comfort"]


def test_nonlinear_caliper_slows_the_low_force_rate(params):
    linear = TrajectoryGenerator(params, "comfort", 1e-3)
    soft = TrajectoryGenerator(params.replace(caliper_stiffness_law="nonlinear"), "comfort", 1e-3)
    low, high = np.array([1e3]), np.array([60e3])
    one = np.ones(1)
    assert soft.max_force_rate_n_s(low, one)[0] < 0.5 * linear.max_force_rate_n_s(low, one)[0]
    assert soft.max_force_rate_n_s(high, one)[0] > linear.max_force_rate_n_s(high, one)[0]


def test_reversal_restarts_from_zero(params):
    tg = TrajectoryGenerator(params, "comfort", 1e-3)
    _run(tg, 10e3, 0.2)
    assert tg.trajectory_n[0] == pytest.approx(10e3)
    tg.update(0.2, np.array([10e3]), np.array([-1.0]))
    assert tg.trajectory_n[0] < 1e3


def test_diagnosis_latches_after_the_set_time(params):
    tg = TrajectoryGenerator(params, "comfort", 1e-3, diagnosis_threshold_n=1000.0, diagnosis_relative=0.0,
                             diagnosis_time_s=0.01, frozen_time_s=0.0)
    tg.reset(2)
    tg.trajectory_n[:] = 10e3
    for k in range(30):
        t = k * 1e-3
        tg.diagnose(t, np.array([10e3 + 50.0 * (-1) ** k, 7e3]))  # healthy, and 3 kN off
    assert not tg.diagnosis_flag[0]
    assert tg.diagnosis_flag[1]
    assert tg.diagnosis_time_s[1] == pytest.approx(0.009, abs=1.1e-3)
    assert math.isnan(tg.diagnosis_time_s[0])
    tg.diagnose(0.05, np.array([10e3, 10e3]))
    assert tg.diagnosis_flag[1], "the flag latches"


def test_frozen_reading_is_a_stuck_sensor(params):
    tg = TrajectoryGenerator(params, "comfort", 1e-3, frozen_time_s=0.02)
    tg.reset(1)
    tg.trajectory_n[:] = 10e3
    rng = np.random.default_rng(1)
    lsb = params.force_sensor_range_n / 1023
    for k in range(200):  # a healthy, noisy, quantised reading never trips it
        reading = np.round((10e3 + 100.0 * rng.standard_normal(1)) / lsb) * lsb
        tg.diagnose(k * 1e-3, reading)
    assert not tg.diagnosis_flag[0]
    for k in range(200, 230):
        tg.diagnose(k * 1e-3, np.array([10032.0]))
    assert tg.diagnosis_flag[0] and tg.diagnosis_cause[0] == "frozen"


def test_bad_mode_raises(params):
    with pytest.raises(ValueError, match="trajectory mode"):
        TrajectoryGenerator(params, "sport")
