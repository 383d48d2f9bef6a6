"""A measurement against the simulation (issue 13 item 4): ``ewb-mj compare`` and demand files
with any column names."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main

from ewb_mj.cli.main import main
from ewb_mj.loop.scenarios import Profile
from ewb_mj.studies.compare import delay_estimate_s, held_demand_profile

RENAMED = {"t_s": "time", "demand_n": "F_soll", "clamp_force_n": "F_ist", "motor_current_a": "I_mot",
           "motor_angle_rad": "phi"}
MAPPING = "t=time,demand=F_soll,force=F_ist,current=I_mot,angle=phi"


def _bench_log(source: Path, target: Path) -> None:
    """``simulate``'s series as a bench log: columns renamed, in another order, one column added."""
    with open(source) as fh:
        rows = list(csv.reader(fh))
    header = [RENAMED.get(c, c) for c in rows[0]]
    order = list(reversed(range(len(header))))
    with open(target, "w") as fh:
        fh.write(",".join(["comment"] + [header[j] for j in order]) + "\n")
        for r in rows[1:]:
            fh.write(",".join(["bench-7"] + [r[j] for j in order]) + "\n")


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("compare")
    out = folder / "sim"
    assert main(["simulate", "--scenario", "step", "--duration", "0.25", "--seed", "4", "--out", str(out)]) == 0
    _bench_log(out / "timeseries.csv", folder / "bench.csv")
    return folder


def test_compare_reproduces_its_own_series(simulated, capsys):
    out = simulated / "cmp"
    rc, err = run_main(["compare", "--measured", str(simulated / "bench.csv"), "--columns", MAPPING, "--plant", "both",
                        "--seed", "4", "--trajectory-mode", "abs", "--out", str(out)], capsys)
    assert rc == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    same, other = metrics["plants"]["multibody"], metrics["plants"]["reduced"]
    for role in ("force", "current", "angle"):
        assert same[role]["fit_pct"] >= 99.9, (role, same[role])
        assert same[role]["delay_s"] == 0.0
    # The reduced plant is another model: its fit is lower, clearly so in the current.
    assert other["force"]["fit_pct"] < same["force"]["fit_pct"]
    assert other["current"]["fit_pct"] < 90.0
    for name in ("report.md", "comparison.png"):
        assert (out / name).stat().st_size > 0
    assert "| multibody | force | `F_ist` |" in (out / "report.md").read_text()


def test_fit_is_recomputed_from_the_files(simulated, capsys):
    """The reported force fit, recomputed from the bench log and a plain simulate run with the
    log's demand: the definition 100 (1 - ||y - y_sim|| / ||y - mean y||)."""
    out = simulated / "cmp_reduced"
    rc, err = run_main(["compare", "--measured", str(simulated / "bench.csv"), "--columns", MAPPING, "--plant",
                        "reduced", "--seed", "4", "--trajectory-mode", "abs", "--out", str(out)], capsys)
    assert rc == 0, err
    reported = json.loads((out / "metrics.json").read_text())["plants"]["reduced"]["force"]["fit_pct"]
    rc, err = run_main(["simulate", "--scenario", "step", "--duration", "0.25", "--seed", "4", "--plant", "reduced",
                        "--out", str(simulated / "red")], capsys)
    assert rc == 0, err
    with open(simulated / "sim" / "timeseries.csv") as fh:
        y = np.array([float(r["clamp_force_n"]) for r in csv.DictReader(fh)])
    with open(simulated / "red" / "timeseries.csv") as fh:
        y_sim = np.array([float(r["clamp_force_n"]) for r in csv.DictReader(fh)])
    expected = 100.0 * (1.0 - np.linalg.norm(y - y_sim) / np.linalg.norm(y - y.mean()))
    assert reported == pytest.approx(expected, abs=1e-6)


