"""``ewb-mj export``: the reduced model's state space in JSON, .mat and .npz (issue 13 item 3).

The oracles: ``reduced_model`` built here with the screw efficiency worked out from the
parameters by hand; the files read back with ``json``, ``scipy.io.loadmat`` and ``np.load``;
the discrete model against ``scipy.signal.cont2discrete``; the poles through python-control.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from cli_helpers import run_main
from scipy.io import loadmat
from scipy.signal import cont2discrete

from ewb_mj.model.reduced import reduced_model

CASES = [  # (mu, direction, force, screw)
    (0.2, "forward", 10e3, "ideal"),
    (0.2, "forward", 10e3, "efficiency"),
    (0.6, "forward", 20e3, "efficiency"),
    (0.4, "backward", 15e3, "efficiency"),
    (0.1, "backward", 5e3, "ideal"),
]


def _eta(params, mu: float, screw: str) -> float:
    """The screw efficiency of the reduced model on an apply, from the parameters by hand."""
    if screw == "ideal":
        return 1.0
    if mu < math.tan(params.wedge_angle_rad):
        return params.screw_efficiency_driving
    return 1.0 / params.screw_efficiency_backdriving


def _model(params, mu, direction, force, screw):
    return reduced_model(params.replace(screw_model=screw), mu, direction, force,
                         screw_efficiency=_eta(params, mu, screw))


def _export(tmp_path, capsys, name, *args):
    out = tmp_path / name
    rc, err = run_main(["export", *args, "--out", str(out)], capsys)
    assert rc == 0, err
    return out


def _assert_same_poles(got, want, rtol=1e-9):
    got, want = list(np.asarray(got, dtype=complex)), np.asarray(want, dtype=complex)
    assert len(got) == len(want)
    for w in want:
        i = int(np.argmin([abs(g - w) for g in got]))
        assert abs(got[i] - w) <= rtol * abs(w), (got[i], w)
        got.pop(i)


@pytest.mark.parametrize(("mu", "direction", "force", "screw"), CASES)
def test_json_loads_into_python_control_with_the_models_poles(tmp_path, capsys, params, mu, direction, force, screw):
    control = pytest.importorskip("control")
    out = _export(tmp_path, capsys, "m.json", "--mu", str(mu), "--direction", direction, "--force", str(force),
                  "--screw", screw)
    d = json.loads(out.read_text())
    want = _model(params, mu, direction, force, screw)
    sys_ = control.ss(d["A"], d["B"], d["C"], d["D"])
    _assert_same_poles(sys_.poles(), want.poles)
    reported = np.array(d["poles"]) @ np.array([1.0, 1.0j])
    _assert_same_poles(reported, want.poles)
    for key, arr in (("A", want.A), ("B", want.B), ("C", want.C), ("D", want.D), ("e", want.e), ("f", want.f)):
        np.testing.assert_array_equal(np.array(d[key]), arr, err_msg=key)
    np.testing.assert_array_equal(d["operating_point"]["state"], want.operating_state)
    assert d["screw_efficiency"] == _eta(params, mu, screw)
    assert [s["name"] for s in d["states"]] == ["x_W", "v_W", "theta_M", "omega_M", "i_M"]
    assert [s["unit"] for s in d["states"]] == ["m", "m/s", "rad", "rad/s", "A"]
    assert [(s["name"], s["unit"]) for s in d["inputs"]] == [("u_M", "V")]
    assert [(s["name"], s["unit"]) for s in d["outputs"]] == [("F_N", "N"), ("theta_M", "rad"), ("i_M", "A")]
    assert d["parameters"] == params.replace(screw_model=screw).to_dict()
    # The equilibrium holds the clamp force in the model itself.
    x_eq, u_eq = np.array(d["equilibrium"]["state"]), d["equilibrium"]["voltage_v"]
    residual = want.A @ x_eq + want.B[:, 0] * u_eq + want.e
    assert np.all(np.abs(residual) <= 1e-9 * (np.abs(want.A) @ np.abs(x_eq) + abs(u_eq) * np.abs(want.B[:, 0]) + 1))
    assert want.C[0] @ x_eq + want.f[0] == pytest.approx(force, rel=1e-9)


def test_backward_export_carries_its_affine_terms(tmp_path, capsys, params):
    out = _export(tmp_path, capsys, "b.json", "--mu", "0.4", "--direction", "backward")
    d = json.loads(out.read_text())
    assert np.abs(d["e"]).max() > 0  # the rod's linearisation
    fwd = json.loads(_export(tmp_path, capsys, "f.json", "--mu", "0.4").read_text())
    assert np.abs(fwd["e"]).max() == 0 and np.abs(fwd["f"]).max() == 0


@pytest.mark.parametrize(("mu", "direction", "force", "screw"), [CASES[1], CASES[3]])
def test_mat_and_npz_round_trip(tmp_path, capsys, params, mu, direction, force, screw):
    want = _model(params, mu, direction, force, screw)
    opts = ["--mu", str(mu), "--direction", direction, "--force", str(force), "--screw", screw]
    m = loadmat(_export(tmp_path, capsys, "m.mat", *opts, "--format", "mat"))
    for key in ("A", "B", "C", "D"):
        assert m[key].ndim == 2
        np.testing.assert_array_equal(m[key], getattr(want, key), err_msg=key)
    np.testing.assert_array_equal(m["e"], want.e.reshape(-1, 1))
    np.testing.assert_array_equal(m["f"], want.f.reshape(-1, 1))
    np.testing.assert_array_equal(m["operating_state"], want.operating_state.reshape(-1, 1))
    assert float(m["Ts"].squeeze()) == 0.0
    assert [str(c[0]) for c in m["state_names"].ravel()] == ["x_W", "v_W", "theta_M", "omega_M", "i_M"]
    assert [str(c[0]) for c in m["output_units"].ravel()] == ["N", "rad", "A"]
    assert float(m["parameters"]["wedge_angle_rad"][0, 0].squeeze()) == params.wedge_angle_rad
    _assert_same_poles(m["poles"].ravel(), want.poles)
    with np.load(_export(tmp_path, capsys, "m.npz", *opts), allow_pickle=False) as z:
        for key in ("A", "B", "C", "D", "e", "f", "operating_state"):
            np.testing.assert_array_equal(z[key], getattr(want, key), err_msg=key)
        assert list(z["input_names"]) == ["u_M"] and list(z["state_units"]) == ["m", "m/s", "rad", "rad/s", "A"]
        assert json.loads(str(z["metadata_json"]))["parameters"]["screw_model"] == screw


@pytest.mark.parametrize("fmt", ["json", "mat", "npz"])
def test_discrete_export_is_the_zoh_of_the_continuous(tmp_path, capsys, params, fmt):
    dt = 2e-4
    out = _export(tmp_path, capsys, f"d.{fmt}", "--mu", "0.4", "--direction", "backward", "--sample-time", str(dt))
    want = _model(params, 0.4, "backward", 10e3, "efficiency")
    ad, bd, cd, dd, _ = cont2discrete((want.A, np.column_stack([want.B, want.e]), want.C,
                                       np.zeros((3, 2))), dt, method="zoh")
    if fmt == "json":
        d = json.loads(out.read_text())
        got = {k: np.array(d[k]) for k in ("A", "B", "C", "D", "e")}
        ts = d["sample_time_s"]
    elif fmt == "mat":
        m = loadmat(out)
        got = {k: m[k] for k in ("A", "B", "C", "D")} | {"e": m["e"].ravel()}
        ts = float(m["Ts"].squeeze())
    else:
        with np.load(out) as z:
            got = {k: z[k] for k in ("A", "B", "C", "D", "e")}
            ts = float(z["Ts"])
    assert ts == dt
    np.testing.assert_allclose(got["A"], ad, rtol=1e-9, atol=1e-12 * np.abs(ad).max())
    np.testing.assert_allclose(got["B"], bd[:, :1], rtol=1e-9, atol=1e-12 * np.abs(bd[:, 0]).max())
    np.testing.assert_allclose(got["e"], bd[:, 1], rtol=1e-9, atol=1e-12 * np.abs(bd[:, 1]).max())
    np.testing.assert_array_equal(got["C"], cd)
    np.testing.assert_array_equal(got["D"], dd[:, :1])
    # z-poles are exp(s dt) of the continuous poles
    if fmt == "json":
        _assert_same_poles(np.array(d["poles"]) @ np.array([1.0, 1.0j]), np.exp(want.poles * dt), rtol=1e-9)


def test_to_control_gives_a_named_state_space(tmp_path, capsys, params):
    control = pytest.importorskip("control")
    from ewb_mj.studies.export import to_control

    out = _export(tmp_path, capsys, "b.npz", "--mu", "0.4", "--direction", "backward", "--sample-time", "1e-4")
    sys_ = to_control(out)
    assert isinstance(sys_, control.StateSpace) and sys_.dt == 1e-4
    assert sys_.input_labels == ["u_M"] and sys_.output_labels == ["F_N", "theta_M", "i_M"]
    want = _model(params, 0.4, "backward", 10e3, "efficiency")
    _assert_same_poles(sys_.poles(), np.exp(want.poles * 1e-4))
    # affine: the offsets ride on a second input held at 1; the equilibrium is a fixed point.
    path = _export(tmp_path, capsys, "b.json", "--mu", "0.4", "--direction", "backward")
    aff = to_control(path, affine=True)
    d = json.loads(path.read_text())
    x_eq, u_eq = np.array(d["equilibrium"]["state"]), d["equilibrium"]["voltage_v"]
    dx = aff.A @ x_eq + aff.B @ np.array([u_eq, 1.0])
    assert np.abs(dx).max() <= 1e-6 * np.abs(aff.A @ x_eq).max()
    assert (aff.C @ x_eq + aff.D @ np.array([u_eq, 1.0]))[0] == pytest.approx(10e3, rel=1e-9)


def test_to_control_without_python_control_says_what_to_install(monkeypatch, params):
    from ewb_mj.studies.export import state_space_export, to_control

    monkeypatch.setitem(sys.modules, "control", None)  # import control -> ImportError
    with pytest.raises(ImportError, match="pip install control"):
        to_control(state_space_export(params, 0.4))


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--mu", "-0.1"], "--mu"),
        (["--mu", "nan"], "--mu"),
        (["--mu", "0.4", "--direction", "sideways"], "--direction"),
        (["--mu", "0.4", "--force", "0"], "--force"),
        (["--mu", "0.4", "--force", "1e9"], "--force"),
        (["--mu", "0.4", "--screw", "perfect"], "--screw"),
        (["--mu", "0.4", "--sample-time", "0"], "--sample-time"),
        (["--mu", "0.4", "--sample-time", "-1e-4"], "--sample-time"),
        (["--mu", "0.4", "--format", "xlsx"], "--format"),
        (["--mu", "0.4", "--format", "mat"], "ends in .json"),
        (["--mu", "0.4", "--set", "wedge_angle_rad=0.9"], "wedge_angle_rad"),
    ],
)
def test_bad_options_are_one_line_exit_2_nothing_written(tmp_path, capsys, args, needle):
    rc, err = run_main(["export", *args, "--out", str(tmp_path / "m.json")], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert list(tmp_path.iterdir()) == []


def test_out_without_a_format_or_in_a_missing_folder_is_refused(tmp_path, capsys):
    for out, needle in ((tmp_path / "model.txt", "--format"), (tmp_path / "nowhere" / "m.json", "--out"),
                        (tmp_path, "directory")):
        rc, err = run_main(["export", "--mu", "0.4", "--out", str(out)], capsys)
        assert rc == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert list(tmp_path.iterdir()) == []
