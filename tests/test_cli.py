"""The command line: one-line errors with exit code 2, and valid answers (issue 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def ewb(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ewb_mj", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--mu", "-0.1"], "--mu"),
        (["--mu", "nan"], "--mu"),
        (["--force", "1e9"], "--force"),
        (["--direction", "sideways"], "--direction"),
        (["--model", "/nonexistent/ewb_caliper.xml"], "no such model file"),
        (["--set", "wedge_angle_rad=0.9"], "wedge_angle_rad"),
        (["--set", "colour=red"], "unknown parameter"),
    ],
)
def test_statics_bad_input_is_one_line_exit_2(args, needle):
    r = ewb("statics", *args)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert needle in lines[0]
    assert "Traceback" not in r.stderr


def test_broken_model_file_is_refused(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body><geom type='box'/></body></worldbody>")
    r = ewb("statics", "--model", str(bad))
    assert r.returncode == 2 and "does not compile" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_unholdable_force_is_an_answer(params):
    r = ewb("statics", "--mu", "1.0", "--force", "40000", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["holdable"] is False
    # 40 kN at mu = 1 needs (L/2 pi) cos(a) (mu - tan a) F_N = 3.8 N m > 2.4 N m stall.
    assert 20e3 < out["max_holdable_force_n"] < 40e3


def test_statics_json_has_the_documented_keys(params):
    r = ewb("statics", "--mu", "0.4", "--direction", "forward", "--force", "20000", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["holdable"] is True
    for key in ("clamp_force_n", "spindle_force_n", "motor_torque_nm", "motor_current_a", "analytic_spindle_force_n",
                "pad_friction_ratio", "brake_torque_nm", "ramp_forward_force_n", "ramp_backward_force_n",
                "max_penetration_m", "caliper_deflection_m", "wedge_position_m"):
        assert key in out and isinstance(out[key], float), key
    assert out["clamp_force_n"] == pytest.approx(20e3, rel=1e-3)


def test_committed_model_file_drives_the_same_statics(params):
    r = ewb("statics", "--mu", "0.4", "--force", "20000", "--json", "--model", "models/ewb_caliper.xml")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["pad_friction_ratio"] == pytest.approx(0.4, rel=0.01)


def test_params_json_si_keys():
    r = ewb("params", "--json")
    assert r.returncode == 0
    out = json.loads(r.stdout)
    for key in ("wedge_angle_rad", "caliper_stiffness_n_per_m", "screw_lead_m", "supply_voltage_v",
                "effective_radius_m"):
        assert key in out


def test_a_closed_pipe_ends_quietly():
    # ``ewb-mj params | head``: the reader goes away; no traceback, no "Exception ignored".
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "ewb_mj", "params", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert b"Traceback" not in err and b"Exception ignored" not in err, err


def test_design_labels_each_gain_with_its_design_and_units(capsys):
    from ewb_mj.cli.main import main
    from ewb_mj.controllers.state_feedback import design_state_feedback
    from ewb_mj.model.params import nominal_parameters

    assert main(["design"]) == 0
    text = capsys.readouterr().out
    p = nominal_parameters()
    for integral, label in ((False, "without PI:"), (True, "with PI (")):
        k = design_state_feedback(p, integral=integral).K
        line = next(line for line in text.splitlines() if line.strip().startswith(label))
        assert f"{k[0]:.4g} V/m (x_W)" in line and f"{k[4]:.4g} V/A (i_M)" in line, line
    assert "integral gain k_i" in text and "V/(N s)" in text


def test_params_command_imports_no_physics():
    # Start-up: a command that simulates nothing loads neither MuJoCo, numba nor scipy
    # (the bench times it; here the structure is checked, not the clock).
    import subprocess
    import sys

    code = ("import sys; from ewb_mj.cli.main import main; main(['params', '--json']); "
            "heavy = [m for m in ('mujoco', 'numba', 'scipy') if m in sys.modules]; "
            "sys.stderr.write(','.join(heavy))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def test_simulate_help_lists_every_scenario_and_controller(capsys):
    import pytest

    from ewb_mj.cli.main import main
    from ewb_mj.controllers import CONTROLLER_DESCRIPTIONS, CONTROLLER_NAMES
    from ewb_mj.loop.scenarios import SCENARIO_DESCRIPTIONS, SCENARIO_NAMES

    assert set(SCENARIO_DESCRIPTIONS) == set(SCENARIO_NAMES)
    assert set(CONTROLLER_DESCRIPTIONS) == set(CONTROLLER_NAMES)
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    for name, line in (*SCENARIO_DESCRIPTIONS.items(), *CONTROLLER_DESCRIPTIONS.items()):
        assert f"{name:21s} {line}" in text, name
    assert "default cascaded" in text


def test_every_help_with_a_controller_or_scenario_option_lists_them_with_a_line_each():
    import argparse

    from ewb_mj.cli.main import build_parser
    from ewb_mj.controllers import CONTROLLER_DESCRIPTIONS
    from ewb_mj.loop.scenarios import SCENARIO_DESCRIPTIONS

    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    checked = []
    for name, sub in commands.items():
        options = {o for action in sub._actions for o in action.option_strings}
        text = sub.format_help()
        if options & {"--controller", "--controllers"}:
            checked.append(name)
            for controller, line in CONTROLLER_DESCRIPTIONS.items():
                assert f"{controller:21s} {line}" in text, (name, controller)
        if "--scenario" in options:
            for scenario, line in SCENARIO_DESCRIPTIONS.items():
                assert f"{scenario:21s} {line}" in text, (name, scenario)
    # the commands that run a controller of the user's choice
    assert {"simulate", "sweep", "scenario-table", "compare", "stopping-table", "validate", "figures"} <= set(checked)


def test_every_option_with_a_default_says_it_in_its_help():
    import argparse

    from ewb_mj.cli.main import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    silent = []
    for name, sub in commands.items():
        formatter = sub._get_formatter()
        for action in sub._actions:
            if not action.option_strings or action.help is argparse.SUPPRESS:
                continue
            if action.default in (None, False, []) or action.default is argparse.SUPPRESS:
                continue
            text = formatter._expand_help(action) if action.help else ""
            if "default" not in text:
                silent.append(f"{name} {action.option_strings[-1]}")
        assert str(commands[name].format_help())  # every help still formats
    assert not silent, silent


def test_earlier_scenario_names_still_work_with_a_one_line_notice(tmp_path, capsys, params):
    """Each fault scenario is named as its fault kind; the earlier names still run."""
    from ewb_mj.cli.main import main
    from ewb_mj.loop.scenarios import build_scenario

    assert build_scenario("stuck-sensor", params).name == "stuck-force-sensor-rising-demand"
    assert build_scenario("sensor-stuck", params).faults[0].kind == build_scenario("sensor-stuck", params).name
    out = tmp_path / "run"
    code = main(["simulate", "--scenario", "sensor-noisy", "--plant", "reduced", "--duration", "0.05",
                 "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0
    assert err.strip().splitlines() == ["ewb-mj: note: scenario sensor-noisy is now noisy-force-sensor"]
    assert json.loads((out / "summary.json").read_text())["scenario"]["name"] == "noisy-force-sensor"


def test_the_command_line_keeps_freed_memory_for_the_next_arrays():
    # glibc hands large freed blocks back to the OS at once, so every run's series fault their
    # pages in anew; the command line keeps them (counted by the kernel: minor page faults).
    code = """
