"""Write ``docs/faults.md``: the bad inputs tried and the faults simulated, with what each gives.

Every row comes from actually running it: the bad inputs through ``ewb-mj
simulate`` in this process (exit code and the stderr line), the faults on the
multibody plant with the cascaded and the state-feedback controllers
(:func:`ewb_mj.loop.faults.assess_faults`). Run from the repository root::

    PYTHONPATH=. .venv/bin/python docs/faults_table.py
"""

from __future__ import annotations

import contextlib
import io
import math
import sys
import tempfile
from pathlib import Path

from ewb_mj.cli.common import write_atomic
from ewb_mj.cli.main import main
from ewb_mj.controllers import make_controller
from ewb_mj.loop.faults import assess_faults
from ewb_mj.loop.runner import batch_member, make_plant, run_closed_loop
from ewb_mj.loop.scenarios import FAULT_SCENARIO_NAMES, build_scenario
from ewb_mj.model.params import nominal_parameters
from ewb_mj.plants.multibody import quiet_warnings

#: (what, file name, file text or None, extra simulate options)
BAD_INPUTS = [
    ("unknown field", "p.toml", 'colour = "red"\n', ["--params", "{f}"]),
    ("wrong type (string)", "p.toml", 'wedge_mass_kg = "heavy"\n', ["--params", "{f}"]),
    ("wrong type (bool)", "p.toml", "wedge_mass_kg = true\n", ["--params", "{f}"]),
    ("NaN", "p.toml", "wedge_mass_kg = nan\n", ["--params", "{f}"]),
    ("infinity", "p.toml", "caliper_stiffness_n_per_m = inf\n", ["--params", "{f}"]),
    ("negative mass", "p.toml", "wedge_mass_kg = -0.5\n", ["--params", "{f}"]),
    ("zero resistance", "p.toml", "motor_resistance_ohm = 0.0\n", ["--params", "{f}"]),
    ("wedge angle 45.8 deg", "p.toml", "wedge_angle_rad = 0.8\n", ["--params", "{f}"]),
    ("timestep too large", "p.toml", "timestep_s = 0.01\n", ["--params", "{f}"]),
    ("table instead of fields", "p.toml", "[wedge]\nwedge_mass_kg = 0.5\n", ["--params", "{f}"]),
    ("empty parameter file", "p.toml", "", ["--params", "{f}"]),
    ("--set NaN", None, None, ["--set", "wedge_angle_rad=nan"]),
    ("--set unknown", None, None, ["--set", "colour=red"]),
    ("empty demand file", "d.csv", "", ["--demand-file", "{f}"]),
    ("demand: wrong header", "d.csv", "time,force\n0,0\n", ["--demand-file", "{f}"]),
    ("demand: not a number", "d.csv", "t_s,demand_n\n0,0\n0.1,abc\n", ["--demand-file", "{f}"]),
    ("demand: NaN", "d.csv", "t_s,demand_n\n0,0\n0.1,nan\n", ["--demand-file", "{f}"]),
    ("demand: non-monotonic time", "d.csv", "t_s,demand_n\n0,0\n0.2,1000\n0.1,2000\n", ["--demand-file", "{f}"]),
    ("demand beyond 90 kN", "d.csv", "t_s,demand_n\n0,0\n0.1,95000\n", ["--demand-file", "{f}"]),
    ("model file does not compile", "m.xml", "<mujoco><worldbody>", ["--model", "{f}"]),
    ("model file of another system", "m.xml", "<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>",
     ["--model", "{f}"]),
    ("diverges: 1 mg wedge", None, None, ["--set", "wedge_mass_kg=1e-6", "--plant", "multibody"]),
    ("diverges: caliper 1e11 N/m", None, None, ["--set", "caliper_stiffness_n_per_m=1e11", "--plant", "multibody"]),
]


