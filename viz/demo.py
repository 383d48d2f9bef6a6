"""A short open-loop-demanded multibody run recorded with :class:`ewb_mj.viz.recorder.RerunRecorder`.

The disc turns at the bench speed (forward or backward) while a rig servo on the
motor angle (true states; a test-bench tool like the one in
:mod:`ewb_mj.studies.statics`, not a wheel-control-unit controller) ramps the clamp force
to a target and holds it: forward braking moves the wedge along +x, backward
along -x. Poses, contacts and the signals of the recorder's blueprint are logged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ewb_mj.model.params import BrakeParameters
from ewb_mj.plants.multibody import MujocoPlant
from ewb_mj.studies.statics import RigServo
from ewb_mj.viz.recorder import RerunRecorder

__all__ = ["record_open_loop_demo", "DemoResult", "DIRECTIONS"]

DIRECTIONS = ("forward", "backward")


@dataclass
class DemoResult:
    """What a demo run logged, for checks and for the command's summary.

    Attributes
    ----------
    path : the recording written (or ``None`` when only spawned).
    frame_time_s, frame_wedge_x_m : simulated time and true wedge position x_W of
        every logged 3-D frame, s and m.
    signal_time_s : times of the logged signals, s.
    signals : name -> values logged at ``signal_time_s``.
    size_bytes : size of the recording file, bytes (0 when not saved).
    """

    path: Path | None
    frame_time_s: np.ndarray
    frame_wedge_x_m: np.ndarray
    signal_time_s: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    size_bytes: int = 0


def record_open_loop_demo(path: Path | None, params: BrakeParameters, direction: str = "forward",
                          duration_s: float = 1.0, *, clamp_force_n: float = 10e3, mu: float = 0.4,
                          exaggeration: float = 20.0, pose_rate_hz: float = 500.0,
                          scalar_rate_hz: float | None = None, spawn: bool = False) -> DemoResult:
    """Run the multibody caliper with a ramp-and-hold rig servo and record it.

    Parameters
    ----------
    path : ``.rrd`` file to write (``None`` with ``spawn=True`` only streams).
    params : the parameter set.
    direction : ``"forward"`` (disc turning forward, wedge to +x) or ``"backward"``.
    duration_s : simulated time, s; the force ramps over the first 40 %.
    clamp_force_n : force held at the end, N.
    mu : pad/disc friction coefficient.
    exaggeration : translation exaggeration of the scene (1 = true scale).
    pose_rate_hz : rate of the 3-D frames, Hz.
    scalar_rate_hz : rate of the signals, Hz (``None``: every control step).
    spawn : stream to a spawned viewer.

    Returns
    -------
    DemoResult
    """
    if direction not in DIRECTIONS:
        raise ValueError(f"direction: must be forward or backward, got {direction!r}")
    if not (math.isfinite(duration_s) and 0.0 < duration_s <= 60.0):
        raise ValueError(f"duration: must be in (0, 60] s, got {duration_s!r}")
    if not (math.isfinite(clamp_force_n) and 0.0 < clamp_force_n <= params.force_sensor_range_n):
        raise ValueError(f"clamp force: must be in (0, {params.force_sensor_range_n:g}] N, got {clamp_force_n!r}")
    dt = params.timestep_s
    plant = MujocoPlant(params, batch_size=1, control_period_s=dt)
    plant.set_friction(mu)
    plant.set_disc_speed((1 if direction == "forward" else -1) * params.bench_disc_speed_rad_s)
    servo = RigServo(params, mu, direction, clamp_force_n, ramp_time_s=0.4 * duration_s)
    model, data = plant.model, plant.data[0]
    rod_q = model.joint("rod_swing").qposadr[0]
    frames_t: list[float] = []
    frames_x: list[float] = []
    sig_t: list[float] = []
    sig: dict[str, list[float]] = {}
    recorder = RerunRecorder(path, params, model, exaggeration=exaggeration, spawn=spawn,
                             pose_rate_hz=pose_rate_hz, scalar_rate_hz=scalar_rate_hz)
    with recorder:
        recorder.log_static()
        meas = plant.measure()
        n_steps = int(round(duration_s / dt))
        for i in range(n_steps + 1):
            t = i * dt
            x = plant.true_state[0]
            if recorder.maybe_log_frame(t, data, plant.pad_friction_n[0]):
                frames_t.append(t)
                frames_x.append(float(data.qpos[model.joint("wedge_x").qposadr[0]]))
            values = {
                "demand_n": clamp_force_n,
                "trajectory_n": servo.target_n(t),
                "clamp_force_n": float(plant.clamp_force_n[0]),
                "clamp_force_measured_n": float(meas.clamp_force_n[0]),
                "motor_current_a": float(x[4]),
                "battery_current_a": float(plant.battery_current_a[0]),
                "motor_voltage_v": float(plant.last_voltage_v[0]),
                "wedge_position_m": float(x[0]),
                "motor_angle_rad": float(x[2]),
                "mu": mu,
                "diagnosis_flag": 0.0,
                "spindle_force_n": float(plant.spindle_force_n[0]),
                "brake_torque_nm": float(plant.brake_torque_nm[0]),
                "rod_angle_rad": float(data.qpos[rod_q]),
            }
            if recorder.log_scalars(t, values):
                sig_t.append(t)
                for k, v in values.items():
                    sig.setdefault(k, []).append(v)
            if i == n_steps:
                break
            u = servo.voltage(t, plant)
            meas = plant.step(u)
    size = path.stat().st_size if path is not None and Path(path).exists() else 0
    return DemoResult(path=None if path is None else Path(path), frame_time_s=np.array(frames_t),
                      frame_wedge_x_m=np.array(frames_x), signal_time_s=np.array(sig_t),
                      signals={k: np.array(v) for k, v in sig.items()}, size_bytes=size)
