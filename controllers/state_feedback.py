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

import numba
import numpy as np
from scipy.linalg import solve_discrete_are

from ewb_mj.native_loop import NativeParts, measurement_arrays, run_steps
from ewb_mj.params import BrakeParameters
from ewb_mj.plant import Measurement
from ewb_mj.reduced import ReducedModel, reduced_model

from .base import BrakeController
from .cascaded import current_loop_update
from .trajectory import TrajectoryGenerator, tg_diagnose_member, tg_update_member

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


# --- compiled base sample ------------------------------------------------------------------
#: Layout of the controller's ``config`` array (for :func:`state_feedback_step`).
SF_CONFIG = ("base_period_s", "reference_time_constant_s", "sample_time_s", "decimation", "outer_pi", "pi_gain",
             "pi_integral_per_s", "release_threshold_n", "current_limiting", "current_limit_a",
             "motor_torque_constant_nm_per_a", "motor_resistance_ohm", "supply_voltage_v", "power_limit_w")
#: Rows of the controller's float state array (shape (len, B)).
SF_ROWS = ("direction_sign", "reference_n", "reference_rate_n_s", "force_integral_n_s", "pi_integral_n",
           "command", "regulated_reference_n")
_SIGN, _REF, _REF_RATE, _Z, _PI, _U, _REGULATED = range(7)


@numba.njit(cache=True, inline="always")
def _limit_command(u, speed_rad_s, cfg):  # pragma: no cover
    """The limiter: model-based current (and power) limit on a voltage, or a current clip."""
    limit_a = cfg[9]
    if cfg[8] != 0.0:
        return min(max(u, -limit_a), limit_a)
    k_m, r, supply, power = cfg[10], cfg[11], cfg[12], cfg[13]
    # The voltage that would hold the current at the limit at the estimated speed:
    # u = k_M omega +- R_M I_max.
    back_emf = k_m * speed_rad_s
    u = min(max(u, back_emf - r * limit_a), back_emf + r * limit_a)
    if not math.isnan(power):
        # u i <= P_max, with i from the motor's steady state at this voltage.
        i_next = (u - back_emf) / r
        if u * i_next > power:
            # Solve u (u - e) / R = P for the root nearest the back-EMF.
            disc = math.sqrt(back_emf * back_emf + 4.0 * r * power)
            u = 0.5 * (back_emf + disc) if i_next > 0 else 0.5 * (back_emf - disc)
    return min(max(u, -supply), supply)


