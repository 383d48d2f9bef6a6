"""The compiled closed loop: one multibody simulation and its controller in numba.

:func:`ewb_mj.runner.run_closed_loop` hands a run to :func:`run_native` when it
can (:func:`native_eligible`): a single :class:`ewb_mj.mujoco_plant.MujocoPlant`
simulation, a controller with compiled loops (all of :mod:`controllers` have
them), a scenario without faults or fail-safe (mu and the bench drum's speed may
change, as in ``fade`` and ``reversal``), and no per-sample hook. Everything runs
compiled: the controller (e.g. the cascaded controller's observer, current, rate
and force loops with its trajectory generator), the plant's pad friction and
screw loss, ``mj_step``, the divergence checks, the sensors and the recording of
every column of :data:`ewb_mj.runner.COLUMNS`. Python takes over every
``CHECK_INTERVAL_S`` of simulated time for the plant's full divergence check and
the progress report.

The kernels are the same functions the Python path calls (:mod:`ewb_mj.native`,
the controllers' kernels) and the sensor noise is the same random stream drawn
in blocks, so both paths give the same series to the last bit.

A controller offers its compiled loops through ``native_parts()`` returning
:class:`NativeParts`, and has ``start(measurement)`` and a ``sample_index``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numba
import numpy as np

from .hold import standstill_hold
from .native import advance_caliper, pad_friction_torque_nm, sensor_readings

__all__ = ["NativeParts", "native_eligible", "run_native", "NATIVE_COLUMNS", "measurement_arrays"]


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
    """The caliper spring law for the clamp force: ``stiffness d`` or ``k1 d + k3 d^3``."""

    nonlinear: bool
    stiffness_n_per_m: float
    k1_n_per_m: float
    k3_n_per_m3: float


class PowerConfig(NamedTuple):
    """Supply voltage, V, and the electronics' quiescent current, A (the battery current)."""

    supply_voltage_v: float
    quiescent_current_a: float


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
    arrays : the tuple of arrays it updates in place.
    trajectory_n, diagnosis_flag : the controller's logged arrays (updated in place).
    """

    step: Callable
    closed_loop: Callable
    arrays: tuple
    trajectory_n: np.ndarray
    diagnosis_flag: np.ndarray


def measurement_arrays(m) -> tuple[np.ndarray, ...]:
    """A :class:`ewb_mj.plant.Measurement` as the kernels take it: ``(force, angle, current,
    wheel direction)``, float arrays of shape (B,)."""
    return tuple(np.asarray(v, dtype=float) for v in (m.clamp_force_n, m.motor_angle_rad, m.motor_current_a,
                                                      m.wheel_direction))


#: The columns the compiled loop records, in the order of its record array.
NATIVE_COLUMNS = ("clamp_force_n", "clamp_force_measured_n", "motor_angle_rad", "motor_angle_measured_rad",
                  "motor_speed_rad_s", "motor_current_a", "motor_current_demand_a", "motor_voltage_v",
                  "motor_power_w", "battery_current_a", "wedge_position_m", "brake_torque_nm", "disc_speed_rad_s",
                  "wheel_direction", "demand_n", "trajectory_n", "diagnosis_flag", "mu", "disc_angle_rad",
                  "load_torque_nm", "standstill_hold")
_DIVERGED = 1


@numba.njit(inline="always")
def run_steps(k0, n, controller_step, arrays, run):  # pragma: no cover
    """Closed-loop steps ``k0 .. k0 + n - 1`` of one simulation with the controller's base
    sample ``controller_step`` (see :class:`NativeParts`).

    Each controller compiles its own copy, with its step function fixed, as its
    ``closed_loop`` (so the compiled code can be cached on disk). ``run``: the tuple
    :func:`run_native` builds. ``demand_n``, ``mu_steps``, ``disc_steps`` in it: the
    demand (N), the friction coefficient and the bench drum's speed demand (rad/s;
    ``disc_actuator`` < 0: a free disc) at every step of the run; ``reading``: (4, 1) the
    last measurement (force, angle, current, direction), updated. Returns ``(steps
    done, next row, status, last voltage)``; status 1: diverged in the last step done.
    """
    (dt, trajectory_n, diagnosis_flag, demand_n, mu_steps, disc_steps, disc_actuator, load_steps, plant_views,
     normal_filtered_n, pad_stuck, pad_anchor_m, pad_normal_n, index, config, voltage_limit_v, qpos, qvel, act,
     qfrc_constraint, qfrc_applied, qfrc_passive, warning_number, warnings_seen, state_index, caliper, noise,
     sensor_config, reading, record, row0, record_every, power_config, hold_state, hold_config) = run
    (model_ptr, data_ptr, ctrl, sensordata, ten_velocity, ten_length, ten_frictionloss, dof_frictionloss,
     ten_stiffness, ten_damping, ten_lengthspring) = plant_views
    wedge_q, spindle_q, bridge_q = state_index.wedge_q, state_index.spindle_q, state_index.bridge_q
    spindle_v, disc_v, disc_q = state_index.spindle_v, state_index.disc_v, state_index.disc_q
    supply_v, quiescent_a = power_config.supply_voltage_v, power_config.quiescent_current_a
    force_r, angle_r, current_r, direction_r = reading[0, 0:1], reading[1, 0:1], reading[2, 0:1], reading[3, 0:1]
    voltage = np.zeros(1)
    current_demand = np.zeros(1)
    demand = np.zeros(1)
    true_force, true_angle, true_current, true_disc = np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)
    row = row0
    u = 0.0
    for i in range(n):
        k = k0 + i
        demand[0] = demand_n[k]
        mu = mu_steps[k]
        if disc_actuator >= 0:
            ctrl[disc_actuator] = disc_steps[k]
        qfrc_applied[disc_v] = load_steps[k]
        controller_step(k, k * dt, arrays, demand, force_r, angle_r, current_r, direction_r, voltage, current_demand)
        standstill_hold(hold_state, hold_config, demand, force_r, direction_r, voltage)
        u = min(max(voltage[0], -voltage_limit_v), voltage_limit_v)
        advance_caliper(model_ptr, data_ptr, ctrl, sensordata, ten_velocity, ten_length, ten_frictionloss,
                        dof_frictionloss, ten_stiffness, ten_damping, ten_lengthspring, normal_filtered_n, pad_stuck,
                        pad_anchor_m, index, config, u, mu)
        pad_normal_n[0] = sensordata[index.touch_inner]
        pad_normal_n[1] = sensordata[index.touch_outer]
        # MuJoCo resets the data on a bad acceleration and only counts a warning.
        if np.sum(warning_number) != warnings_seen:
            return i + 1, row, _DIVERGED, u
        if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel)) and np.all(np.isfinite(act))):
            return i + 1, row, _DIVERGED, u
        d = qpos[bridge_q]
        if caliper.nonlinear:
            true_force[0] = caliper.k1_n_per_m * d + caliper.k3_n_per_m3 * math.pow(d, 3.0)
        else:
            true_force[0] = caliper.stiffness_n_per_m * d
        true_angle[0] = qpos[spindle_q]
        true_current[0] = act[0]
        true_disc[0] = qvel[disc_v]
        sensor_readings(true_force, true_angle, true_current, true_disc, noise[i, 0], noise[i, 1], 1.0,
                        sensor_config, force_r, angle_r, current_r, direction_r)
        if (k + 1) % record_every == 0 and row < record.shape[0]:
            r = record[row]
            power = u * act[0]
            r[0], r[1], r[2], r[3] = true_force[0], force_r[0], qpos[spindle_q], angle_r[0]
            r[4], r[5], r[6], r[7] = qvel[spindle_v], act[0], current_demand[0], u
            r[8], r[9], r[10] = power, power / supply_v + quiescent_a, qpos[wedge_q]
            r[11] = pad_friction_torque_nm(qfrc_constraint, qfrc_passive, index)
            r[12], r[13] = qvel[disc_v], direction_r[0]
            r[14], r[15], r[16] = demand[0], trajectory_n[0], 1.0 if diagnosis_flag[0] else 0.0
            r[17], r[18], r[19] = mu, qpos[disc_q], load_steps[k]
            r[20] = hold_state.holding[0]
            row += 1
    return n, row, 0, u


def native_eligible(plant, controller, scenario, *, on_sample=None) -> bool:
    """Whether :func:`run_native` can run this closed loop (else the Python loop does): one
    :class:`~ewb_mj.mujoco_plant.MujocoPlant` simulation, a controller with ``native_parts``,
    no faults and no fail-safe in the scenario, healthy sensors, no ``on_sample`` hook."""
    from .mujoco_plant import MujocoPlant

    return (type(plant) is MujocoPlant and plant.batch_size == 1 and controller.native_parts() is not None
            and not scenario.faults and not scenario.fail_safe and on_sample is None and plant.sensors.healthy
            and bool(np.all(plant.available_voltage_v == plant.params.supply_voltage_v)))


def run_native(plant, controller, scenario, out: dict[str, np.ndarray], measurement, *, n_steps: int,
               record_every: int, mu_resolution: float, progress: Callable[[int, int], None] | None,
               hold=None) -> int:
    """Run the closed loop compiled, filling ``out`` (the runner's arrays); return the rows recorded.

    ``plant`` and ``controller`` are reset, the scenario applied at t = 0, and
    ``measurement`` is the plant's first reading; ``hold``: the run's
    :class:`ewb_mj.hold.StandstillHold` (state updated in place). A changing mu is applied in steps of
    ``mu_resolution`` (0: exact), as the Python loop does. Raises
    :class:`ewb_mj.mujoco_plant.SimulationDiverged` as the Python loop would, with
    ``partial_rows`` set to the rows recorded before the failing step.
    """
    from .hold import StandstillHold
    from .mujoco_plant import SimulationDiverged

    if hold is None:
        hold = StandstillHold(1, plant.control_period_s)
    p = plant.params
    dt = plant.control_period_s
    n_rows = out["t_s"].shape[0]
    d = plant.data[0]
    controller.start(measurement)
    parts: NativeParts = controller.native_parts()
    reading = np.array([measurement.clamp_force_n, measurement.motor_angle_rad, measurement.motor_current_a,
                        measurement.wheel_direction], dtype=float).reshape(4, 1)
    record = np.zeros((n_rows, len(NATIVE_COLUMNS)))
    q, v = plant._q, plant._v
    state_index = LoopIndex(int(q["wedge_x"]), int(q["spindle_rotation"]), int(q["caliper_bridge"]), int(v["wedge_x"]),
                            int(v["spindle_rotation"]), int(plant._disc_dof), int(q["disc_rotation"]))
    caliper = CaliperLaw(p.caliper_stiffness_law != "linear", float(p.caliper_stiffness_n_per_m),
                         float(p.caliper_k1_n_per_m), float(p.caliper_k3_n_per_m3))
    power_config = PowerConfig(float(p.supply_voltage_v), float(p.quiescent_current_a))
    times = np.arange(n_steps) * dt
    if scenario.batch_mu is not None:
        mu_steps = np.full(n_steps, float(scenario.batch_mu[0]))
    else:
        mu_steps = scenario.mu.sample(times)
        if mu_resolution > 0:
            mu_steps = np.round(mu_steps / mu_resolution) * mu_resolution
    bench = scenario.disc_mode == "bench"
    disc_steps = scenario.disc_speed_rad_s.sample(times) if bench else np.zeros(n_steps)
    disc_actuator = plant._disc_act if bench else -1
    load_steps = scenario.load_torque_nm.sample(times)
    limit = float(plant.available_voltage_v[0])
    check_every = plant._check_every
    demand = scenario.demand_n.sample(times)
    row = 0
    k = 0
    while k < n_steps:
        # Python takes over at the plant's full divergence checks only.
        count = min(n_steps, (k // check_every + 1) * check_every) - k
        run = (dt, parts.trajectory_n, parts.diagnosis_flag, demand, mu_steps, disc_steps, disc_actuator, load_steps,
               plant._views[0], plant._normal_filtered[0], plant.pad_stuck[0], plant._pad_anchor[0],
               plant.pad_normal_n[0], plant._index, plant._config, limit, d.qpos, d.qvel, d.act, d.qfrc_constraint,
               d.qfrc_applied, d.qfrc_passive, d.warning.number, plant._warnings_seen[0],
               state_index, caliper, plant.sensors.draw_noise(count), plant.sensors.config, reading, record, row,
               record_every, power_config, hold.state, hold.config)
        done, row, status, u = parts.closed_loop(k, count, parts.arrays, run)
        controller.sample_index = k + done
        plant.friction_coefficient = np.array([mu_steps[k + done - 1]])
        plant._steps += done
        plant.time_s = plant._steps * dt
        plant.last_voltage_v = np.array([u])
        plant.load_torque_nm = np.array([load_steps[k + done - 1]])
        try:
            if status == _DIVERGED or plant._steps % check_every == 0:
                plant._check_divergence(full=plant._steps % check_every == 0)
        except SimulationDiverged as exc:
            exc.partial_rows = min(row, (plant._steps - 1) // record_every)
            _copy_record(out, record, exc.partial_rows, plant, dt, record_every)
            raise
        k += done
        if progress is not None and (k // 500 > (k - done) // 500 or k == n_steps):
            progress(k, n_steps)
    _copy_record(out, record, row, plant, dt, record_every)
    return row


def _copy_record(out: dict[str, np.ndarray], record: np.ndarray, rows: int, plant, dt: float,
                 record_every: int) -> None:
    for j, name in enumerate(NATIVE_COLUMNS):
        out[name][:rows, 0] = record[:rows, j] if name != "diagnosis_flag" else record[:rows, j] != 0.0
    out["t_s"][:rows] = (np.arange(rows) + 1) * record_every * dt
