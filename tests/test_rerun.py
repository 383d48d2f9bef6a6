"""Rerun recordings: what the scene and the plots show is what the simulation did.

Each run drives the multibody plant with a rig servo, logs through the recorder,
and writes the plant's own values (wedge position, disc angle, clamp force) to a
CSV as it goes; the recording is then read back with ``rerun.chunk.RrdReader``
and compared with the CSV.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from ewb_mj.cli.main import main
from ewb_mj.model.meshes import part_meshes
from ewb_mj.model.params import nominal_parameters
from ewb_mj.plants.multibody import MujocoPlant
from ewb_mj.studies.statics import RigServo
from ewb_mj.viz.recorder import RerunRecorder

P = nominal_parameters()
EXAGGERATION = 10.0
DURATION_S = 0.25
FORCE_N = 20e3
MU = 0.4
MESH_PATHS = {
    "disc": "/world/disc/mesh",
    "caliper": "/world/caliper/mesh",
    "ramp": "/world/caliper/ramp/mesh",
    "wedge": "/world/wedge/mesh",
    "pad_inner": "/world/pad_inner/mesh",
    "pad_outer": "/world/pad_outer/mesh",
    "spindle": "/world/spindle/mesh",
    "nut": "/world/nut/mesh",
    "rod": "/world/rod/mesh",
}


def _simulate(direction: str, out: Path) -> tuple[Path, Path, Path]:
    """Run, record, and write the plant's values to CSVs; return (rrd, frames.csv, signals.csv)."""
    rrd, frames_csv, signals_csv = out / f"{direction}.rrd", out / f"{direction}_frames.csv", out / f"{direction}.csv"
    dt = P.timestep_s
    plant = MujocoPlant(P, batch_size=1, control_period_s=dt)
    plant.set_friction(MU)
    plant.set_disc_speed((1 if direction == "forward" else -1) * P.bench_disc_speed_rad_s)
    servo = RigServo(P, MU, direction, FORCE_N, ramp_time_s=0.1)
    m, d = plant.model, plant.data[0]
    qx, qdisc = m.joint("wedge_x").qposadr[0], m.joint("disc_rotation").qposadr[0]
    with (RerunRecorder(rrd, P, m, exaggeration=EXAGGERATION) as rec, frames_csv.open("w", newline="") as ff,
          signals_csv.open("w", newline="") as fs):
        frames, signals = csv.writer(ff), csv.writer(fs)
        frames.writerow(["t_s", "wedge_x_m", "disc_angle_rad", "clamp_force_n"])
        signals.writerow(["t_s", "clamp_force_n", "motor_current_a"])
        rec.log_static()
        for i in range(int(round(DURATION_S / dt)) + 1):
            t = i * dt
            x = plant.true_state[0]
            force = float(plant.clamp_force_n[0])
            if rec.maybe_log_frame(t, d):
                frames.writerow([repr(t), repr(float(d.qpos[qx])), repr(float(d.qpos[qdisc])), repr(force)])
            rec.log_scalars(t, {"clamp_force_n": force, "motor_current_a": float(x[4])})
            signals.writerow([repr(t), repr(force), repr(float(x[4]))])
            plant.step(servo.voltage(t, plant))
    return rrd, frames_csv, signals_csv


@pytest.fixture(scope="module", params=["forward", "backward"])
def run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp(request.param)
    rrd, frames_csv, signals_csv = _simulate(request.param, out)
    batches: dict[str, list[pa.RecordBatch]] = {}
    static: dict[str, bool] = {}
    for chunk in RrdReader(rrd).store().stream():
        batches.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
        static[chunk.entity_path] = static.get(chunk.entity_path, False) or chunk.is_static
    return {
        "direction": request.param,
        "rrd": rrd,
        "batches": batches,
        "static": static,
        "frames": np.genfromtxt(frames_csv, delimiter=",", names=True),
        "signals": np.genfromtxt(signals_csv, delimiter=",", names=True),
    }


def _column(run: dict, entity: str, column: str) -> tuple[np.ndarray, list]:
    """(times in s, values) of one component column on the sim_time timeline, sorted by time."""
    times, values = [], []
    for batch in run["batches"].get(entity, []):
        if column in batch.schema.names and "sim_time" in batch.schema.names:
            times += list(batch.column("sim_time").cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9)
            values += batch.column(column).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], [values[i] for i in order]