def _run_cli(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = int(exc.code)
    return rc, err.getvalue().strip()


def bad_input_rows(tmp: Path) -> list[str]:
    """One Markdown row per bad input: what, exit code, the stderr line (paths shortened)."""
    rows = []
    for i, (what, name, text, extra) in enumerate(BAD_INPUTS):
        out = tmp / f"out{i}"
        f = tmp / f"{i}-{name}" if name else None
        if f is not None:
            f.write_text(text)
        args = [a.replace("{f}", str(f)) for a in extra]
        plant = [] if "--plant" in args or "--model" in args else ["--plant", "reduced"]
        if "--model" in args:
            plant = ["--plant", "multibody"]
        rc, err = _run_cli(["simulate", "--scenario", "step", "--duration", "0.15", "--out", str(out),
                            "--no-progress", *plant, *args])
        written = sorted(p.name for p in out.iterdir()) if out.exists() else []
        line = err.replace(str(tmp) + "/", "").replace("|", "\\|")
        rows.append(f"| {what} | {rc} | `{line}` | {', '.join(written) or 'nothing'} |")
    return rows


def _fmt_ms(x: float) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{1e3 * x:.1f}"


def fault_rows() -> list[str]:
    """One Markdown row per fault scenario and controller."""
    p = nominal_parameters()
    rows = []
    for controller in ("cascaded", "state-feedback"):
        for name in FAULT_SCENARIO_NAMES:
            scenario = build_scenario(name, p)
            ctl = make_controller(controller, p, **dict(scenario.controller_options))
            series = batch_member(run_closed_loop(make_plant("mujoco", p, scenario), ctl, scenario), 0)
            a = assess_faults(series, scenario, p)
            release = _fmt_ms(a.get("release_time_s")) if a["kind"] == "power-loss" else ""
            rows.append(
                f"| {name} | {controller} | {'yes' if a['stable'] else 'no'} | "
                f"{'yes' if a['diagnosis_raised'] else 'no'} | {_fmt_ms(a['diagnosis_latency_s'])} | "
                f"{_fmt_ms(a['diagnosis_after_visible_s']) if a['diagnosis_raised'] else '-'} | "
                f"{a['force_at_fault_n'] / 1e3:.1f} / {a['peak_force_after_fault_n'] / 1e3:.1f} / "
                f"{a['final_force_n'] / 1e3:.1f} | {release or '-'} | {'yes' if a['ok'] else 'NO'} | {a['outcome']} |")
            print(rows[-1], flush=True)
    return rows


def main_() -> int:
    with tempfile.TemporaryDirectory() as tmp, quiet_warnings():
        bad = bad_input_rows(Path(tmp))
    faults = fault_rows()
    text = "\n".join([
        "# Bad input, divergence and faults",
        "",
        "Produced by `PYTHONPATH=. .venv/bin/python docs/faults_table.py` (every row was run; the tests are",
        "`tests/test_bad_input.py`, `tests/test_divergence.py`, `tests/test_faults.py`).",
        "",
        "## Bad inputs (`ewb-mj simulate --scenario step ...`)",
        "",
        "Exit code 2: refused before anything runs, nothing written. Exit code 3: the multibody simulation",
        "diverged; the series so far is written as `timeseries.partial.csv` and `summary.json` says",
        '`"complete": false` with the reason.',
        "",
        "| input | exit | stderr (one line) | written |",
        "|---|---|---|---|",
        *bad,
        "",
        "## Faults of the brake (`ewb-mj simulate --scenario NAME`, multibody plant, mu = 0.4, forward)",
        "",
        "Fault at 0.25 s (`stuck-force-sensor`: 0.3 s, and the demand rises 1.5x; `current-limit`: the limit is",
        "40 A for the whole run, 20 kN step in the ABS mode). *Stable*: the force stays inside the sensor's",
        "range and over the last 50 ms varies by less than max(500 N, 5 % of the demand) with the motor at",
        "rest. *After visible*: from the first sample at which the trajectory and the measured force part by",
        "more than the TG's tolerance (1.5 kN + 5 %) to the flag (negative: the frozen-signal check rose",
        "first). *ok*: stable, or diagnosed within 50 ms of the fault becoming visible. Force: at the fault /",
        "peak after it / mean of the last 50 ms, kN. Release: after a power loss, time until the force stays",
        "below 5 % of its value at the loss.",
        "",
        "| scenario | controller | stable | diagnosis | after fault [ms] | after visible [ms] | force [kN] | "
        "release [ms] | ok | outcome |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *faults,
        "",
    ])
    path = Path(__file__).resolve().parent / "faults.md"
    write_atomic(path, text)
    sys.stdout.write(f"wrote {path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main_())
