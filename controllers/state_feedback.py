"""PI state feedback (Fox et al. 2006, Fig. 13): trajectory generator, outer PI
loop, output-weighted discrete Riccati regulator, steady-state Kalman filter and
a model-based current limiter.

Design (:func:`design_state_feedback`, one call per parameter set)
------------------------------------------------------------------
* The reduced model of :mod:`ewb_mj.reduced` at the design friction (mu = 1, the
  highest admitted: "the system can be stabilised more easily for lower mu"),
  discretised with a zero-order hold at the controller's sample time.
* ``riccati_regulator``: ``scipy.linalg.solve_discrete_are`` for the cost
  ``sum z' W z + r u^2`` with the outputs ``z = (F_N - F_ref, omega_M, i_M)``
  (an output weighting, as in the paper). With ``integral=True`` the integral
  of the force error is a sixth state of the design model, so the integral
  action is part of the Riccati solution (LQI) instead of a PI tuned around it.
* ``kalman_filter``: the dual Riccati equation for the measured outputs
  ``y = (F_N, theta_M, i_M)`` with the sensors' noise and a process noise that
  covers the unknown friction (a force on the wedge).
* Reference: the design model's steady state ``x_ss(F), u_ss(F)`` for the
  trajectory, so the regulator acts on ``x_hat - x_ss``.

The controller knows only the force demand, the wheel's direction and the
measured clamp force, motor angle and current. Backward braking uses the same
design made on the backward (rod) model; the wheel's direction picks the set.

``state-feedback-no-pi`` is the same regulator without integral action and
without the outer PI loop (the paper's Fig. 14).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from ewb_mj.params import BrakeParameters
from ewb_mj.plant import Measurement
from ewb_mj.reduced import ReducedModel, reduced_model

from .base import BrakeController
from .trajectory import TrajectoryGenerator

__all__ = [
    "StateFeedbackDesign",
    "design_state_feedback",
    "StateFeedbackController",
    "make_state_feedback",
    "make_state_feedback_no_pi",
    "closed_loop_static_gain",
    "closed_loop_matrices",
]


@dataclass(frozen=True)
class StateFeedbackDesign:
    """Gains of one direction's state feedback (SI units).

    ``u = u_ss(F_ref) - K (x_hat - x_ss(F_ref)) - k_i z`` with ``z`` the integral
    of ``F_ref - F_meas`` (N s) when ``integral``; ``x_hat`` from the filter-form
    Kalman estimator ``x_hat = x_pred + L (y - C x_pred - f)``.
    """

    direction: str
    mu_design: float
    sample_time_s: float
    Ad: np.ndarray
    Bd: np.ndarray
    ed: np.ndarray
    C: np.ndarray
    f: np.ndarray
    K: np.ndarray
    k_integral: float
    L: np.ndarray
    x_ss0: np.ndarray
    x_ss1: np.ndarray
    u_ss0: float
    u_ss1: float
    integral: bool
    input_kind: str = "voltage"
    current_bandwidth_rad_s: float = 0.0

    def steady_state(self, force_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Design model's steady state for clamp forces, ``(B, 5)`` and ``(B,)``."""
        force_n = np.asarray(force_n, dtype=float)
        return self.x_ss0 + force_n[:, None] * self.x_ss1, self.u_ss0 + self.u_ss1 * force_n


