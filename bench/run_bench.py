"""Run the ewb-mj benchmark (``ewb-mj bench``), optionally with a profile of one closed-loop run.

Usage::

    python bench/run_bench.py                 # the table
    python bench/run_bench.py --json out.json # also the figures as JSON
    python bench/run_bench.py --quick         # a tiny version
    python bench/run_bench.py --profile prof.txt [--controller cascaded] [--batch 1]
                                              # pyinstrument profile of one 0.2 s closed-loop run

The figures are those of :func:`ewb_mj.studies.bench.run_benchmark`; see its module docstring.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def profile(controller: str, batch: int, duration_s: float) -> str:
    """Text profile (pyinstrument) of one closed-loop step-scenario run in the Python loop: on
    :class:`~ewb_mj.plants.multibody.MujocoPlant` for one simulation (``native=False``; the compiled
    loop shows as one frame), on the batched plant for a batch."""
    import numpy as np
    from pyinstrument import Profiler

    from ewb_mj.controllers import make_controller
    from ewb_mj.loop.runner import run_closed_loop
    from ewb_mj.loop.scenarios import build_scenario
    from ewb_mj.model.params import nominal_parameters
    from ewb_mj.plants.batched import BatchMujocoPlant
    from ewb_mj.plants.multibody import MujocoPlant

    p = nominal_parameters()
    scenario = build_scenario("step", p, duration_s=duration_s)
    if batch > 1:
        scenario = dataclasses.replace(scenario, batch_mu=tuple(float(v) for v in np.linspace(0.2, 0.8, batch)))
    plant = BatchMujocoPlant(p, batch) if batch > 1 else MujocoPlant(p)
    ctrl = make_controller(controller, p)
    run_closed_loop(plant, ctrl, scenario, duration_s=0.01, native=False)  # warm up
    prof = Profiler(interval=0.0002)
    prof.start()
    run_closed_loop(plant, ctrl, scenario, native=False)
    prof.stop()
    return prof.output_text(unicode=False, color=False)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny durations")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--profile", type=Path, default=None, metavar="FILE", help="write a profile instead")
    ap.add_argument("--controller", default="cascaded", help="controller of the profile")
    ap.add_argument("--batch", type=int, default=1, help="batch size of the profile")
    ap.add_argument("--duration", type=float, default=0.2, help="simulated time of the profile, s")
    args = ap.parse_args(argv)
    if args.profile is not None:
        text = profile(args.controller, args.batch, args.duration)
        args.profile.write_text(text)
        sys.stdout.write(text)
        return 0
    from ewb_mj.studies.bench import format_table, run_benchmark

    result = run_benchmark(quick=args.quick, repeats=args.repeats)
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    sys.stdout.write(format_table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
