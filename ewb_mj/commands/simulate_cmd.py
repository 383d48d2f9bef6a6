"""``ewb-mj simulate``: one closed-loop simulation of a scenario.

Writes ``DIR/timeseries.csv`` (the runner's columns, one row per control
period) and ``DIR/summary.json`` (the metrics of :mod:`ewb_mj.metrics`, the
scenario, the options). ``mu-sweep`` runs its five mu values as one batch and
writes ``DIR/timeseries_mu<mu>.csv`` per mu, with one summary entry each.
Files are written only after the run has finished, each atomically; bad input
is reported in one line (exit code 2) before anything is written.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

from ..metrics import summarize, timeseries_csv
from ..runner import COLUMNS, PLANT_KINDS, batch_member, make_plant, run_closed_loop
from ..scenarios import DIRECTIONS, SCENARIO_NAMES, Scenario, build_scenario
from .common import UsageError, add_params_options, dumps, finite_float, params_from_args, prepare_out_dir, write_atomic

__all__ = ["register", "run", "simulate", "SimulationOutput", "rerun_hook", "check_arguments"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="run one closed-loop scenario; write timeseries.csv and summary.json")
    p.add_argument("--scenario", required=True, help=f"one of: {', '.join(SCENARIO_NAMES)}")
    p.add_argument("--controller", default="cascaded", help="controller registry name (default cascaded)")
    p.add_argument("--plant", default="mujoco", help="mujoco (multibody) | linear (reduced model)")
    p.add_argument("--mu", type=finite_float, default=0.4, help="friction coefficient, 0 to 1.5 (default 0.4)")
    p.add_argument("--direction", default="forward", help="forward | backward braking")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--demand", type=finite_float, default=None, help="force demand of the scenario, N")
    p.add_argument("--duration", type=finite_float, default=None, help="simulated time, s (default: the scenario's)")
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed (default 0)")
    p.add_argument("--rerun", metavar="FILE.rrd", type=Path, default=None,
                   help="also write a Rerun recording of batch member 0 (mujoco plant)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_params_options(p)
    p.set_defaults(func=run)


def check_arguments(args: argparse.Namespace, force_range_n: float) -> None:
    """Validate the options; :class:`UsageError` naming the first problem."""
    from controllers import CONTROLLER_NAMES

    if args.scenario not in SCENARIO_NAMES:
        raise UsageError(f"--scenario: unknown scenario {args.scenario!r}; known: {', '.join(SCENARIO_NAMES)}")
    if args.controller not in CONTROLLER_NAMES:
        raise UsageError(f"--controller: unknown controller {args.controller!r}; known: {', '.join(CONTROLLER_NAMES)}")
    if args.plant not in PLANT_KINDS:
        raise UsageError(f"--plant: must be one of {', '.join(PLANT_KINDS)}, got {args.plant!r}")
    if args.direction not in DIRECTIONS:
        raise UsageError(f"--direction: must be forward or backward, got {args.direction!r}")
    if not 0.0 <= args.mu <= 1.5:
        raise UsageError(f"--mu: must be in [0, 1.5], got {args.mu:g}")
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration: must be > 0 s, got {args.duration:g}")
    if args.duration is not None and args.duration > 60:
        raise UsageError(f"--duration: at most 60 s, got {args.duration:g}")
    if args.demand is not None and not 0.0 <= args.demand <= force_range_n:
        raise UsageError(f"--demand: must be in [0, {force_range_n:g}] N (the caliper's range), got {args.demand:g}")
    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    if args.rerun is not None:
        if args.plant != "mujoco":
            raise UsageError("--rerun: needs --plant mujoco (the recording draws the multibody model)")
        if args.rerun.suffix != ".rrd":
            raise UsageError(f"--rerun: the recording must end in .rrd, got {args.rerun}")
        parent = args.rerun.parent if str(args.rerun.parent) else Path(".")
        if not parent.is_dir() or not os.access(parent, os.W_OK):
            raise UsageError(f"--rerun: {parent} is not a writable directory")


class SimulationOutput:
    """The files a run produces, as text, before they are written."""

    def __init__(self) -> None:
        self.files: dict[str, str] = {}
        self.summary: dict = {}


def mu_label(mu: float) -> str:
    """File label of a mu value, e.g. ``0.25`` -> ``mu0.25``."""
    return f"mu{mu:.2f}"


def simulate(params, scenario: Scenario, controller_name: str, plant_kind: str, seed: int = 0,
             on_sample=None, progress=None) -> tuple[dict, SimulationOutput]:
    """Run a scenario; return the series and the files' contents (nothing written)."""
    from controllers import make_controller

    controller = make_controller(controller_name, params)
    plant = make_plant(plant_kind, params, scenario, seed=seed)
    series = run_closed_loop(plant, controller, scenario, on_sample=on_sample, progress=progress)
    out = SimulationOutput()
    runs = []
    for b in range(scenario.batch_size):
        member = batch_member(series, b)
        summary = summarize(member, scenario, params.supply_voltage_v)
        if scenario.batch_mu is not None:
            mu = scenario.batch_mu[b]
            summary["mu"] = mu
            name = f"timeseries_{mu_label(mu)}.csv"
        else:
            summary["mu"] = float(member["mu"][0])
            name = "timeseries.csv"
        summary["timeseries"] = name
        summary.pop("scenario", None)
        out.files[name] = timeseries_csv(member, COLUMNS)
        runs.append(summary)
    out.summary = {
        "controller": controller_name,
        "plant": plant_kind,
        "seed": seed,
        "scenario": scenario.to_dict(),
        **({"runs": runs} if scenario.batch_mu is not None else runs[0]),
    }
    return series, out


