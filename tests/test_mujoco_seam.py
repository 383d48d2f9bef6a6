"""The MuJoCo seam: what the compiled kernels rely on is checked, the bindings' path gives the
same physics, and a user's model file that hits an ``mju_error`` ends as a diverged run
(exit 3, the partial series kept) instead of taking the process down."""

from __future__ import annotations

import csv
import subprocess
import sys
import types
from pathlib import Path

import mujoco
import numpy as np

from ewb_mj.plants.kernels import SEAM_PROBLEM, seam_problem
from ewb_mj.plants.multibody import MujocoPlant

ROOT = Path(__file__).resolve().parents[1]


def test_the_installed_mujoco_has_the_seam():
    assert SEAM_PROBLEM is None
    assert seam_problem() is None


def test_a_mujoco_without_the_seam_is_named(tmp_path):
    fake = types.SimpleNamespace(MjModel=type("MjModel", (), {}), MjData=mujoco.MjData, __file__=mujoco.__file__)
    assert seam_problem(fake) == "mujoco.MjModel has no _address"
    lib_less = types.SimpleNamespace(MjModel=mujoco.MjModel, MjData=mujoco.MjData,
                                     __file__=str(tmp_path / "__init__.py"))
    assert seam_problem(lib_less).startswith("no libmujoco shared library")


def test_bindings_step_is_the_compiled_step_bit_for_bit(params):
    """The fallback path (``mujoco.mj_step`` of the bindings) and the compiled ``mj_step``
    advance the same model through the same friction kernel: identical states."""
    plants = [MujocoPlant(params, bindings_step=flag) for flag in (False, True)]
    assert [p.bindings_step for p in plants] == [False, True]
    for plant in plants:
        plant.set_friction(0.5)
        plant.set_disc_speed(20.0)
        for k in range(400):
            plant.step(np.array([12.0 if k < 250 else -3.0]))
    a, b = (p.data[0] for p in plants)
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel)
    assert np.array_equal(plants[0].pad_stuck, plants[1].pad_stuck)


def _user_model(tmp_path: Path, memory: str) -> Path:
    """The committed caliper model with a given arena size, beside a link to the meshes."""
    (tmp_path / "meshes").symlink_to(ROOT / "meshes")
    (tmp_path / "models").mkdir()
    text = (ROOT / "models" / "ewb_caliper.xml").read_text()
    text = text.replace('<mujoco model="ewb_caliper">', f'<mujoco model="ewb_caliper">\n  <size memory="{memory}"/>', 1)
    path = tmp_path / "models" / "small_arena.xml"
    path.write_text(text)
    return path


def _simulate(model: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ewb_mj", "simulate", "--scenario", "step", "--model", str(model),
                           "--duration", "0.3", "--out", str(out), "--no-progress"], capture_output=True, text=True,
                          timeout=600)


def test_mju_error_in_a_users_model_is_exit_3_with_the_partial_series(tmp_path):
    # 10 KiB: enough for the released brake, too little once the pads carry load.
    out = tmp_path / "run"
    result = _simulate(_user_model(tmp_path, "10K"), out)
    assert result.returncode == 3, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "MuJoCo error" in lines[0] and "mj_stackAlloc" in lines[0]
    assert "Traceback" not in result.stderr
    with open(out / "timeseries.partial.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][0] == "t_s" and len(rows) >= 2


def test_a_users_model_that_cannot_even_start_is_bad_input(tmp_path):
    result = _simulate(_user_model(tmp_path, "4K"), tmp_path / "run")
    assert result.returncode == 2
    assert "released keyframe" in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
