"""The compiled closed loop's steps: the template every compiled controller instantiates.

A compiled controller offers its base sample as a numba function (``step``) and
instantiates :func:`run_steps` with it in its own module, as its ``closed_loop``
(so that numba caches the compiled loop on disk: a loop built around a function
passed at run time cannot be cached). :mod:`ewb_mj.loop.compiled` drives it.

One step of :func:`run_steps`: the controller's base sample, the standstill hold
(:mod:`ewb_mj.controllers.hold`), the plant's control period
(:func:`ewb_mj.plants.kernels.advance_caliper`: pad and screw friction, ``mj_step``),
the divergence checks of every step, the sensors
(:func:`ewb_mj.plants.sensors.sensor_readings`) and one row of
:class:`RecordedRow` -- the recorded columns, listed once, for this loop and for the
Python loop (:func:`ewb_mj.loop.runner.run_closed_loop`) alike.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numba
import numpy as np

from ewb_mj.controllers.hold import HoldConfig, HoldState, standstill_hold
from ewb_mj.model.params import caliper_spring_force_n
from ewb_mj.plants.kernels import (
    CaliperViews,
    PadState,
    PlantConfig,
    PlantIndex,
    advance_caliper,
    pad_friction_torque_nm,
)
from ewb_mj.plants.sensors import SensorConfig, sensor_readings

__all__ = ["RecordedRow", "COLUMNS", "write_row", "LoopIndex", "CaliperLaw", "PowerConfig", "ClosedLoopRun",
           "NativeParts", "measurement_arrays", "run_steps", "DIVERGED"]


class RecordedRow(NamedTuple):
    """One recorded row of a closed-loop run: the recorded columns, in CSV order after ``t_s``.

    Both loops build it by name (a column added here must be given by both); the
    compiled loop writes it with :func:`write_row`. Values: floats (compiled loop) or
    arrays of shape (B,) (Python loop). Units in the names.
    """

    demand_n: float
    trajectory_n: float
    clamp_force_n: float
    clamp_force_measured_n: float
    motor_angle_rad: float
    motor_angle_measured_rad: float
    motor_speed_rad_s: float
    motor_current_a: float
    motor_current_demand_a: float
    motor_voltage_v: float
    motor_power_w: float
    battery_current_a: float
    wedge_position_m: float
    brake_torque_nm: float
    mu: float
    disc_speed_rad_s: float
    wheel_direction: float
    diagnosis_flag: float  # 1.0 while the trajectory generator's diagnosis is raised
    disc_angle_rad: float
    load_torque_nm: float
    standstill_hold: float  # 1.0 while the standstill hold holds


#: Recorded series of every run, in CSV order (``t_s`` first).
COLUMNS: tuple[str, ...] = ("t_s", *RecordedRow._fields)


@numba.njit(cache=True, inline="always")
def write_row(record, row, values):  # pragma: no cover
    """Write a :class:`RecordedRow` of floats into ``record[row]`` (columns in field order)."""
    r = record[row]
    for j in range(len(values)):
        r[j] = values[j]


class LoopIndex(NamedTuple):
    """Addresses in the simulation's ``qpos`` / ``qvel`` that the compiled loop reads."""

    wedge_q: int
    spindle_q: int
    bridge_q: int
    wedge_v: int
    spindle_v: int
    disc_v: int
    disc_q: int


class CaliperLaw(NamedTuple):
    """The caliper spring law's constants (:func:`ewb_mj.model.params.caliper_spring_force_n`)."""

    nonlinear: bool
    stiffness_n_per_m: float
    k1_n_per_m: float
    k3_n_per_m3: float


class PowerConfig(NamedTuple):
    """Supply voltage, V, and the electronics' quiescent current, A (the battery current)."""

    supply_voltage_v: float
    quiescent_current_a: float


class ClosedLoopRun(NamedTuple):
    """Everything :func:`run_steps` reads and writes besides the controller's own arrays.

    Schedules have one entry per control period of the run; state arrays are updated in place.
    """

    control_period_s: float
    trajectory_n: np.ndarray  # (1,) the controller's trajectory, N
    diagnosis_flag: np.ndarray  # (1,) bool, the controller's diagnosis
    demand_n: np.ndarray  # clamp-force demand per step, N
    mu_steps: np.ndarray  # kinetic friction coefficient per step
    disc_steps: np.ndarray  # bench drum's speed demand per step, rad/s
    disc_actuator: int  # the drum's actuator id; < 0: a free disc
    load_steps: np.ndarray  # external torque on the disc per step, N m
    views: CaliperViews
    pads: PadState
    pad_normal_n: np.ndarray  # (2,) the pads' normal forces after the step, N
    index: PlantIndex
    config: PlantConfig
    voltage_limit_v: float
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    qfrc_constraint: np.ndarray
    qfrc_applied: np.ndarray
    qfrc_passive: np.ndarray
    warning_number: np.ndarray  # the data's warning counters
    warnings_seen: int  # their sum before the run's block
    state_index: LoopIndex
    caliper: CaliperLaw
    noise: np.ndarray  # (steps, 2, 1) standard normal draws (force, current)
    sensor_config: SensorConfig
    reading: np.ndarray  # (4, 1) the last measurement (force, angle, current, direction), updated
    record: np.ndarray  # (rows, len(RecordedRow._fields))
    row0: int  # the first row this block writes
    record_every: int
    power: PowerConfig
    hold_state: HoldState
    hold_config: HoldConfig