def _static_value(run: dict, entity: str, column: str) -> list:
    for batch in run["batches"][entity]:
        if column in batch.schema.names:
            return batch.column(column).to_pylist()[-1]
    raise AssertionError(f"{entity}: no {column}")


def test_mesh_entities_exist_for_every_part(run: dict) -> None:
    meshes = part_meshes(P)
    for part, entity in MESH_PATHS.items():
        assert run["static"].get(entity), f"{entity}: no static mesh"
        vertices = np.array(_static_value(run, entity, "Mesh3D:vertex_positions"))
        # The real part: same extent as the parameter-built mesh in its body frame.
        np.testing.assert_allclose(vertices.min(axis=0), meshes[part].bounds[0], atol=1e-7)
        np.testing.assert_allclose(vertices.max(axis=0), meshes[part].bounds[1], atol=1e-7)
    assert RrdReader(run["rrd"]).blueprints(), "the recording carries its blueprint"


def test_wedge_translation_follows_the_simulation(run: dict) -> None:
    frames = run["frames"]
    t, values = _column(run, "/world/wedge", "Transform3D:translation")
    translation = np.array([v[0] for v in values])
    assert len(t) == len(frames) and len(t) >= 0.9 * DURATION_S * 500.0
    np.testing.assert_allclose(t, frames["t_s"], atol=1e-9)
    # Released wedge at x = 0; the scene shows x exaggerated by the stated factor.
    np.testing.assert_allclose(translation[:, 0] / EXAGGERATION, frames["wedge_x_m"], atol=1e-9)
    np.testing.assert_allclose(translation[:, 2], P.effective_radius_m, atol=1e-6)
    sign = 1.0 if run["direction"] == "forward" else -1.0
    assert sign * frames["wedge_x_m"][-1] > 0.5e-3, "the wedge travels about a millimetre at 20 kN"
    assert sign * translation[-1, 0] == pytest.approx(EXAGGERATION * abs(frames["wedge_x_m"][-1]), rel=1e-6)
    notes = _static_value(run, "/notes/scene", "TextDocument:text")
    text = notes[0] if isinstance(notes, list) else notes
    assert f"Exaggeration x{EXAGGERATION:g}" in text, "the recording states its exaggeration"


def test_clamp_force_series_matches_the_csv(run: dict) -> None:
    sig = run["signals"]
    t, values = _column(run, "/signals/clamp_force_n", "Scalars:scalars")
    np.testing.assert_allclose(t, sig["t_s"], atol=1e-9)
    np.testing.assert_array_equal(np.array([v[0] for v in values]), sig["clamp_force_n"])
    _, current = _column(run, "/signals/motor_current_a", "Scalars:scalars")
    np.testing.assert_array_equal(np.array([v[0] for v in current]), sig["motor_current_a"])
    assert sig["clamp_force_n"][-1] == pytest.approx(FORCE_N, rel=0.02)


def test_disc_rotation_is_logged(run: dict) -> None:
    frames = run["frames"]
    _, quats = _column(run, "/world/disc", "Transform3D:quaternion")
    q = np.array([v[0] for v in quats])  # xyzw
    assert np.allclose(q[:, [0, 2]], 0.0, atol=1e-6), "the disc turns about y"
    angle = 2.0 * np.arctan2(q[:, 1], q[:, 3])
    wrapped = np.angle(np.exp(1j * (angle - frames["disc_angle_rad"])))
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-5)
    sign = 1.0 if run["direction"] == "forward" else -1.0
    assert sign * frames["disc_angle_rad"][-1] == pytest.approx(P.bench_disc_speed_rad_s * DURATION_S, rel=0.02)


def test_contact_forces_carry_the_clamp_force(run: dict) -> None:
    t, vectors = _column(run, "/world/contacts/force_1mm_per_kN", "Arrows3D:vectors")
    last = np.array(vectors[-1])
    force_n = np.linalg.norm(last, axis=1) / 1e-6  # 1 mm per kN
    pads = force_n[np.abs(last[:, 1]) > 0.99 * np.linalg.norm(last, axis=1)]  # along the disc axis
    assert len(pads) == 2
    np.testing.assert_allclose(pads, run["frames"]["clamp_force_n"][-1], rtol=0.02)
    # The flank pushes the roller up its own normal: (-+sin a, cos a) on the active flank.
    a = P.wedge_angle_rad
    sign = 1.0 if run["direction"] == "forward" else -1.0
    flank = np.array([-sign * math.sin(a), math.cos(a), 0.0])
    others = last[np.abs(last[:, 1]) <= 0.99 * np.linalg.norm(last, axis=1)]
    assert len(others) >= 1
    np.testing.assert_allclose(others / np.linalg.norm(others, axis=1, keepdims=True), np.tile(flank, (len(others), 1)),
                               atol=1e-6)


