"""Statics of the multibody model against closed-form balances (issue 2).

Oracles: the wedge's force balance along and normal to its flank (the paper's
equations), the Coulomb law at the pads, the brake torque 2 mu F_N r_eff and
the configured caliper stiffness.
"""

from __future__ import annotations

import math

import pytest

from ewb_mj.model.reduced import max_holdable_force_n
from ewb_mj.studies.statics import solve_statics

MUS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
FORCES = (5e3, 20e3, 40e3)


def _holdable_grid(p, direction):
    return [(mu, f) for mu in MUS for f in FORCES if f <= max_holdable_force_n(p, mu, direction)]


def _grid_ids(grid):
    return [f"mu{mu}-{f / 1e3:.0f}kN" for mu, f in grid]


FORWARD = None


@pytest.fixture(scope="module")
def forward_results(params):
    return {(mu, f): solve_statics(params, mu, "forward", f) for mu, f in _holdable_grid(params, "forward")}


@pytest.fixture(scope="module")
def backward_results(params):
    return {(mu, f): solve_statics(params, mu, "backward", f) for mu, f in _holdable_grid(params, "backward")}


def test_forward_grid_covers_the_envelope(params, forward_results):
    # Most of the grid is holdable; the excluded points are beyond 12 V stall.
    assert len(forward_results) >= 14
    assert (1.0, 40e3) not in forward_results and (0.0, 40e3) not in forward_results


def test_forward_spindle_force_matches_wedge_balance(params, forward_results):
    a = params.wedge_angle_rad
    for (mu, f_n), r in forward_results.items():
        assert r["settled"], (mu, f_n)
        assert r["clamp_force_n"] == pytest.approx(f_n, rel=1e-3)
        expected = math.cos(a) * (math.tan(a) - mu) * r["clamp_force_n"]
        tol = max(0.02 * r["clamp_force_n"] * math.sin(a), 20.0)
        assert abs(r["spindle_force_n"] - expected) <= tol, (mu, f_n, r["spindle_force_n"], expected)


def test_forward_pad_friction_torque_and_flanks(params, forward_results):
    a = params.wedge_angle_rad
    for (mu, _), r in forward_results.items():
        f_n = r["clamp_force_n"]
        if mu > 0:
            assert r["pad_friction_ratio"] == pytest.approx(mu, rel=0.01)
            assert r["brake_torque_nm"] == pytest.approx(2 * mu * f_n * params.effective_radius_m, rel=0.02)
        else:
            assert abs(r["brake_torque_nm"]) < 1.0
        assert r["ramp_forward_force_n"] == pytest.approx(f_n * (math.cos(a) + mu * math.sin(a)), rel=0.03)
        assert r["ramp_backward_force_n"] == pytest.approx(0.0, abs=1e-6 * f_n)


def test_clamp_stiffness_and_penetration(params, forward_results, backward_results):
    for results in (forward_results, backward_results):
        for r in results.values():
            # Force over the wedge's normal travel: contacts must not add compliance.
            assert r["clamp_stiffness_n_per_m"] == pytest.approx(params.caliper_stiffness_n_per_m, rel=0.02)
            assert r["max_penetration_m"] < 5e-6


def test_nonlinear_caliper_law_is_the_configured_one(params):
    p = params.replace(caliper_stiffness_law="nonlinear")
    r = solve_statics(p, 0.4, "forward", 20e3)
    d = r["caliper_deflection_m"]
    assert r["clamp_force_n"] == pytest.approx(p.caliper_k1_n_per_m * d + p.caliper_k3_n_per_m3 * d**3, rel=1e-9)
    # Clamp force over the wedge's normal travel equals the law's secant F(d)/d within 2 %.
    assert r["clamp_stiffness_n_per_m"] == pytest.approx(r["clamp_force_n"] / d, rel=0.02)


def test_backward_runs_up_the_other_flank(params, backward_results):
    assert len(backward_results) >= 12
    for (mu, f_n), r in backward_results.items():
        assert r["settled"], (mu, f_n)
        assert r["clamp_force_n"] == pytest.approx(f_n, rel=1e-3)
        assert r["wedge_position_m"] < 0.0
        assert r["ramp_forward_force_n"] == pytest.approx(0.0, abs=1e-6 * f_n)
        assert r["ramp_backward_force_n"] == pytest.approx(r["analytic_ramp_force_n"], rel=0.03)
        if mu > 0:
            assert r["pad_friction_ratio"] == pytest.approx(mu, rel=0.01)
        # The reduced backward model's static spindle force (rod kinematics).
        tol = max(0.03 * abs(r["analytic_spindle_force_n"]), 0.02 * f_n * math.sin(params.wedge_angle_rad), 20.0)
        assert abs(r["spindle_force_n"] - r["analytic_spindle_force_n"]) <= tol, (mu, f_n)


def test_forward_and_backward_are_mirror_images_at_mu0(forward_results, backward_results):
    # Without friction the two directions only differ by the rod: same clamp
    # force, mirrored wedge position.
    for f_n in (5e3, 20e3):
        fwd, bwd = forward_results[(0.0, f_n)], backward_results[(0.0, f_n)]
        assert bwd["wedge_position_m"] == pytest.approx(-fwd["wedge_position_m"], rel=1e-3)
        # The same caliper deflection per newton of clamp force. The rig lands each run
        # within 5e-6 of the requested force (the screw sticks wherever the motor stops),
        # so the deflections are compared at the forces each run reached.
        assert bwd["caliper_deflection_m"] / bwd["clamp_force_n"] == pytest.approx(
            fwd["caliper_deflection_m"] / fwd["clamp_force_n"], rel=1e-6)
        assert bwd["clamp_force_n"] == pytest.approx(fwd["clamp_force_n"], rel=1e-5)
        # Backward the spindle pulls through the rod at about 2 alpha: |g| ~ cos(2 alpha).
        ratio = fwd["spindle_force_n"] / bwd["spindle_force_n"]
        assert 0.70 < ratio < 0.80