class NativeParts(NamedTuple):
    """A controller's compiled base sample.

    Attributes
    ----------
    step : ``step(k, t_s, arrays, demand_n, force_n, angle_rad, current_a, wheel_direction,
        voltage_v, current_demand_a)``: base sample ``k`` at ``t_s`` for a batch (a numba
        function; arrays of shape (B,)); writes the motor voltage and the current demand
        (NaN where the controller has none). The controller's ``update`` calls the same function.
    closed_loop : ``closed_loop(k0, n, arrays, run)``: :func:`run_steps` with ``step``
        fixed, a cached numba function of the controller's module.
    arrays : the controller's state and configuration (a named structure) it updates in place.
    trajectory_n, diagnosis_flag : the controller's logged arrays (updated in place).
    """

    step: Callable
    closed_loop: Callable
    arrays: tuple
    trajectory_n: np.ndarray
    diagnosis_flag: np.ndarray


def measurement_arrays(m) -> tuple[np.ndarray, ...]:
    """A :class:`ewb_mj.plants.interface.Measurement` as the kernels take it: ``(force, angle,
    current, wheel direction)``, float arrays of shape (B,)."""
    return tuple(np.asarray(v, dtype=float) for v in (m.clamp_force_n, m.motor_angle_rad, m.motor_current_a,
                                                      m.wheel_direction))


#: The caliper spring law of :mod:`ewb_mj.model.params`, compiled.
_caliper_spring_force_n = numba.njit(cache=True, inline="always")(caliper_spring_force_n)

#: :func:`run_steps` status: the last step done diverged.
DIVERGED = 1


@numba.njit(inline="always")
def run_steps(k0, n, controller_step, arrays, run):  # pragma: no cover
    """Closed-loop steps ``k0 .. k0 + n - 1`` of one simulation with the controller's base
    sample ``controller_step`` (see :class:`NativeParts`); ``run``: :class:`ClosedLoopRun`.

    Returns ``(steps done, next row, status, last voltage)``; status :data:`DIVERGED`:
    diverged in the last step done.
    """
    si, reading = run.state_index, run.reading
    force_r, angle_r, current_r, direction_r = reading[0, 0:1], reading[1, 0:1], reading[2, 0:1], reading[3, 0:1]
    voltage = np.zeros(1)
    current_demand = np.zeros(1)
    demand = np.zeros(1)
    true_force, true_angle, true_current, true_disc = np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)
    qpos, qvel, act = run.qpos, run.qvel, run.act
    row = run.row0
    u = 0.0
    for i in range(n):
        k = k0 + i
        demand[0] = run.demand_n[k]
        mu = run.mu_steps[k]
        if run.disc_actuator >= 0:
            run.views.ctrl[run.disc_actuator] = run.disc_steps[k]
        run.qfrc_applied[si.disc_v] = run.load_steps[k]
        controller_step(k, k * run.control_period_s, arrays, demand, force_r, angle_r, current_r, direction_r,
                        voltage, current_demand)
        standstill_hold(run.hold_state, run.hold_config, demand, force_r, direction_r, voltage)
        u = min(max(voltage[0], -run.voltage_limit_v), run.voltage_limit_v)
        advance_caliper(run.views, run.pads, run.index, run.config, u, mu)
        run.pad_normal_n[0] = run.views.sensordata[run.index.touch_inner]
        run.pad_normal_n[1] = run.views.sensordata[run.index.touch_outer]
        # MuJoCo resets the data on a bad acceleration and only counts a warning.
        if np.sum(run.warning_number) != run.warnings_seen:
            return i + 1, row, DIVERGED, u
        if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel)) and np.all(np.isfinite(act))):
            return i + 1, row, DIVERGED, u
        c = run.caliper
        true_force[0] = _caliper_spring_force_n(qpos[si.bridge_q], c.nonlinear, c.stiffness_n_per_m, c.k1_n_per_m,
                                                c.k3_n_per_m3)
        true_angle[0] = qpos[si.spindle_q]
        true_current[0] = act[0]
        true_disc[0] = qvel[si.disc_v]
        sensor_readings(true_force, true_angle, true_current, true_disc, run.noise[i, 0], run.noise[i, 1], 1.0,
                        run.sensor_config, force_r, angle_r, current_r, direction_r)
        if (k + 1) % run.record_every == 0 and row < run.record.shape[0]:
            power = u * act[0]
            flag = 1.0 if run.diagnosis_flag[0] else 0.0
            holding = 1.0 if run.hold_state.holding[0] else 0.0
            write_row(run.record, row, RecordedRow(
                demand_n=demand[0], trajectory_n=run.trajectory_n[0], clamp_force_n=true_force[0],
                clamp_force_measured_n=force_r[0], motor_angle_rad=qpos[si.spindle_q],
                motor_angle_measured_rad=angle_r[0], motor_speed_rad_s=qvel[si.spindle_v], motor_current_a=act[0],
                motor_current_demand_a=current_demand[0], motor_voltage_v=u, motor_power_w=power,
                battery_current_a=power / run.power.supply_voltage_v + run.power.quiescent_current_a,
                wedge_position_m=qpos[si.wedge_q],
                brake_torque_nm=pad_friction_torque_nm(run.qfrc_constraint, run.qfrc_passive, run.index), mu=mu,
                disc_speed_rad_s=qvel[si.disc_v], wheel_direction=direction_r[0],
                diagnosis_flag=flag, disc_angle_rad=qpos[si.disc_q],
                load_torque_nm=run.load_steps[k], standstill_hold=holding))
            row += 1
    return n, row, 0, u