@numba.njit(cache=True)
def state_feedback_step(k, t_s, arrays, demand_n, force_n, angle_rad, current_a, wheel_direction, voltage_v,
                        current_demand_a):  # pragma: no cover
    """Base sample ``k`` at ``t_s`` of the PI state feedback for a batch (``arrays``:
    :meth:`StateFeedbackController.inner_arrays`).

    Every base sample: the wheel's direction, the trajectory generator, the comfort
    shaping and the diagnosis against the shaped reference. Every ``decimation``
    samples: the filter-form Kalman step (in degraded mode, once the force reading is
    found frozen, on the filter's own force prediction), the regulator
    ``u = a0 + a1 F_ref - K x_hat - k_i z``, the limiter and the conditional
    integrators. With a current loop (hybrid) the command is a current demand and the
    PI current loop turns it into the voltage every base sample.
    """
    rows, x_hat, counts, cfg, tg = arrays[0], arrays[1], arrays[2], arrays[3], arrays[4]
    trajectory_log, flag_log, time_log = arrays[5], arrays[6], arrays[7]
    mats, vecs, scalars = arrays[8], arrays[9], arrays[10]
    dt, tau, ts = cfg[0], cfg[1], cfg[2]
    regulate = counts[0] % counts[1] == 0
    counts[0] += 1
    n = x_hat.shape[1]
    x_pred = arrays[14]
    for b in range(rows.shape[1]):
        w = wheel_direction[b]
        if w != 0:
            rows[_SIGN, b] = np.sign(w)
        tg_update_member(tg, b, t_s, demand_n[b], rows[_SIGN, b], w == 0)
        target = tg[0][b]
        # Comfort shaping: a critically damped second-order reference model, the last
        # stage of the trajectory generator: the loop follows it, so it is what is
        # logged and diagnosed against.
        if tau <= 0:
            rows[_REF, b] = target
        else:
            wn = 1.0 / tau
            acc = wn * wn * (target - rows[_REF, b]) - 2.0 * wn * rows[_REF_RATE, b]
            rows[_REF_RATE, b] = rows[_REF_RATE, b] + dt * acc
            rows[_REF, b] = rows[_REF, b] + dt * rows[_REF_RATE, b]
        r = rows[_REF, b]
        trajectory_log[b] = r
        tg_diagnose_member(tg, b, t_s, r, force_n[b])
        flag_log[b] = tg[3][b]
        time_log[b] = tg[4][b]
        if regulate:
            # Degraded mode once the diagnosis has found the force reading frozen (a stuck
            # sensor): the filter replaces the reading by its own prediction and the force
            # integrators are held. A tracking deviation alone keeps the sensor in the loop.
            failed = tg[3][b] and tg[5][b] == 2
            d = 0 if rows[_SIGN, b] >= 0 else 1
            ad, p_mat, l_mat = mats[d, 0], mats[d, 1], mats[d, 2]
            bd, bp, c_vec, k_vec, c0, ed = vecs[d, 0], vecs[d, 1], vecs[d, 2], vecs[d, 3], vecs[d, 4], vecs[d, 5]
            ki, a0, a1, f0 = scalars[d, 0], scalars[d, 1], scalars[d, 2], scalars[d, 3]
            u_old = rows[_U, b]
            y0, y1, y2 = force_n[b], angle_rad[b], current_a[b]
            f_meas = y0
            if failed:
                f_pred = f0
                for i in range(n):
                    acc_i = 0.0
                    for j in range(n):
                        acc_i += x_hat[b, j] * ad[i, j]
                    f_pred += (acc_i + u_old * bd[i] + ed[i]) * c0[i]
                y0 = f_pred
                f_meas = f_pred
            for i in range(n):
                acc_i = 0.0
                for j in range(n):
                    acc_i += x_hat[b, j] * p_mat[i, j]
                x_pred[i] = acc_i + u_old * bp[i] + c_vec[i] + (y0 * l_mat[i, 0] + y1 * l_mat[i, 1] + y2 * l_mat[i, 2])
            kx = 0.0
            for i in range(n):
                x_hat[b, i] = x_pred[i]
                kx += x_pred[i] * k_vec[i]
            error = 0.0 if failed else r - f_meas
            outer_pi = cfg[4] != 0.0
            f_ref = r + cfg[5] * error + rows[_PI, b] if outer_pi else r
            u = a0 + a1 * f_ref - kx - ki * rows[_Z, b]
            u_lim = _limit_command(u, x_hat[b, 3], cfg)
            if outer_pi:
                # Conditional integration: hold the integrators while the command is limited,
                # and keep them at zero while released: the force sensor reads only positive
                # forces, so an integral at zero demand would wind the wedge onto the other flank.
                if r < cfg[7]:
                    rows[_Z, b] = 0.0
                    rows[_PI, b] = 0.0
                elif abs(u_lim - u) < 1e-9:
                    rows[_Z, b] = rows[_Z, b] + ts * error
                    rows[_PI, b] = rows[_PI, b] + ts * cfg[6] * error
            rows[_U, b] = u_lim
            rows[_REGULATED, b] = r
    if cfg[8] != 0.0:
        # Hybrid: the command is the current demand of the PI current loop.
        current_loop_update(arrays[11], arrays[12], arrays[13], rows[_U], current_a, x_hat[:, 3], voltage_v)
        for b in range(rows.shape[1]):
            current_demand_a[b] = rows[_U, b]
    else:
        for b in range(rows.shape[1]):
            voltage_v[b] = rows[_U, b]
            current_demand_a[b] = np.nan


