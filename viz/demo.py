"""A short open-loop-demanded multibody run recorded with :class:`viz.recorder.RerunRecorder`.

The disc turns at the bench speed (forward or backward) while a rig servo on the
motor angle (true states; a test-bench tool like the one in
:mod:`ewb_mj.statics`, not a wheel-control-unit controller) ramps the clamp force
to a target and holds it: forward braking moves the wedge along +x, backward
along -x. Poses, contacts and the signals of the recorder's blueprint are logged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ewb_mj.mujoco_plant import MujocoPlant
from ewb_mj.params import BrakeParameters
from ewb_mj.reduced import static_operating_point

from .recorder import RerunRecorder

__all__ = ["record_open_loop_demo", "DemoResult", "MotorAngleServo", "DIRECTIONS"]

DIRECTIONS = ("forward", "backward")


class MotorAngleServo:
    """Rig servo: PD on the motor angle about the static angle of the ramped force target.

    An integral on the clamp-force error trims the angle reference; the static
    screw torque is fed forward as voltage.

    Parameters
    ----------
    params : the parameter set.
    mu : friction coefficient the static operating point is computed for.
    direction : ``"forward"`` or ``"backward"``.
    clamp_force_n : force to reach, N.
    ramp_time_s : time of the linear ramp from 0 to the force, s.
    """

    KP_V_PER_RAD = 20.0
    KD_V_S_PER_RAD = 0.025
    KI_RAD_PER_N_S = 0.01

    def __init__(self, params: BrakeParameters, mu: float, direction: str, clamp_force_n: float,
                 ramp_time_s: float) -> None:
        self.p = params
        self.sign = 1 if direction == "forward" else -1
        self.force_n = clamp_force_n
        self.ramp_time_s = ramp_time_s
        self.op = static_operating_point(params, mu, direction, clamp_force_n)
        self.integral_rad = 0.0

    def target_n(self, t_s: float) -> float:
        """Ramped force target at ``t_s``, N."""
        return min(1.0, t_s / self.ramp_time_s) * self.force_n

    def voltage(self, t_s: float, state: np.ndarray, clamp_force_n: float, dt_s: float) -> float:
        """Motor voltage for the true state ``(x_W, v_W, theta_M, omega_M, i_M)``, V."""
        p = self.p
        frac = min(1.0, t_s / self.ramp_time_s)
        self.integral_rad += self.sign * self.KI_RAD_PER_N_S * (frac * self.force_n - clamp_force_n) * dt_s
        theta_ref = frac * self.op["motor_angle_rad"] + self.integral_rad
        tau_ff = frac * self.op["spindle_force_axial_n"] * p.screw_ratio_m_per_rad
        return (p.motor_resistance_ohm * tau_ff / p.motor_torque_constant_nm_per_a
                + self.KP_V_PER_RAD * (theta_ref - state[2]) - self.KD_V_S_PER_RAD * state[3])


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
    servo = MotorAngleServo(params, mu, direction, clamp_force_n, ramp_time_s=0.4 * duration_s)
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
            u = servo.voltage(t, x, float(plant.clamp_force_n[0]), dt)
            meas = plant.step(u)
    size = path.stat().st_size if path is not None and Path(path).exists() else 0
    return DemoResult(path=None if path is None else Path(path), frame_time_s=np.array(frames_t),
                      frame_wedge_x_m=np.array(frames_x), signal_time_s=np.array(sig_t),
                      signals={k: np.array(v) for k, v in sig.items()}, size_bytes=size)
