"""The compiled closed loop: one multibody simulation and its controller in numba.

:func:`ewb_mj.loop.runner.run_closed_loop` hands a run to :func:`run_native` when it
can (:func:`native_eligible`): a single :class:`ewb_mj.plants.multibody.MujocoPlant`
simulation, a controller with compiled loops (all of :mod:`ewb_mj.controllers` have
them), a scenario without faults or fail-safe (mu and the bench drum's speed may
change, as in ``fade`` and ``reversal``), and no per-sample hook. Everything runs
compiled: the controller (e.g. the cascaded controller's observer, current, rate
and force loops with its trajectory generator), the plant's pad friction and
screw loss, ``mj_step``, the divergence checks, the sensors and the recording of
every column of :class:`ewb_mj.controllers.closed_loop.RecordedRow`. Python takes over every
``CHECK_INTERVAL_S`` of simulated time for the plant's full divergence check and
the progress report.

The kernels are the same functions the Python path calls (:mod:`ewb_mj.plants.kernels`,
the controllers' kernels) and the sensor noise is the same random stream drawn
in blocks, so both paths give the same series to the last bit.

A controller offers its compiled loops through ``native_parts()`` returning
:class:`ewb_mj.controllers.closed_loop.NativeParts` (its step and its instance of
:func:`ewb_mj.controllers.closed_loop.run_steps`), and has ``start(measurement)``
and a ``sample_index``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ewb_mj.controllers.closed_loop import (
    DIVERGED,
    CaliperLaw,
    ClosedLoopRun,
    LoopIndex,
    NativeParts,
    PowerConfig,
    RecordedRow,
)

__all__ = ["native_eligible", "run_native"]


def native_eligible(plant, controller, scenario, *, on_sample=None) -> bool:
    """Whether :func:`run_native` can run this closed loop (else the Python loop does): one
    :class:`~ewb_mj.plants.multibody.MujocoPlant` simulation stepping the compiled ``mj_step``
    (not a user's model file), a controller with ``native_parts``, no faults and no fail-safe
    in the scenario, healthy sensors, no ``on_sample`` hook."""
    from ewb_mj.plants.multibody import MujocoPlant

    return (type(plant) is MujocoPlant and plant.batch_size == 1 and not plant.bindings_step
            and controller.native_parts() is not None and not scenario.faults and not scenario.fail_safe
            and on_sample is None and plant.sensors.healthy
            and bool(np.all(plant.available_voltage_v == plant.params.supply_voltage_v)))


def run_native(plant, controller, scenario, out: dict[str, np.ndarray], measurement, *, n_steps: int,
               record_every: int, mu_resolution: float, progress: Callable[[int, int], None] | None,
               hold=None) -> int:
    """Run the closed loop compiled, filling ``out`` (the runner's arrays); return the rows recorded.

    ``plant`` and ``controller`` are reset, the scenario applied at t = 0, and
    ``measurement`` is the plant's first reading; ``hold``: the run's
    :class:`ewb_mj.controllers.hold.StandstillHold` (state updated in place). A changing mu is applied in steps of
    ``mu_resolution`` (0: exact), as the Python loop does. Raises
    :class:`ewb_mj.plants.multibody.SimulationDiverged` as the Python loop would, with
    ``partial_rows`` set to the rows recorded before the failing step.
    """
    from ewb_mj.controllers.hold import StandstillHold
    from ewb_mj.plants.multibody import SimulationDiverged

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
    record = np.zeros((n_rows, len(RecordedRow._fields)))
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
        run = ClosedLoopRun(
            control_period_s=dt, trajectory_n=parts.trajectory_n, diagnosis_flag=parts.diagnosis_flag,
            demand_n=demand, mu_steps=mu_steps, disc_steps=disc_steps, disc_actuator=disc_actuator,
            load_steps=load_steps, views=plant._views[0], pads=plant.pad_state(0), pad_normal_n=plant.pad_normal_n[0],
            index=plant._index, config=plant._config, voltage_limit_v=limit, qpos=d.qpos, qvel=d.qvel, act=d.act,
            qfrc_constraint=d.qfrc_constraint, qfrc_applied=d.qfrc_applied, qfrc_passive=d.qfrc_passive,
            warning_number=d.warning.number, warnings_seen=plant._warnings_seen[0], state_index=state_index,
            caliper=caliper, noise=plant.sensors.draw_noise(count), sensor_config=plant.sensors.config,
            reading=reading, record=record, row0=row, record_every=record_every, power=power_config,
            hold_state=hold.state, hold_config=hold.config)
        done, row, status, u = parts.closed_loop(k, count, parts.arrays, run)
        controller.sample_index = k + done
        plant.friction_coefficient = np.array([mu_steps[k + done - 1]])
        plant._steps += done
        plant.time_s = plant._steps * dt
        plant.last_voltage_v = np.array([u])
        plant.load_torque_nm = np.array([load_steps[k + done - 1]])
        try:
            if status == DIVERGED or plant._steps % check_every == 0:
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
    for j, name in enumerate(RecordedRow._fields):
        out[name][:rows, 0] = record[:rows, j] if name != "diagnosis_flag" else record[:rows, j] != 0.0
    out["t_s"][:rows] = (np.arange(rows) + 1) * record_every * dt