@numba.njit(cache=True)
def state_feedback_closed_loop(k0, n, arrays, run):  # pragma: no cover
    """:func:`ewb_mj.native_loop.run_steps` with the state feedback (compiled once, cached)."""
    return run_steps(k0, n, state_feedback_step, arrays, run)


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
        # Both directions' folded matrices stacked for the kernel: index 0 forward, 1 backward.
        gs = (self._precompute(self.designs[1]), self._precompute(self.designs[-1]))
        self._matrices = np.array([[g["Ad"], g["P"], np.pad(g["L"], ((0, 0), (0, g["P"].shape[1] - g["L"].shape[1])))]
                                   for g in gs])
        self._vectors = np.array([[g["Bd"], g["Bp"], g["c"], g["K"], g["C0"], g["ed"]] for g in gs])
        self._scalars = np.array([[float(g["ki"]), float(g["a0"]), float(g["a1"]), float(g["f0"])] for g in gs])
        p = params
        self._config = np.array([
            base_period_s, self.reference_time_constant_s, ts, float(self.decimation), float(outer_pi), self.pi_gain,
            self.pi_integral_per_s, self.release_threshold_n, 0.0, self.current_limit_a,
            p.motor_torque_constant_nm_per_a, p.motor_resistance_ohm, p.supply_voltage_v,
            math.nan if power_limit_w is None else float(power_limit_w)])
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
        #: The float states (rows :data:`SF_ROWS`), shape (7, B).
        self._rows = np.zeros((len(SF_ROWS), b))
        self._rows[_SIGN] = 1.0
        self._x_hat = np.zeros((b, self.designs[1].Ad.shape[0]))
        #: ``(base samples done, decimation)``.
        self._counts = np.array([0, self.decimation], dtype=np.int64)
        self._no_current_loop = (np.zeros(b), np.zeros(b, dtype=bool), np.zeros(4))
        self._scratch = np.zeros(self._x_hat.shape[1])

    @property
    def command(self) -> np.ndarray:
        """The regulator's last command (after the limiter): voltage, V, or (hybrid) current demand, A."""
        return self._rows[_U]

    @property
    def reference_n(self) -> np.ndarray:
        """The shaped reference of the last regulator sample, N."""
        return self._rows[_REGULATED]

    @property
    def sample_index(self) -> int:
        """Base samples done since the reset."""
        return int(self._counts[0])

    @sample_index.setter
    def sample_index(self, value: int) -> None:
        self._counts[0] = value

    def inner_arrays(self) -> tuple:
        """The arrays :func:`state_feedback_step` reads and updates in place."""
        return (self._rows, self._x_hat, self._counts, self._config, self.trajectory.arrays, self.trajectory_n,
                self.diagnosis_flag, self.diagnosis_time_s, self._matrices, self._vectors, self._scalars,
                *self._current_loop_arrays(), self._scratch)

    def _current_loop_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(integral, saturated, gains)`` of a current loop after the regulator (none here: unused)."""
        return self._no_current_loop

    def linear_margin(self, params: BrakeParameters, mu: float, direction: str,
                      force_n: float) -> tuple[float, str, bool | None]:
        """The spectral radius of the discrete closed loop (observer included) of the design for
        the direction, on the reduced model (:func:`closed_loop_static_gain`): stable below 1."""
        design = self.designs[1 if direction == "forward" else -1]
        rho = float(closed_loop_static_gain(params, design, [mu], force_n)[0, 1])
        return rho, "spectral_radius", bool(rho < 1.0)

    def native_parts(self) -> NativeParts:
        """The compiled base sample for :mod:`ewb_mj.native_loop`."""
        return NativeParts(state_feedback_step, state_feedback_closed_loop, self.inner_arrays(), self.trajectory_n,
                           self.diagnosis_flag)

    def start(self, measurement: Measurement) -> None:
        """Nothing to initialise from the first measurement (the filter starts at rest)."""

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
        b = self.batch_size
        voltage = np.empty(b)
        state_feedback_step(self.sample_index, float(t_s), self.inner_arrays(),
                            np.broadcast_to(np.asarray(demand_n, dtype=float), (b,)), *measurement_arrays(measurement),
                            voltage, np.empty(b))
        return voltage


def make_state_feedback(params: BrakeParameters, base_period_s: float = 1e-4, **options) -> StateFeedbackController:
    """The complete structure: TG, outer PI (integral designed into the Riccati regulator), limiter."""
    return StateFeedbackController(params, base_period_s, outer_pi=True, **options)


def make_state_feedback_no_pi(params: BrakeParameters, base_period_s: float = 1e-4,
                              **options) -> StateFeedbackController:
    """Without the outer PI loop (the paper's Fig. 14)."""
    return StateFeedbackController(params, base_period_s, outer_pi=False, **options)
