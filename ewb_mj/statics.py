"""Statics of the caliper, computed by running the multibody model to equilibrium.

The disc turns at the bench speed (forward or backward) while a rig servo on
the motor (true states; a test-bench tool, not a wheel-control-unit controller)
brings the clamp force to the requested value and holds it. Once the mechanism
has settled, the forces are read from the model: the axial screw force from the
screw tendon, the flank forces and penetrations from the contacts, the pad
friction from the applied Coulomb law, the brake torque from its reaction on
the disc.

The analytic references come from the reduced model's static balance
(:func:`ewb_mj.reduced.static_spindle_force_n`), so a test can compare the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .mujoco_plant import MujocoPlant
from .params import BrakeParameters
from .reduced import max_holdable_force_n, static_operating_point

__all__ = ["solve_statics", "StaticsResult", "DIRECTIONS"]

DIRECTIONS = ("forward", "backward")


@dataclass
class StaticsResult:
    """Statics at one operating point (SI units; see :func:`solve_statics`)."""

    values: dict

    def to_dict(self) -> dict:
        return dict(self.values)


def direction_sign(direction: str) -> int:
    """+1 for forward braking, -1 for backward; ValueError otherwise."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction: must be forward or backward, got {direction!r}")
    return 1 if direction == "forward" else -1


def solve_statics(p: BrakeParameters, mu: float, direction: str, clamp_force_n: float,
                  settle_time_s: float = 0.6) -> dict:
    """Bring the multibody model to a held clamp force with the disc turning.

    Parameters
    ----------
    p : parameter set.
    mu : pad/disc friction coefficient.
    direction : ``"forward"`` or ``"backward"`` braking.
    clamp_force_n : requested clamp force, N.
    settle_time_s : simulated time of the ramp-and-hold, s.

    Returns
    -------
    dict
        ``holdable`` and ``max_holdable_force_n`` always; when holdable, the
        measured statics (clamp, spindle and flank forces, motor torque and
        current, friction ratio, brake torque, penetration, deflections).
    """
    sign = direction_sign(direction)
    if not (math.isfinite(mu) and 0.0 <= mu <= 1.5):
        raise ValueError(f"mu: must be in [0, 1.5], got {mu}")
    if not (math.isfinite(clamp_force_n) and 0.0 < clamp_force_n <= p.force_sensor_range_n):
        raise ValueError(f"force: must be in (0, {p.force_sensor_range_n:g}] N, got {clamp_force_n}")
    f_max = max_holdable_force_n(p, mu, direction)
    result: dict = {
        "mu": mu,
        "direction": direction,
        "requested_force_n": clamp_force_n,
        "holdable": bool(clamp_force_n <= f_max),
        "max_holdable_force_n": f_max,
    }
    if not result["holdable"]:
        return result

    op = static_operating_point(p, mu, direction, clamp_force_n)
    plant = MujocoPlant(p, batch_size=1, control_period_s=p.timestep_s)
    plant.set_friction(mu)
    plant.set_disc_speed(sign * p.bench_disc_speed_rad_s)
    m, d = plant.model, plant.data[0]
    ratio = p.screw_ratio_m_per_rad
    r, k = p.motor_resistance_ohm, p.motor_torque_constant_nm_per_a
    # Rig servo: PD on the motor angle around the static motor angle, integral on
    # the clamp force error, voltage feed-forward of the static torque.
    kp_v_per_rad, kd_v_s_per_rad, ki_rad_per_n_s = 20.0, 0.025, 0.01
    n_steps = int(round(settle_time_s / p.timestep_s))
    n_ramp = n_steps // 4
    integral = 0.0
    history = np.zeros((n_steps, 3))
    for i in range(n_steps):
        frac = min(1.0, (i + 1) / n_ramp)
        target = frac * clamp_force_n
        theta_ref = frac * op["motor_angle_rad"] + integral
        tau_ff = frac * op["spindle_force_axial_n"] * ratio
        x = plant.true_state[0]
        f_now = plant.clamp_force_n[0]
        # More force needs more motor angle forward, less (more negative) backward.
        integral += sign * ki_rad_per_n_s * (target - f_now) * p.timestep_s
        u = r * tau_ff / k + kp_v_per_rad * (theta_ref - x[2]) - kd_v_s_per_rad * x[3]
        plant.step(u)
        history[i] = (plant.clamp_force_n[0], x[3], plant.last_voltage_v[0])
    tail = history[-n_steps // 10:]
    settled = bool(np.ptp(tail[:, 0]) < 1e-3 * clamp_force_n + 1.0 and np.max(np.abs(tail[:, 1])) < 0.05)

    # --- read the model ------------------------------------------------------------
    f_ramp = {"ramp_forward": 0.0, "ramp_backward": 0.0}
    max_pen = 0.0
    force6 = np.zeros(6)
    for ci in range(d.ncon):
        c = d.contact[ci]
        names = {m.geom(c.geom1).name, m.geom(c.geom2).name}
        mujoco.mj_contactForce(m, d, ci, force6)
        max_pen = max(max_pen, -c.dist)
        for flank in f_ramp:
            if flank in names:
                f_ramp[flank] += force6[0]
    clamp = float(plant.clamp_force_n[0])
    f_ax = float(plant.spindle_force_n[0])
    normal = plant.pad_normal_n[0]
    friction = plant.pad_friction_n[0]
    x = plant.true_state[0]
    defl = float(plant.caliper_deflection_m[0])
    wedge_y = float(d.qpos[m.joint("wedge_y").qposadr[0]])
    # Spindle force "pushing the wedge in": the axial force times the sign of the
    # rod's transmission (forward +1, backward about -cos 2 alpha).
    spindle_in = f_ax * float(np.sign(op["rod_transmission"]))
    result.update({
        "settled": settled,
        "clamp_force_n": clamp,
        "pad_normal_force_inner_n": float(normal[0]),
        "pad_normal_force_outer_n": float(normal[1]),
        "spindle_force_n": spindle_in,
        "spindle_force_axial_n": f_ax,
        "analytic_spindle_force_n": float(op["spindle_force_in_n"]),
        "motor_torque_nm": float(k * x[4]),
        "motor_current_a": float(x[4]),
        "motor_voltage_v": float(plant.last_voltage_v[0]),
        "hold_power_w": float(plant.last_voltage_v[0] * x[4]),
        "motor_angle_rad": float(x[2]),
        "pad_friction_ratio": float(np.sum(np.abs(friction)) / np.sum(normal)),
        "brake_torque_nm": float(sign * plant.brake_torque_nm[0]),
        "analytic_brake_torque_nm": 2.0 * mu * clamp * p.effective_radius_m,
        "ramp_forward_force_n": f_ramp["ramp_forward"],
        "ramp_backward_force_n": f_ramp["ramp_backward"],
        "analytic_ramp_force_n": clamp * (math.cos(p.wedge_angle_rad) + mu * math.sin(p.wedge_angle_rad)),
        "max_penetration_m": max_pen,
        "caliper_deflection_m": defl,
        "wedge_position_m": float(x[0]),
        "wedge_normal_position_m": wedge_y,
        "clamp_stiffness_n_per_m": clamp / wedge_y if wedge_y > 0 else float("nan"),
        "caliper_secant_stiffness_n_per_m": clamp / defl if defl > 0 else float("nan"),
        "rod_angle_rad": float(d.qpos[m.joint("rod_swing").qposadr[0]]),
    })
    return result