def _steady_state_affine(model: ReducedModel) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Steady state of the continuous model as an affine function of F_N."""
    a, b = model.A, model.B
    n = a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a
    m[:n, n] = b[:, 0]
    m[n, :n] = model.C[0]
    sol = []
    for force in (0.0, 1.0):
        rhs = np.concatenate([-model.e, [force - model.f[0]]])
        sol.append(np.linalg.solve(m, rhs))
    s0, s1 = sol[0], sol[1] - sol[0]
    return s0[:n], s1[:n], float(s0[n]), float(s1[n])


def design_state_feedback(p: BrakeParameters, *, direction: str = "forward", mu_design: float = 1.0,
                          sample_time_s: float = 1e-4, integral: bool = True, operating_force_n: float = 10e3,
                          force_error_scale_n: float = 50.0, speed_scale_rad_s: float = 1000.0,
                          current_scale_a: float = 200.0, voltage_scale_v: float = 12.0,
                          integral_scale_n_s: float = 0.5, wedge_disturbance_n: float = 2000.0,
                          torque_disturbance_nm: float = 0.05, voltage_disturbance_v: float = 0.5,
                          input_kind: str = "voltage", current_bandwidth_rad_s: float = 3000.0
                          ) -> StateFeedbackDesign:
    """Design the Riccati regulator and the Kalman filter for one direction.

    Parameters
    ----------
    p : parameter set.
    direction : ``"forward"`` or ``"backward"`` (the rod model, linearised at
        ``operating_force_n``).
    mu_design : friction coefficient of the design model.
    sample_time_s : controller sample time, s.
    integral : design the force integral into the regulator (LQI).
    force_error_scale_n, speed_scale_rad_s, current_scale_a, voltage_scale_v,
    integral_scale_n_s : output weighting ``W = diag(1/scale^2)``, ``r = 1/voltage_scale^2``.
    wedge_disturbance_n, torque_disturbance_nm, voltage_disturbance_v :
        process noise of the Kalman filter (1 sigma per sample), as a force on
        the wedge, a torque on the rotor and a voltage on the winding.
    input_kind : ``"voltage"`` (the full model, u = motor voltage) or
        ``"current"`` (the hybrid: the input is the demand of an inner current
        loop of bandwidth ``current_bandwidth_rad_s``; ``voltage_scale_v`` then
        weighs amperes).
    """
    if input_kind not in ("voltage", "current"):
        raise ValueError(f"input_kind: must be voltage or current, got {input_kind!r}")
    # The design model is the paper's linear one (linear caliper, K_Cal): a
    # nonlinear caliper's linearisation at operating_force_n carries an affine
    # offset that would misplace the released brake (1.9 kN at zero demand).
    model = reduced_model(p.replace(caliper_stiffness_law="linear"), mu_design, direction, operating_force_n)
    if input_kind == "current":
        model = _current_input_model(model, current_bandwidth_rad_s)
    n = model.A.shape[0]
    ad, bd, ed = model.discretize(sample_time_s)
    c = model.C
    # Output weighting z = (F_N, omega_M, i_M).
    cz = np.vstack([c[0], np.eye(5)[3], np.eye(5)[4]])
    w = np.diag([1.0 / force_error_scale_n**2, 1.0 / speed_scale_rad_s**2, 1.0 / current_scale_a**2])
    q = cz.T @ w @ cz
    r = np.array([[1.0 / voltage_scale_v**2]])
    if integral:
        # z[k+1] = z[k] + T (F_ref - F_N): augmented (regulation: F_ref = 0).
        a_aug = np.zeros((n + 1, n + 1))
        a_aug[:n, :n] = ad
        a_aug[n, :n] = -sample_time_s * c[0]
        a_aug[n, n] = 1.0
        b_aug = np.vstack([bd, [[0.0]]])
        q_aug = np.zeros((n + 1, n + 1))
        q_aug[:n, :n] = q
        q_aug[n, n] = 1.0 / integral_scale_n_s**2
        pr = solve_discrete_are(a_aug, b_aug, q_aug, r)
        k_aug = np.linalg.solve(r + b_aug.T @ pr @ b_aug, b_aug.T @ pr @ a_aug)[0]
        k, k_int = k_aug[:n], float(k_aug[n])
    else:
        pr = solve_discrete_are(ad, bd, q, r)
        k = np.linalg.solve(r + bd.T @ pr @ bd, bd.T @ pr @ ad)[0]
        k_int = 0.0
    # Steady-state Kalman filter (filter form).
    lsb = p.force_sensor_range_n / (2**p.force_sensor_bits - 1)
    count = 2 * math.pi / p.encoder_counts_per_rev
    noise = [p.force_sensor_noise_std_n**2 + lsb**2 / 12, count**2 / 12, max(p.current_sensor_noise_std_a, 1e-3)**2]
    rn = np.diag(noise[: c.shape[0]])
    g = np.zeros((n, n - 2))
    g[1, 0] = sample_time_s / p.wedge_mass_kg
    g[3, 1] = sample_time_s / p.motor_inertia_kg_m2
    sigmas = [wedge_disturbance_n**2, torque_disturbance_nm**2]
    if n == 5:
        g[4, 2] = sample_time_s / p.motor_inductance_h
        sigmas.append(voltage_disturbance_v**2)
    qn = g @ np.diag(sigmas) @ g.T
    pk = solve_discrete_are(ad.T, c.T, qn, rn)
    gain = pk @ c.T @ np.linalg.inv(c @ pk @ c.T + rn)
    x0, x1, u0, u1 = _steady_state_affine(model)
    return StateFeedbackDesign(direction, mu_design, sample_time_s, ad, bd[:, 0], ed, c, model.f, k, k_int, gain,
                               x0, x1, u0, u1, integral, input_kind,
                               current_bandwidth_rad_s if input_kind == "current" else 0.0)


def _current_input_model(model: ReducedModel, bandwidth_rad_s: float) -> ReducedModel:
    """The reduced model with the current demand as input.

    The inner PI current loop (its zero cancels the winding pole, back-EMF fed
    forward) closes to ``i_M' = w_c (i_ref - i_M)``: that replaces the
    ``motor_current`` equation.
    """
    a = model.A.copy()
    a[4] = 0.0
    a[4, 4] = -bandwidth_rad_s
    b = np.zeros((5, 1))
    b[4, 0] = bandwidth_rad_s
    e = model.e.copy()
    e[4] = 0.0
    return ReducedModel(a, b, model.C, model.D, e, model.f, model.mu, model.direction, model.operating_state)


def closed_loop_matrices(p: BrakeParameters, design: StateFeedbackDesign, mu: float,
                         operating_force_n: float = 10e3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete closed loop of the reduced plant at ``mu`` with the controller.

    State ``(x, x_hat, z)`` (5 + 5 + 1 with integral), input: the force
    reference (trajectory), output: the clamp force. No limits, no noise. The
    outer PI loop (if any) is not included here; the LQI integral is.
    Returns ``(A_cl, B_cl, C_cl)`` of the deviation from the affine offsets.
    """
    plant = reduced_model(p, mu, design.direction, operating_force_n)
    if design.input_kind == "current":
        # The hybrid: the plant as its state feedback sees it, behind the current loop.
        plant = _current_input_model(plant, design.current_bandwidth_rad_s)
    ap, bp, _ = plant.discretize(design.sample_time_s)
    bp = bp[:, 0]
    c = design.C
    n = 11 if design.integral else 10
    a = np.zeros((n, n))
    b = np.zeros(n)
    # u = u_ss1 r - K (x_hat - x_ss1 r) - k_i z
    ku = -design.K
    kz = -design.k_integral
    ur = design.u_ss1 + design.K @ design.x_ss1
    # plant: x+ = Ap x + Bp u
    a[:5, :5] = ap
    a[:5, 5:10] = np.outer(bp, ku)
    b[:5] = bp * ur
    # estimator (filter form): x_pred+ = Ad x_hat + Bd u; x_hat+ = x_pred+ + L (C x+ - C x_pred+)
    i_lc = np.eye(5) - design.L @ c
    pred_x_hat = design.Ad + np.outer(design.Bd, ku)
    a[5:10, 5:10] = i_lc @ pred_x_hat
    a[5:10, :5] = design.L @ c @ ap
    a[5:10, 5:10] += design.L @ c @ np.outer(bp, ku)
    b[5:10] = i_lc @ design.Bd * ur + design.L @ c @ bp * ur
    if design.integral:
        a[:5, 10] = bp * kz
        a[5:10, 10] = i_lc @ design.Bd * kz + design.L @ c @ bp * kz
        # z+ = z + T (r - F_N), F_N measured = C0 x
        a[10, :5] = -design.sample_time_s * c[0]
        a[10, 10] = 1.0
        b[10] = design.sample_time_s
    c_out = np.zeros(n)
    c_out[:5] = plant.C[0]
    return a, b, c_out


