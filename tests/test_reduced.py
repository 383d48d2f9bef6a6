"""The reduced fifth-order model: structure, limits and open-loop poles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ewb_mj.model.reduced import max_holdable_force_n, open_loop_poles, reduced_model, static_operating_point


def test_paper_wedge_equation_forward(params):
    # v_W' = [F_M / cos a + (mu - tan a) tan a K x_W] / (m_W (1 + tan^2 a)), with
    # F_M the axial force: check the x_W and theta_M coefficients of row 2.
    a = params.wedge_angle_rad
    mu = 0.3
    m = reduced_model(params, mu)
    k_ax, rho = params.axial_stiffness_n_per_m, params.screw_ratio_m_per_rad
    den = params.wedge_mass_kg * (1 + math.tan(a) ** 2)
    # F_M = K_ax (rho theta - x_W / cos a) (geometric axial deflection)
    dx = (-k_ax / math.cos(a) ** 2 + (mu - math.tan(a)) * math.tan(a) * params.caliper_stiffness_n_per_m) / den
    dtheta = (k_ax * rho / math.cos(a)) / den
    assert m.A[1, 0] == pytest.approx(dx, rel=1e-12)
    assert m.A[1, 2] == pytest.approx(dtheta, rel=1e-12)
    # Outputs: F_N = tan(a) K_Cal x_W, theta_M, i_M.
    assert m.C[0, 0] == pytest.approx(math.tan(a) * params.caliper_stiffness_n_per_m)
    assert np.allclose(m.e, 0) and np.allclose(m.f, 0)


def test_mu_enters_one_element_only(params):
    # "mu can be found in only one matrix element" (the paper, forward model).
    diff = reduced_model(params, 0.9).A - reduced_model(params, 0.1).A
    assert np.count_nonzero(np.abs(diff) > 1e-9) == 1


def test_open_loop_stability_boundary_is_tan_alpha(params):
    tan_a = math.tan(params.wedge_angle_rad)
    poles = open_loop_poles(params, [0.0, 0.2, tan_a - 0.05, tan_a + 0.05, 0.4, 1.0])
    real = poles[:, 0].real
    assert np.all(real[:3] < 0)
    assert np.all(real[3:] > 0)
    # nominal-parameters.md: a few rad/s at mu = 0.4, tens of rad/s at mu = 1.
    assert 1.0 < real[4] < 5.0
    assert 20.0 < real[5] < 80.0
    # At mu = tan(alpha) the wedge is neutral: a pole at the origin.
    assert abs(open_loop_poles(params, [tan_a])[0, 0]) < 1e-6


def test_static_balance_and_steady_state_agree(params):
    # The model's equilibrium for the static voltage is the static operating point.
    for direction in ("forward", "backward"):
        op = static_operating_point(params, 0.2, direction, 20e3)
        m = reduced_model(params, 0.2, direction, 20e3)
        u = params.motor_resistance_ohm * op["motor_current_a"]
        x = m.steady_state(u)
        assert m.output(x)[0] == pytest.approx(20e3, rel=1e-9)
        assert x[0] == pytest.approx(op["wedge_position_m"], rel=1e-9)


def test_zoh_discretisation_matches_matrix_exponential(params):
    from scipy.linalg import expm

    m = reduced_model(params, 0.6)
    ad, bd, _ = m.discretize(1e-4)
    assert np.allclose(ad, expm(m.A * 1e-4), rtol=1e-10, atol=1e-12)
    assert np.all(np.abs(np.linalg.eigvals(ad)) > 0)


def test_printed_axial_form_differs_by_cos2(params):
    a = params.wedge_angle_rad
    geo = reduced_model(params, 0.4)
    printed = reduced_model(params, 0.4, axial_deflection_form="printed")
    # x_W coefficient of the axial force, relative to theta's: cos^2(a) apart.
    k_geo = geo.A[3, 0] / geo.A[3, 2]
    k_pr = printed.A[3, 0] / printed.A[3, 2]
    assert k_pr / k_geo == pytest.approx(math.cos(a) ** 2, rel=1e-12)


def test_capability_envelope(params):
    # nominal-parameters.md: at mu = 0 the 12 V motor stalls near 33 to 35 kN;
    # at mu = 1 it cannot hold 40 kN.
    assert 33e3 <= max_holdable_force_n(params, 0.0, "forward") <= 36e3
    assert max_holdable_force_n(params, 1.0, "forward") < 40e3
    assert max_holdable_force_n(params, math.tan(params.wedge_angle_rad), "forward") == params.force_sensor_range_n
    # Backward the rod costs transmission (|g| ~ cos 2 alpha): less force.
    assert max_holdable_force_n(params, 0.0, "backward") < max_holdable_force_n(params, 0.0, "forward")
