"""The multibody plant: the MJCF caliper stepped by MuJoCo, with the pad friction
and the roller-screw efficiency applied in the loop.

Per physics step, for every simulation of the batch:

1. each pad's normal force ``N_i`` is read from its contact (``touch`` sensor of
   the previous step);
2. the Coulomb law ``F_i = mu N_i tanh(v_slip,i / v_reg)`` acts on the pad at its
   contact along the disc's surface motion, and ``-F_i`` on the disc at the same
   point (``J_i`` below, from ``mj_jac`` at the contact points);
3. the roller screw's efficiency loss, a load-dependent Coulomb torque on the
   spindle: ``tau_loss = -c L/(2 pi) |F_ax| tanh(omega_M / omega_reg)`` with
   ``c = 1/eta_f - 1`` when the motor drives the load and ``c = 1 - eta_b`` when
   the load back-drives it (``screw_model="efficiency"``);
4. ``mj_step``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .builder import caliper_mjcf
from .params import BrakeParameters
from .plant import BrakePlant, Measurement

__all__ = ["MujocoPlant", "compile_model", "DISC_MODES"]

DISC_MODES = ("bench", "free")


class SimulationDiverged(RuntimeError):
    """The multibody simulation produced a non-finite or out-of-range state."""


def compile_model(p: BrakeParameters) -> mujoco.MjModel:
    """Compile the caliper model (without visual meshes) for a parameter set."""
    return mujoco.MjModel.from_xml_string(caliper_mjcf(p, visual_meshes=False))


class MujocoPlant(BrakePlant):
    """A batch of multibody caliper simulations.

    Parameters
    ----------
    params : the parameter set (the model is compiled from it).
    batch_size : number of simulations.
    control_period_s : time of one :meth:`step`; a whole number of physics steps.
    disc_mode : ``"bench"`` (the roller bench's speed-controlled drum holds the
        disc speed) or ``"free"`` (the disc turns with the rig inertia and is
        braked to a stop).
    seed : sensor noise seed.
    """

    def __init__(self, params: BrakeParameters, batch_size: int = 1, control_period_s: float = 1e-4,
                 disc_mode: str = "bench", seed: int | None = 0) -> None:
        super().__init__(params, batch_size, control_period_s, seed)
        if disc_mode not in DISC_MODES:
            raise ValueError(f"disc_mode: must be one of {', '.join(DISC_MODES)}, got {disc_mode!r}")
        self.model = compile_model(params)
        m = self.model
        n_sub = control_period_s / m.opt.timestep
        if abs(n_sub - round(n_sub)) > 1e-6 or round(n_sub) < 1:
            raise ValueError(
                f"control_period_s: must be a whole multiple of the timestep {m.opt.timestep} s, got {control_period_s}"
            )
        self.substeps = int(round(n_sub))
        self.disc_mode = disc_mode
        self._disc_act = m.actuator("disc_speed").id
        self._motor_act = m.actuator("motor").id
        self._disc_dof = m.joint("disc_rotation").dofadr[0]
        if disc_mode == "free":
            # The rig's rotating inertia joins the disc; the drum's speed control is off.
            m.dof_armature[self._disc_dof] += params.rig_inertia_kg_m2
            m.actuator_gainprm[self._disc_act, 0] = 0.0
            m.actuator_biasprm[self._disc_act, 2] = 0.0
        self.data = [mujoco.MjData(m) for _ in range(self.batch_size)]
        self._q = {n: m.joint(n).qposadr[0] for n in ("wedge_x", "wedge_y", "spindle_rotation", "caliper_bridge",
                                                         "disc_rotation", "nut_travel", "rod_swing", "caliper_guide")}
        self._v = {n: m.joint(n).dofadr[0] for n in ("wedge_x", "spindle_rotation", "disc_rotation")}
        self._touch = (m.sensor("pad_inner_normal_force").adr[0], m.sensor("pad_outer_normal_force").adr[0])
        self._screw = m.tendon("screw").id
        self._pad_jac = self._pad_jacobians()
        self._ratio = params.screw_ratio_m_per_rad
        self._loss_drive = 1.0 / params.screw_efficiency_driving - 1.0
        self._loss_back = 1.0 - params.screw_efficiency_backdriving
        self._use_efficiency = params.screw_model == "efficiency"
        self.pad_friction_n = np.zeros((self.batch_size, 2))
        self.pad_normal_n = np.zeros((self.batch_size, 2))
        self.reset()

    # --- set-up -----------------------------------------------------------------------
    def _pad_jacobians(self) -> np.ndarray:
        """Generalised force per newton of friction at each pad contact, (2, nv).

        Row i is ``d(x_pad - x_disc)/dq`` along the caliper's x axis at pad i's
        contact point: the friction force on the pad and its reaction on the disc.
        """
        m = self.model
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.keyframe("released").id)
        mujoco.mj_forward(m, d)
        x_axis = d.xmat[m.body("caliper").id].reshape(3, 3)[:, 0]
        rows = []
        for body, geom, sign in (("pad_inner", "pad_inner_contact", 1.0), ("pad_outer", "pad_outer_contact", -1.0)):
            gid = m.geom(geom).id
            # Contact point: the sphere's surface point on the disc face.
            y_axis = d.xmat[m.body("caliper").id].reshape(3, 3)[:, 1]
            point = d.geom_xpos[gid] + sign * m.geom_size[gid, 0] * y_axis
            jp = np.zeros((3, m.nv))
            jd = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jp, None, point, m.body(body).id)
            mujoco.mj_jac(m, d, jd, None, point, m.body("disc").id)
            rows.append(x_axis @ (jp - jd))
        return np.array(rows)

    # --- interface --------------------------------------------------------------------
    def reset(self, state: np.ndarray | None = None) -> Measurement:
        m = self.model
        key = m.keyframe("released").id
        for d in self.data:
            mujoco.mj_resetDataKeyframe(m, d, key)
        if state is not None:
            state = np.broadcast_to(np.asarray(state, dtype=float), (self.batch_size, 5))
            a = self.params.wedge_angle_rad
            for d, x in zip(self.data, state):
                d.qpos[self._q["wedge_x"]] = x[0]
                d.qpos[self._q["wedge_y"]] = abs(x[0]) * math.tan(a)
                d.qvel[self._v["wedge_x"]] = x[1]
                d.qpos[self._q["spindle_rotation"]] = x[2]
                d.qvel[self._v["spindle_rotation"]] = x[3]
                d.act[0] = x[4]
        for d in self.data:
            mujoco.mj_forward(m, d)
        self.time_s = 0.0
        self.pad_friction_n[:] = 0.0
        self._normal_filtered = np.zeros((self.batch_size, 2))
        self.last_voltage_v = np.zeros(self.batch_size)
        return self.measure()

    def set_disc_speed(self, speed_rad_s: np.ndarray | float) -> None:
        speed = np.broadcast_to(np.asarray(speed_rad_s, dtype=float), (self.batch_size,))
        for d, w in zip(self.data, speed):
            if self.disc_mode == "bench":
                d.ctrl[self._disc_act] = w
            d.qvel[self._disc_dof] = w

    def set_disc_target(self, speed_rad_s: np.ndarray | float) -> None:
        """Change only the bench drum's speed demand (the disc follows through its speed control)."""
        speed = np.broadcast_to(np.asarray(speed_rad_s, dtype=float), (self.batch_size,))
        for d, w in zip(self.data, speed):
            d.ctrl[self._disc_act] = w

    def _advance(self, motor_voltage_v: np.ndarray) -> None:
        m = self.model
        jac = self._pad_jac
        v_reg = self.params.pad_slip_regularisation_m_s
        w_reg = self.params.screw_friction_regularisation_rad_s
        k_ax, d_ax = m.tendon_stiffness[self._screw], m.tendon_damping[self._screw]
        sdof = self._v["spindle_rotation"]
        ti, to = self._touch
        filt = self._normal_filtered
        lag = min(1.0, m.opt.timestep / self.params.pad_friction_lag_s)
        for b, d in enumerate(self.data):
            d.ctrl[self._motor_act] = motor_voltage_v[b]
            mu = self.friction_coefficient[b]
            for _ in range(self.substeps):
                normal = np.array((d.sensordata[ti], d.sensordata[to]))
                # First-order lag of the normal force seen by the friction law: it
                # keeps the explicit friction from feeding the stiff contacts'
                # kHz modes; unit DC gain, so mu F_N holds exactly in steady state.
                filt[b] += lag * (normal - filt[b])
                slip = -(jac @ d.qvel)
                friction = mu * filt[b] * np.tanh(slip / v_reg)
                qfrc = friction @ jac
                if self._use_efficiency:
                    f_ax = k_ax * d.ten_length[self._screw] + d_ax * d.ten_velocity[self._screw]
                    omega = d.qvel[sdof]
                    c = self._loss_drive if f_ax * omega > 0 else self._loss_back
                    qfrc[sdof] -= c * self._ratio * abs(f_ax) * math.tanh(omega / w_reg)
                d.qfrc_applied[:] = qfrc
                mujoco.mj_step(m, d)
            self.pad_friction_n[b] = friction
            self.pad_normal_n[b] = normal
        self._check_finite()

    def _check_finite(self) -> None:
        for b, d in enumerate(self.data):
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and np.all(np.isfinite(d.act))):
                raise SimulationDiverged(
                    f"simulation {b} diverged at t = {self.time_s:.6f} s (non-finite state); reduce timestep_s"
                )

    # --- states -----------------------------------------------------------------------
    @property
    def true_state(self) -> np.ndarray:
        q, v = self._q, self._v
        return np.array([
            (d.qpos[q["wedge_x"]], d.qvel[v["wedge_x"]], d.qpos[q["spindle_rotation"]], d.qvel[v["spindle_rotation"]],
             d.act[0])
            for d in self.data
        ])

    @property
    def caliper_deflection_m(self) -> np.ndarray:
        """Deflection of the caliper bridge, m."""
        return np.array([d.qpos[self._q["caliper_bridge"]] for d in self.data])

    @property
    def clamp_force_n(self) -> np.ndarray:
        defl = self.caliper_deflection_m
        p = self.params
        if p.caliper_stiffness_law == "linear":
            return p.caliper_stiffness_n_per_m * defl
        return p.caliper_k1_n_per_m * defl + p.caliper_k3_n_per_m3 * defl**3

    @property
    def brake_torque_nm(self) -> np.ndarray:
        disc = self._disc_dof
        # Torque of the pads' friction on the disc, sign chosen so that braking a
        # forward-turning disc is positive.
        return np.array([-(f @ self._pad_jac[:, disc]) for f in self.pad_friction_n])

    @property
    def disc_speed_rad_s(self) -> np.ndarray:
        return np.array([d.qvel[self._disc_dof] for d in self.data])

    @property
    def spindle_force_n(self) -> np.ndarray:
        """Axial screw force F_ax, N (positive pushes the nut along the spindle axis)."""
        m = self.model
        k, c = m.tendon_stiffness[self._screw], m.tendon_damping[self._screw]
        return np.array([k * d.ten_length[self._screw] + c * d.ten_velocity[self._screw] for d in self.data])

    @property
    def motor_torque_nm(self) -> np.ndarray:
        """Electromagnetic motor torque k_M i_M, N m."""
        return self.true_state[:, 4] * self.params.motor_torque_constant_nm_per_a
