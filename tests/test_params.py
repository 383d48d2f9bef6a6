"""The parameter set validates itself and is the one source of the models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ewb_mj.model.mjcf import caliper_mjcf
from ewb_mj.model.params import nominal_parameters
from ewb_mj.model.reduced import reduced_model


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("wedge_mass_kg", -0.5, "wedge_mass_kg"),
        ("wedge_angle_rad", math.radians(50), "wedge_angle_rad"),
        ("wedge_angle_rad", 0.0, "wedge_angle_rad"),
        ("caliper_stiffness_n_per_m", float("nan"), "caliper_stiffness_n_per_m"),
        ("motor_resistance_ohm", float("inf"), "motor_resistance_ohm"),
        ("screw_efficiency_driving", 1.2, "screw_efficiency_driving"),
        ("caliper_stiffness_law", "cubic", "caliper_stiffness_law"),
        ("force_sensor_bits", 10.5, "force_sensor_bits"),
    ],
)
def test_invalid_field_is_named(field, value, message):
    with pytest.raises(ValueError, match=message):
        nominal_parameters().replace(**{field: value})


def test_unknown_field_is_refused():
    with pytest.raises(ValueError, match="unknown parameter"):
        nominal_parameters().replace(wedge_colour="red")


def test_nominal_consistency_checks(params):
    # 90 kN at 2.0 mm for both caliper laws (nominal-parameters.md).
    assert params.caliper_stiffness_n_per_m * 2.0e-3 == pytest.approx(90e3)
    nonlinear = params.replace(caliper_stiffness_law="nonlinear")
    assert nonlinear.caliper_force_n(2.0e-3) == pytest.approx(90e3)
    assert nonlinear.caliper_force_n(1.37e-3) == pytest.approx(40e3, rel=0.01)
    assert nonlinear.caliper_deflection_m(40e3) == pytest.approx(1.37e-3, rel=0.01)
    # Stall 80 A / 2.4 N m at 12 V; brake torque 4500 N m at 40 kN, mu = 0.4.
    assert params.stall_torque_nm == pytest.approx(2.4)
    assert 2 * 0.4 * 40e3 * params.effective_radius_m == pytest.approx(4480.0)
    # 40 kN needs about 2.3 motor revolutions (the wedge travel along the flank).
    travel = params.caliper_deflection_m(40e3) / math.sin(params.wedge_angle_rad)
    assert travel / params.screw_lead_m == pytest.approx(2.3, abs=0.3)


def test_wedge_angle_changes_mjcf_and_reduced_model(params):
    other = params.replace(wedge_angle_rad=math.radians(16))
    assert caliper_mjcf(params) != caliper_mjcf(other)
    a_nom = reduced_model(params, 0.4).A
    a_new = reduced_model(other, 0.4).A
    assert not np.allclose(a_nom, a_new)
    # tan(16 deg) = 0.287 < 0.4 < tan(20 deg)... both self-energising at 0.4,
    # but the smaller angle is more so: a larger unstable pole.
    assert reduced_model(other, 0.4).poles[0].real > reduced_model(params, 0.4).poles[0].real
