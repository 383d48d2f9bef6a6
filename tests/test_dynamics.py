"""Dynamics of the multibody model: open-loop stability, no chatter, standstill,
and its linearisation against the reduced model (issue 2)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ewb_mj.model.reduced import reduced_model
from ewb_mj.plants.multibody import compile_model
from ewb_mj.plants.reduced import ReducedPlant, region_screw_efficiency
from ewb_mj.studies.linearise import linearise_multibody
from ewb_mj.studies.statics import settle_plant


def _open_loop_deviation(plant, u_hold, seconds):
    """Hold a voltage 0.2 V off the equilibrium; return |F - F0| over time, N."""
    f0 = plant.clamp_force_n[0]
    dev = []
    for _ in range(int(round(seconds / plant.control_period_s))):
        plant.step(u_hold + 0.2)
        dev.append(abs(plant.clamp_force_n[0] - f0))
    return np.array(dev)


@pytest.mark.parametrize("mu", [0.1, 0.7])
def test_open_loop_multibody_stable_below_tan_alpha_runaway_above(params, mu):
    p = params.replace(screw_model="ideal")
    plant, _, settled = settle_plant(p, mu, "forward", 10e3)
    assert settled
    model = reduced_model(p, mu)
    pole = model.poles[0].real
    # Stable: 0.4 s, six time constants. Runaway: 0.25 s, long enough to see it and
    # short of the plant's divergence bound (three times the caliper's 90 kN range).
    dev = _open_loop_deviation(plant, plant.last_voltage_v[0], 0.4 if pole < 0 else 0.25)
    if mu < math.tan(p.wedge_angle_rad):
        assert pole < 0
        # Settles to the new equilibrium the reduced model predicts for +0.2 V.
        gain = (model.C @ np.linalg.solve(model.A, -model.B))[0, 0]
        assert dev[-1] == pytest.approx(0.2 * gain, rel=0.05)
        assert abs(dev[-1] - dev[-500]) < 0.02 * dev[-1]
    else:
        assert pole > 0
        # Runs away, growing like exp(pole t) once the fast modes have died.
        assert dev[-1] > 1e3
        measured = math.log(dev[-1] / dev[-1001]) / 0.1
        assert measured == pytest.approx(pole, rel=0.1)


@pytest.mark.parametrize("mu", [0.1, 0.7])
def test_open_loop_reduced_plant_agrees(params, mu):
    plant = ReducedPlant(params)
    plant.set_friction(mu)
    plant.set_disc_speed(params.bench_disc_speed_rad_s)
    model = reduced_model(params, mu, screw_efficiency=region_screw_efficiency(params, mu))
    x_eq = model.steady_state(2.0)
    plant.reset(x_eq)
    f0 = plant.clamp_force_n[0]
    for _ in range(2500):
        plant.step(2.1)
    dev = abs(plant.clamp_force_n[0] - f0)
    if mu < math.tan(params.wedge_angle_rad):
        # A stable first-order approach to the new equilibrium.
        new_eq = model.output(model.steady_state(2.1))[0]
        assert plant.clamp_force_n[0] == pytest.approx(new_eq, rel=0.02)
    else:
        assert dev > 1e3


def test_sliding_at_constant_speed_does_not_chatter(params):
    plant, _, settled = settle_plant(params, 0.6, "forward", 20e3)
    assert settled
    servo = plant.rig_servo
    normals, gaps = [], []
    t0 = 0.6
    for i in range(2000):
        plant.step(servo.voltage(t0 + i * params.timestep_s, plant))
        normals.append(plant.pad_normal_n[0].copy())
        d = plant.data[0]
        gaps.append(d.ncon)
    normals = np.array(normals)
    for k in range(2):
        swing = np.ptp(normals[:, k]) / np.mean(normals[:, k])
        assert swing < 0.01, swing
    # Both pads stay in contact on every step (the roller too).
    assert min(gaps) >= 3


def test_braking_the_rig_to_standstill(params):
    # Free disc with the nominal rig inertia, a low initial speed to keep it short.
    mu, f_n = 0.4, 10e3
    plant, _, settled = settle_plant(params, mu, "forward", f_n, disc_mode="free", disc_speed_rad_s=12.0,
                                     settle_time_s=0.3)
    servo = plant.rig_servo
    speeds, normals, friction = [], [], []
    for i in range(6000):
        plant.step(servo.voltage(0.3 + i * params.timestep_s, plant))
        speeds.append(plant.disc_speed_rad_s[0])
        normals.append(plant.pad_normal_n[0].sum())
        friction.append(plant.pad_friction_n[0].sum())
    speeds, normals, friction = map(np.array, (speeds, normals, friction))
    stopped = np.abs(speeds) < 1e-3
    assert stopped[-500:].all(), "the rig must come to rest"
    # Deceleration: I w' = -2 mu F_N r_eff while sliding.
    inertia = params.rig_inertia_kg_m2 + 0.5 * params.disc_mass_kg * params.disc_radius_m**2
    i_slide = np.flatnonzero(speeds > 1.0)
    decel = -np.polyfit(i_slide * params.timestep_s, speeds[i_slide], 1)[0]
    # normals holds both pads' sum: T = mu (N_in + N_out) r_eff = 2 mu F_N r_eff.
    assert decel == pytest.approx(mu * np.mean(normals[i_slide]) * params.effective_radius_m / inertia, rel=0.02)
    # No chatter: the normal force's content above 200 Hz (deviation from its
    # 5 ms moving mean) stays below 1 % through the stop. The slow change when
    # the friction vanishes at standstill is the brake's, not chatter: the
    # self-energising pull disappears and the rig servo takes over.
    window = 50
    smooth = np.convolve(normals, np.ones(window) / window, mode="valid")
    jitter = normals[window // 2: window // 2 + smooth.size] - smooth
    assert np.max(np.abs(jitter)) / np.mean(normals) < 0.01
    assert np.min(normals) > 0.5 * np.mean(normals)  # the pads never separate
    # No slip back: once stopped the disc turns back only elastically, by the pads'
    # shear deflection under the kinetic friction they carried at the stop,
    # mu F_N / (k_shear r_eff) (both pads in parallel), and at standstill without load
    # torque the friction vanishes.
    angle = np.cumsum(speeds) * params.timestep_s
    stop = int(np.flatnonzero(stopped)[0])
    elastic = mu * f_n / (params.pad_shear_stiffness_n_per_m * params.effective_radius_m)
    assert angle[stop:].min() > angle[stop] - 2.0 * elastic
    assert np.max(np.abs(friction[-500:])) < 0.01 * mu * np.mean(normals)


def test_one_second_without_warnings(params):
    model = compile_model(params)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.keyframe("released").id)
    data.ctrl[model.actuator("motor").id] = 3.0
    data.ctrl[model.actuator("disc_speed").id] = params.bench_disc_speed_rad_s
    mujoco.mj_step(model, data, int(round(1.0 / model.opt.timestep)))
    assert all(w.number == 0 for w in data.warning)
    assert np.all(np.isfinite(data.qpos))
    assert model.opt.timestep == params.timestep_s == 1e-4


@pytest.mark.parametrize(("mu", "direction"), [(0.0, "forward"), (0.4, "forward"), (1.0, "forward"),
                                               (0.4, "backward")])
def test_linearisation_slow_poles_match_reduced_model(params, mu, direction):
    p = params.replace(screw_model="ideal")
    lin = linearise_multibody(p, mu, direction, 10e3)
    red = reduced_model(p, mu, direction, 10e3).poles
    mb = lin.poles
    # The reduced model's slow modes (smallest |s|): the real (self-energising)
    # pole and the electromechanical pair; the 2 kHz axial mode is not resolved
    # by the multibody step (dt = 1e-4 s) and is left out.
    slow = red[np.argsort(np.abs(red))][:3]
    for s_red in slow:
        nearest = mb[np.argmin(np.abs(mb - s_red))]
        assert abs(nearest - s_red) <= 0.05 * abs(s_red), (s_red, nearest)