BAD_FILES = [
    ("time,F_soll\n0,0\n", "no column 'F_ist'", 1),
    ("time,F_soll,F_ist\n0,0,0\n0.1,abc,0\n", "F_soll: not a number", 3),
    ("time,F_soll,F_ist\n0,0,0\n0.2,1000,0\n0.1,1000,0\n", "time goes backwards", 4),
    ("time,F_soll,F_ist\n0,0,0\n0.1,1000,5e6\n", "is the unit N?", 3),
    ("time,F_soll,F_ist\n0,0,0\n0.1,1000\n", "expected 3 columns", 3),
    ("time,F_soll,F_ist\n0,0,0\n0.1,1e6,0\n", "outside the actuator's range", 3),
]


@pytest.mark.parametrize("text, needle, line", BAD_FILES)
def test_bad_measurement_is_one_line(tmp_path, capsys, text, needle, line):
    path = tmp_path / "m.csv"
    path.write_text(text)
    out = tmp_path / "never"
    rc, err = run_main(["compare", "--measured", str(path), "--columns", "t=time,demand=F_soll,force=F_ist",
                        "--out", str(out)], capsys)
    assert rc == 2 and needle in err and f"{path}:{line}" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize("argv, needle", [
    (["--columns", "t=time,demand"], "expected ROLE=COLUMN"),
    (["--columns", "t=time,torque=x"], "unknown role 'torque'"),
    (["--columns", "t=time,demand=F_soll"], "at least one measured channel"),
    (["--plant", "mujoco"], "must be multibody, reduced or both"),
    (["--mu", "2"], "--mu"),
    (["--trajectory-mode", "sport"], "--trajectory-mode"),
])
def test_bad_compare_options(tmp_path, capsys, argv, needle):
    path = tmp_path / "m.csv"
    path.write_text("time,F_soll,F_ist\n0,0,0\n0.1,1000,0\n")
    out = tmp_path / "never"
    base = ["compare", "--measured", str(path), "--out", str(out)]
    if "--columns" not in argv:
        base += ["--columns", "t=time,demand=F_soll,force=F_ist"]
    rc, err = run_main(base + argv, capsys)
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_demand_file_with_extra_columns_and_names(tmp_path, capsys):
    path = tmp_path / "log.csv"
    path.write_text("note,zeit,sollkraft,temperature\nx,0,0,20\nx,0.02,0,20\nx,0.02,4000,21\nx,0.08,4000,22\n")
    out = tmp_path / "sim"
    rc, err = run_main(["simulate", "--scenario", "step", "--plant", "reduced", "--demand-file", str(path),
                        "--demand-columns", "t=zeit,demand=sollkraft", "--out", str(out)], capsys)
    assert rc == 0, err
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    demand = {round(float(r["t_s"]), 6): float(r["demand_n"]) for r in rows}
    assert demand[0.01] == 0.0 and demand[0.05] == 4000.0  # the file's profile, by its own names
    rc, err = run_main(["simulate", "--scenario", "step", "--demand-file", str(path), "--out", str(tmp_path / "n")],
                       capsys)
    assert rc == 2 and "no column 't_s'" in err and "--demand-columns" in err, err


def test_held_demand_profile_is_a_backward_hold():
    profile = held_demand_profile(np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]))
    assert isinstance(profile, Profile)
    # Row i's value holds from t[i-1] (inclusive) up to t[i]; the first before, the last after.
    for t, expected in ((0.0, 1.0), (0.1, 2.0), (0.15, 2.0), (0.2, 3.0), (0.29, 3.0), (0.5, 3.0)):
        assert profile(t) == expected, t


@pytest.mark.parametrize("shift_samples", [-30, -1, 0, 7, 45])
def test_delay_estimate_finds_a_known_shift(shift_samples):
    dt = 1e-3
    t = np.arange(0.0, 2.0, dt)
    rng = np.random.default_rng(1)
    base = np.convolve(rng.standard_normal(len(t) + 400), np.ones(25) / 25, mode="same")
    simulated = base[200:200 + len(t)]
    measured = base[200 - shift_samples:200 - shift_samples + len(t)]  # measured(t) = simulated(t - shift)
    assert delay_estimate_s(t, measured, simulated) == pytest.approx(shift_samples * dt, abs=1e-12)