def test_rod_is_drawn_from_nut_to_wedge_pin(run: dict) -> None:
    model = MujocoPlant(P).model
    rod_axis = model.eq_data[model.equality("rod_wedge").id, 0:3]
    pin = model.eq_data[model.equality("rod_wedge").id, 3:6]
    _, rod_q = _column(run, "/world/rod", "Transform3D:quaternion")
    _, nut_t = _column(run, "/world/nut", "Transform3D:translation")
    _, wedge_t = _column(run, "/world/wedge", "Transform3D:translation")
    x, y, z, w = rod_q[-1][0]
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    drawn = rot @ (rod_axis / np.linalg.norm(rod_axis))
    to_pin = np.array(wedge_t[-1][0]) + pin - np.array(nut_t[-1][0])
    np.testing.assert_allclose(drawn, to_pin / np.linalg.norm(to_pin), atol=1e-5)


def test_recording_stays_small(run: dict) -> None:
    per_second = run["rrd"].stat().st_size / DURATION_S
    assert per_second < 20e6, f"{per_second / 1e6:.1f} MB per simulated second"


# --- command line ---------------------------------------------------------------------------
def test_view_missing_file_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", str(tmp_path / "missing.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such recording" in err
    not_rrd = tmp_path / "notes.rrd"
    not_rrd.write_text("hello")
    assert main(["view", str(not_rrd)]) == 2
    assert "not a Rerun recording" in capsys.readouterr().err


def test_record_demo_and_view(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo.rrd"
    assert main(["record-demo", "--direction", "backward", "--out", str(out), "--duration", "0.05"]) == 0
    printed = capsys.readouterr().out
    assert out.exists() and "MB per simulated second" in printed
    assert main(["view", str(out), "--dry-run"]) == 0
    assert str(out) in capsys.readouterr().out
    # A file named like an option, after --, is passed on as a file (an absolute path).
    import os
    import shutil

    shutil.copy(out, tmp_path / "-x.rrd")
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert main(["view", "--dry-run", "--", "-x.rrd"]) == 0
    finally:
        os.chdir(here)
    assert capsys.readouterr().out.split()[-1] == str((tmp_path / "-x.rrd").resolve())
    assert main(["record-demo", "--direction", "sideways", "--out", str(out)]) == 2
    assert "--direction" in capsys.readouterr().err


def test_view_without_a_display_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "demo.rrd"
    assert main(["record-demo", "--duration", "0.05", "--out", str(out)]) == 0
    capsys.readouterr()
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no display" in err and len(err.strip().splitlines()) == 1


def test_recordings_of_the_same_run_show_the_same_content(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Same run, same seed: the recordings' content (every entity, column and value at its
    time) is the same, though Rerun's ids make the bytes differ (README: which bytes). Another
    seed draws other sensor noise, which the recorded measured force shows."""
    from ewb_mj.viz.readback import read_scalars, recording_content_sha256

    digests, files = [], []
    for i, seed in enumerate((7, 7, 8)):
        out = tmp_path / f"run{i}"
        rrd = tmp_path / f"r{i}.rrd"
        assert main(["simulate", "--scenario", "step", "--duration", "0.06", "--seed", str(seed), "--out", str(out),
                     "--rerun", str(rrd), "--no-progress"]) == 0
        digests.append(recording_content_sha256(rrd))
        files.append(rrd)
    capsys.readouterr()
    assert digests[0] == digests[1] and digests[0] != digests[2]
    t0, f0 = read_scalars(files[0], "signals/clamp_force_measured_n")
    t2, f2 = read_scalars(files[2], "signals/clamp_force_measured_n")
    assert t0.size > 10 and np.array_equal(t0, t2) and not np.array_equal(f0, f2)
