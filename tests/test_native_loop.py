"""The compiled closed loop (issue 6) changes nothing but the speed.

Oracle: the Python loop of :func:`ewb_mj.loop.runner.run_closed_loop` (``native=False``),
which steps the plant and the controller one control period at a time through
their public interfaces. The compiled loop must give the same series to the last
bit, stop a diverging run at the same step with the same message, and leave the
runs it cannot take (faults, batches, hooks) to the Python loop.
"""

from __future__ import annotations

import numpy as np
import pytest

from ewb_mj.controllers import make_controller
from ewb_mj.loop.compiled import native_eligible
from ewb_mj.loop.runner import COLUMNS, make_plant, run_closed_loop
from ewb_mj.loop.scenarios import build_scenario
from ewb_mj.plants.multibody import MujocoPlant, SimulationDiverged


def _run(params, scenario, controller: str, native: bool, **kwargs):
    plant = make_plant("mujoco", params, scenario)
    ctrl = make_controller(controller, params)
    out = run_closed_loop(plant, ctrl, scenario, native=native, **kwargs)
    return out, plant, ctrl


def _assert_same(a: dict, b: dict) -> None:
    for name in (*COLUMNS, "diagnosis_time_s"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.parametrize("controller, name, duration_s, record_every", [
    ("cascaded", "step", 0.25, 1),            # clamp to 10 kN and hold
    ("cascaded", "reversal", 0.6, 3),         # forward, through the released position, backward
    ("cascaded", "stop", 0.3, 7),             # free disc braked toward standstill (wheel-speed threshold)
    ("state-feedback", "fade", 0.4, 1),       # mu changes during the run
    ("state-feedback-no-pi", "step", 0.2, 2),
    ("hybrid", "reversal", 0.6, 1),
])
def test_compiled_loop_is_bit_identical_to_the_python_loop(params, controller, name, duration_s, record_every):
    scenario = build_scenario(name, params, duration_s=duration_s)
    compiled, plant_c, ctrl_c = _run(params, scenario, controller, True, record_every=record_every)
    python, plant_p, ctrl_p = _run(params, scenario, controller, False, record_every=record_every)
    assert native_eligible(plant_c, ctrl_c, scenario)
    _assert_same(compiled, python)
    # The plant and the controller are left in the same state, so a run can go on either way.
    np.testing.assert_array_equal(plant_c.true_state, plant_p.true_state)
    assert plant_c.time_s == pytest.approx(plant_p.time_s, abs=1e-12)
    np.testing.assert_array_equal(plant_c.last_voltage_v, plant_p.last_voltage_v)
    np.testing.assert_array_equal(plant_c.friction_coefficient, plant_p.friction_coefficient)
    np.testing.assert_array_equal(plant_c.measure().clamp_force_n, plant_p.measure().clamp_force_n)
    assert ctrl_c.sample_index == ctrl_p.sample_index
    assert compiled["clamp_force_n"].max() > 5e3  # the brake did clamp


def test_progress_reports_the_same_steps(params):
    scenario = build_scenario("step", params, duration_s=0.12)
    seen = {True: [], False: []}
    for native in (True, False):
        _run(params, scenario, "cascaded", native, progress=lambda done, total, n=native: seen[n].append(done))
    assert seen[True] == seen[False] == [500, 1000, 1200]


@pytest.mark.parametrize("setting", [{"caliper_stiffness_n_per_m": 1e11}, {"wedge_mass_kg": 1e-6}])
def test_divergence_stops_at_the_same_step_with_the_same_message(params, setting):
    p = params.replace(**setting)
    scenario = build_scenario("step", p, duration_s=0.15)
    errors = {}
    for native in (True, False):
        with pytest.raises(SimulationDiverged) as info:
            _run(p, scenario, "cascaded", native)
        errors[native] = info.value
    assert str(errors[True]) == str(errors[False])
    assert errors[True].time_s == errors[False].time_s
    _assert_same(errors[True].partial_series, errors[False].partial_series)


def test_runs_it_cannot_take_go_to_the_python_loop(params):
    step = build_scenario("step", params, duration_s=0.01)
    plant, ctrl = MujocoPlant(params), make_controller("cascaded", params)
    assert native_eligible(plant, ctrl, step)
    for faulty in ("stuck-sensor", "power-loss-failsafe", "mu-jump"):
        assert not native_eligible(plant, ctrl, build_scenario(faulty, params))
    assert not native_eligible(plant, ctrl, step, on_sample=lambda *a: None)
    assert not native_eligible(MujocoPlant(params, 2), ctrl, step)
    plant.sensors.noise_scale = 3.0
    assert not native_eligible(plant, ctrl, step)
    # A fault scenario still runs (in Python) and still finds its fault.
    stuck = build_scenario("stuck-sensor", params)
    out, _, _ = _run(params, stuck, "cascaded", True)
    assert np.isfinite(out["diagnosis_time_s"][0])


def test_interp_scalar_is_numpy_interp():
    from ewb_mj.model.interpolation import interp_scalar

    rng = np.random.default_rng(7)
    for xp in (np.linspace(0.0, 9e4, 91), np.sort(rng.uniform(0.0, 10.0, 40))):
        fp = rng.standard_normal(xp.size)
        xs = np.concatenate([rng.uniform(xp[0] - 1.0, xp[-1] + 1.0, 5000), xp])  # inside, outside, on the nodes
        np.testing.assert_array_equal([interp_scalar(x, xp, fp) for x in xs], np.interp(xs, xp, fp))


def test_block_noise_is_the_sequential_stream(params):
    from ewb_mj.plants.interface import SensorModel

    block = SensorModel(params, 3, seed=11).draw_noise(50)
    one = SensorModel(params, 3, seed=11)
    sequential = np.array([one.draw_noise(1)[0] for _ in range(50)])
    np.testing.assert_array_equal(block, sequential)


def test_profile_sample_is_the_profile_at_each_time(params):
    for name in ("steps-1-5-1kN", "ramp-15kN", "reversal", "fade", "stuck-sensor"):
        s = build_scenario(name, params)
        times = np.arange(int(round(s.duration_s / 1e-4)) + 10) * 1e-4
        for profile in (s.demand_n, s.mu, s.disc_speed_rad_s):
            np.testing.assert_array_equal(profile.sample(times), [profile(float(t)) for t in times])