def rerun_hook(recorder):
    """``on_sample`` adapter for a :class:`viz.recorder.RerunRecorder`: batch member 0's poses and signals."""
    from viz.recorder import SIGNAL_LABELS

    names = [n for n in SIGNAL_LABELS if n in COLUMNS]

    def hook(t_s: float, plant, row: dict) -> None:
        recorder.maybe_log_frame(t_s, plant.data[0], plant.pad_friction_n[0])
        recorder.log_scalars(t_s, {n: float(row[n][0]) for n in names})

    return hook


def run(args: argparse.Namespace) -> int:
    params = params_from_args(args)
    check_arguments(args, params.force_sensor_range_n)
    try:
        scenario = build_scenario(args.scenario, params, mu=args.mu, direction=args.direction,
                                  demand_n=args.demand, duration_s=args.duration)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        from controllers import make_controller

        make_controller(args.controller, params)  # fails early if the controller cannot be built
    except (ImportError, AttributeError) as exc:
        raise UsageError(f"--controller {args.controller}: not available ({exc})") from None
    out_dir = prepare_out_dir(args.out)

    progress = None
    bar = None
    if not args.no_progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=int(round(scenario.duration_s / 1e-4)), unit="step", desc=f"{args.scenario}", leave=False)

        def progress(done: int, total: int) -> None:
            bar.n = done
            bar.refresh()

    recorder = None
    rrd_tmp = None
    on_sample = None
    try:
        if args.rerun is not None:
            from viz.recorder import RerunRecorder

            from ..mujoco_plant import compile_model

            fd, rrd_tmp = tempfile.mkstemp(dir=args.rerun.parent if str(args.rerun.parent) else ".",
                                           prefix=f".{args.rerun.name}.", suffix=".tmp.rrd")
            os.close(fd)
            recorder = RerunRecorder(Path(rrd_tmp), params, compile_model(params), scalar_rate_hz=1000.0)
            recorder.log_static()
            on_sample = rerun_hook(recorder)
        series, output = simulate(params, scenario, args.controller, args.plant, seed=args.seed,
                                  on_sample=on_sample, progress=progress)
        if recorder is not None:
            recorder.close()
            recorder = None
    except BaseException:
        if recorder is not None:
            try:
                recorder.close()
            except Exception:  # noqa: BLE001 - the run's own error is the one to report
                pass
        if rrd_tmp is not None and os.path.exists(rrd_tmp):
            os.unlink(rrd_tmp)
        raise
    finally:
        if bar is not None:
            bar.close()
    output.summary["params"] = params.to_dict()
    for name, text in output.files.items():
        write_atomic(out_dir / name, text)
    write_atomic(out_dir / "summary.json", dumps(output.summary) + "\n")
    if rrd_tmp is not None:
        os.replace(rrd_tmp, args.rerun)
    _print_summary(output.summary, out_dir)
    return 0


def _fmt(value, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, spec)


def _print_summary(summary: dict, out_dir: Path) -> None:
    runs = summary.get("runs", [summary])
    print(f"{summary['scenario']['name']}: {summary['controller']} on the {summary['plant']} plant")
    print("  mu    rise[s]  t95[s]  overshoot[%]  ss-error[%]  peak-batt[A]  hold[W]  ramp-rms[%]  diagnosis")
    for r in runs:
        print(f"  {_fmt(r.get('mu'), '.2f'):5} {_fmt(r['rise_time_s'], '7.4f')}  {_fmt(r['t95_s'], '6.4f')}  "
              f"{_fmt(r['overshoot_pct'], '12.2f')}  {_fmt(r['steady_state_error_pct'], '11.2f')}  "
              f"{_fmt(r['peak_battery_current_a'], '12.1f')}  {_fmt(r['hold_power_w'], '7.2f')}  "
              f"{_fmt(r.get('ramp_rms_error_pct'), '11.2f')}  "
              f"{'raised at ' + _fmt(r['diagnosis_time_s'], '.4f') + ' s' if r['diagnosis_raised'] else 'no'}")
    print(f"wrote {out_dir}")