def closed_loop_static_gain(p: BrakeParameters, design: StateFeedbackDesign, mu_values,
                            operating_force_n: float = 10e3) -> np.ndarray:
    """Static gain clamp force / force reference of the closed loop against mu.

    Observer included (it runs on the design model while the plant has ``mu``).
    Returns ``(len(mu_values), 2)``: the gain and the spectral radius of the
    closed loop (below 1: stable).
    """
    out = []
    for mu in mu_values:
        a, b, c = closed_loop_matrices(p, design, float(mu), operating_force_n)
        rho = float(np.max(np.abs(np.linalg.eigvals(a))))
        gain = float(c @ np.linalg.solve(np.eye(a.shape[0]) - a, b))
        out.append((gain, rho))
    return np.array(out)


class StateFeedbackController(BrakeController):
    """PI state feedback with trajectory generator and model-based current limiter.

    Parameters
    ----------
    params : parameter set.
    base_period_s : period of :meth:`update`, s.
    sample_time_s : state-feedback sample time, a multiple of the base period, s.
    outer_pi : with the outer PI loop and the integral in the regulator (the
        complete structure, Fig. 15); without, the paper's Fig. 14.
    current_limit_a : motor current limit of the model-based limiter, A.
    power_limit_w : optional limit of the motor's electrical power, W.
    trajectory_mode : ``"comfort"`` or ``"abs"``.
    reference_time_constant_s : time constant of the TG's comfort shaping
        (critically damped, second order), s; 0 disables it.
    pi_gain, pi_integral_per_s : an additional outer PI on the force error (N
        per N, 1/s) on top of the integral designed into the regulator (0: off).
    release_threshold_n : below this reference the brake counts as released
        and the integrators are held at zero, N.
    """

    name = "state-feedback"

    def __init__(self, params: BrakeParameters, base_period_s: float = 1e-4, *, sample_time_s: float | None = None,
                 outer_pi: bool = True, current_limit_a: float = 80.0, power_limit_w: float | None = None,
                 trajectory_mode: str = "comfort", reference_time_constant_s: float = 0.025,
                 pi_gain: float = 0.0, pi_integral_per_s: float = 0.0, release_threshold_n: float = 200.0,
                 design_options: dict | None = None) -> None:
        super().__init__(base_period_s)
        self.params = params
        ts = base_period_s if sample_time_s is None else sample_time_s
        ratio = ts / base_period_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"sample_time_s: must be a multiple of the base period {base_period_s}, got {ts}")
        self.decimation = int(round(ratio))
        self.sample_time_s = ts
        self.outer_pi = outer_pi
        self.current_limit_a = float(current_limit_a)
        self.power_limit_w = power_limit_w
        self.reference_time_constant_s = float(reference_time_constant_s)
        self.pi_gain = float(pi_gain)
        self.pi_integral_per_s = float(pi_integral_per_s)
        self.release_threshold_n = float(release_threshold_n)
        opts = dict(design_options or {})
        opts.setdefault("integral", outer_pi)
        self.designs = {
            1: design_state_feedback(params, direction="forward", sample_time_s=ts, **opts),
            -1: design_state_feedback(params, direction="backward", sample_time_s=ts, **opts),
        }
        self._fast = {sign: self._precompute(d) for sign, d in self.designs.items()}
        self.trajectory = TrajectoryGenerator(params, mode=trajectory_mode, sample_time_s=base_period_s,
                                              current_limit_a=current_limit_a)
        if not outer_pi:
            self.name = "state-feedback-no-pi"
        self.reset(1)

    def set_trajectory_mode(self, mode: str) -> None:
        """Switch the trajectory generator between ``"comfort"`` and ``"abs"``."""
        self.trajectory.set_mode(mode)

    def reset(self, batch_size: int) -> None:
        super().reset(batch_size)
        b = self.batch_size
        self.trajectory.reset(b)
        self._sign = np.ones(b)
        self._x_hat = np.zeros((b, self.designs[1].Ad.shape[0]))
        self._z = np.zeros(b)
        self._pi_integral = np.zeros(b)
        self._u = np.zeros(b)
        self._ref = np.zeros(b)
        self._ref_rate = np.zeros(b)
        self._count = 0
        self.reference_n = np.zeros(b)

    # --- pieces --------------------------------------------------------------------------
    def _shape(self, target_n: np.ndarray) -> np.ndarray:
        """Comfort shaping: a critically damped second-order reference model."""
        tau = self.reference_time_constant_s
        if tau <= 0:
            self._ref = target_n.copy()
            return self._ref
        dt = self.base_period_s
        w = 1.0 / tau
        acc = w * w * (target_n - self._ref) - 2.0 * w * self._ref_rate
        self._ref_rate = self._ref_rate + dt * acc
        self._ref = self._ref + dt * self._ref_rate
        return self._ref

    def _limit(self, u: np.ndarray, current_a: np.ndarray, speed_rad_s: np.ndarray) -> np.ndarray:
        """Model-based current (and power) limiter on the voltage command.

        The voltage that would hold the current at the limit at the present
        (estimated) speed bounds the command: ``u = k_M omega +- R_M I_max``.
        """
        p = self.params
        back_emf = p.motor_torque_constant_nm_per_a * speed_rad_s
        hi = back_emf + p.motor_resistance_ohm * self.current_limit_a
        lo = back_emf - p.motor_resistance_ohm * self.current_limit_a
        u = np.clip(u, lo, hi)
        if self.power_limit_w is not None:
            # u i <= P_max, with i from the motor's steady state at this voltage.
            i_next = (u - back_emf) / p.motor_resistance_ohm
            over = u * i_next > self.power_limit_w
            if np.any(over):
                # Solve u (u - e) / R = P for the root nearest the back-EMF.
                disc = np.sqrt(back_emf**2 + 4.0 * p.motor_resistance_ohm * self.power_limit_w)
                root = np.where(i_next > 0, 0.5 * (back_emf + disc), 0.5 * (back_emf - disc))
                u = np.where(over, root, u)
        return np.clip(u, -p.supply_voltage_v, p.supply_voltage_v)

    def _regulate(self, g: dict, sel, y_all: np.ndarray, ref: np.ndarray, m: Measurement) -> np.ndarray:
        """Kalman update, regulator, limiter and integrators for the members ``sel``."""
        y = y_all[sel, : g["ny"]]
        r = ref[sel]
        f_meas = m.clamp_force_n[sel]
        flagged = self._sensor_failed[sel]
        if np.any(flagged):
            # Degraded mode once the diagnosis has found the force reading frozen
            # (a stuck sensor): the filter replaces the reading by its own
            # prediction, so it runs on the motor angle and current alone, and
            # the force integrators are held. A tracking deviation alone (the
            # force lagging the trajectory) keeps the sensor in the loop.
            x_pred = self._x_hat[sel] @ g["Ad"].T + np.outer(self._u[sel], g["Bd"]) + g["ed"]
            f_pred = x_pred @ g["C0"] + g["f0"]
            y = y.copy()
            y[:, 0] = np.where(flagged, f_pred, y[:, 0])
            f_meas = np.where(flagged, f_pred, f_meas)
        x_hat = self._x_hat[sel] @ g["P"].T + np.outer(self._u[sel], g["Bp"]) + g["c"] + y @ g["L"].T
        self._x_hat[sel] = x_hat
        error = np.where(flagged, 0.0, r - f_meas)
        f_ref = r + self.pi_gain * error + self._pi_integral[sel] if self.outer_pi else r
        z = self._z[sel]
        u = g["a0"] + g["a1"] * f_ref - x_hat @ g["K"] - g["ki"] * z
        u_lim = self._limit(u, m.motor_current_a[sel], x_hat[:, 3])
        if self.outer_pi:
            # Conditional integration: hold the integrators while the command is
            # limited, and keep them at zero while released: the force sensor
            # reads only positive forces (its noise is clipped at 0), so an
            # integral at zero demand would wind the wedge onto the other flank.
            released = r < self.release_threshold_n
            free = (np.abs(u_lim - u) < 1e-9) & ~released
            keep = ~released
            self._z[sel] = keep * (z + free * (self.sample_time_s * error))
            self._pi_integral[sel] = keep * (self._pi_integral[sel]
                                             + free * (self.sample_time_s * self.pi_integral_per_s * error))
        return u_lim

    @staticmethod
    def _precompute(d: StateFeedbackDesign) -> dict:
        """Fold the filter-form Kalman step and the reference into a few matrices."""
        i_lc = np.eye(d.Ad.shape[0]) - d.L @ d.C
        return {
            "P": i_lc @ d.Ad, "Bp": i_lc @ d.Bd, "c": i_lc @ d.ed - d.L @ d.f, "L": d.L, "ny": d.C.shape[0],
            "K": d.K, "ki": d.k_integral, "a0": d.u_ss0 + d.K @ d.x_ss0, "a1": d.u_ss1 + d.K @ d.x_ss1,
            "Ad": d.Ad, "Bd": d.Bd, "ed": d.ed, "C0": d.C[0], "f0": float(d.f[0]),
        }

    def update(self, t_s: float, demand_n: np.ndarray, measurement: Measurement) -> np.ndarray:
        m = measurement
        wheel = np.asarray(m.wheel_direction, dtype=float)
        self._sign = np.where(wheel != 0, np.sign(wheel), self._sign)
        traj = self.trajectory.update(t_s, demand_n, self._sign)
        ref = self._shape(traj)
        # The comfort shaping is the last stage of the trajectory generator: the
        # loop follows ``ref``, so that is what is logged and diagnosed against.
        self.trajectory_n = ref.copy()
        self.diagnosis_flag = self.trajectory.diagnose_against(t_s, ref, m.clamp_force_n).copy()
        self.diagnosis_time_s = self.trajectory.diagnosis_time_s.copy()
        causes = self.trajectory.diagnosis_cause
        self._sensor_failed = self.diagnosis_flag & np.array([c == "frozen" for c in causes]) \
            if np.any(self.diagnosis_flag) else np.zeros(self.batch_size, dtype=bool)
        self._count += 1
        if (self._count - 1) % self.decimation:
            return self._u
        y_all = np.column_stack([m.clamp_force_n, m.motor_angle_rad, m.motor_current_a])
        first = self._sign[0]
        if np.all(self._sign == first):
            u_new = self._regulate(self._fast[int(first)], slice(None), y_all, ref, m)
        else:
            u_new = np.empty(self.batch_size)
            for sign in (1, -1):
                sel = np.flatnonzero(self._sign == sign)
                if sel.size:
                    u_new[sel] = self._regulate(self._fast[sign], sel, y_all, ref, m)
        self._u = u_new
        self.reference_n = ref.copy()
        return self._u


def make_state_feedback(params: BrakeParameters, base_period_s: float = 1e-4, **options) -> StateFeedbackController:
    """The complete structure: TG, outer PI (integral designed into the Riccati regulator), limiter."""
    return StateFeedbackController(params, base_period_s, outer_pi=True, **options)


def make_state_feedback_no_pi(params: BrakeParameters, base_period_s: float = 1e-4,
                              **options) -> StateFeedbackController:
    """Without the outer PI loop (the paper's Fig. 14)."""
    return StateFeedbackController(params, base_period_s, outer_pi=False, **options)