import resource, sys
import numpy as np
if sys.argv[1] == "keep":
    from ewb_mj.cli.main import keep_freed_memory
    keep_freed_memory()
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(3):
    a = [np.ones(2_000_000) for _ in range(4)]
    del a
before = faults()
for _ in range(20):
    a = [np.ones(2_000_000) for _ in range(4)]  # 64 MB of series a run
    del a
print(faults() - before)
"""
    counts = {}
    for mode in ("keep", "default"):
        out = subprocess.run([sys.executable, "-c", code, mode], capture_output=True, text=True, check=True)
        counts[mode] = int(out.stdout.strip())
    if sys.platform != "linux" or counts["default"] < 1000:
        pytest.skip(f"this allocator keeps freed blocks anyway ({counts})")
    # The default maps every 16 MB block afresh (tens of thousands of faults here); kept memory, none.
    assert counts["keep"] < counts["default"] / 100, counts


def test_the_command_line_runs_openblas_on_one_thread():
    # The matrices are tiny: OpenBLAS's threads only spin on the other core. Counted by the
    # kernel: the process's threads after a matrix product, with and without the command line.
    import os

    code = """
import os, sys
if sys.argv[1] == "cli":
    import ewb_mj.cli.main  # noqa: F401
import numpy as np
a = np.random.default_rng(0).random((400, 400))
a @ a
print(len(os.listdir("/proc/self/task")))
"""
    if not os.path.isdir("/proc/self/task") or (os.cpu_count() or 1) < 2:
        pytest.skip("needs Linux's /proc and two cores")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    threads = {mode: int(subprocess.run([sys.executable, "-c", code, mode], capture_output=True, text=True,
                                        check=True, env=env).stdout) for mode in ("cli", "plain")}
    if threads["plain"] <= 1:
        pytest.skip(f"this numpy's BLAS starts no threads ({threads})")
    assert threads["cli"] < threads["plain"], threads
    assert threads["cli"] == 1, threads
