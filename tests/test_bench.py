"""``ewb-mj bench`` runs and reports finite, positive figures (no timing assertions)."""

from __future__ import annotations

import json
import math

from ewb_mj.cli.main import main
from ewb_mj.studies.bench import format_table


def _positive(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def test_bench_quick_json(capsys):
    assert main(["bench", "--quick", "--json", "--repeats", "1", "--controllers", "cascaded",
                 "--batch-sizes", "1,4"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert {"machine", "bare_physics", "closed_loop", "batched", "reduced"} <= set(r)
    assert _positive(r["bare_physics"]["us_per_step"]) and _positive(r["bare_physics"]["realtime_factor"])
    for kind in ("compiled", "python", "batch"):
        e = r["closed_loop"]["cascaded"][kind]
        assert all(_positive(e[k]) for k in ("realtime_factor", "us_per_step", "wall_over_bare", "cpu_us_per_step"))
    assert set(r["batched"]) == {"1", "4"}
    for e in r["batched"].values():
        assert all(_positive(e[k]) for k in ("realtime_factor", "bare_realtime_factor", "us_per_sim_step",
                                             "throughput_over_single", "cpu_us_per_sim_step"))
        assert math.isfinite(e["python_overhead_pct"]) and math.isfinite(e["python_overhead_cpu_pct"])
        assert _positive(e["python_share_pct"])
    assert _positive(r["reduced"]["realtime_factor"])
    assert "bare physics" in format_table(r)


def test_bench_bad_input(capsys):
    assert main(["bench", "--batch-sizes", "1,x"]) == 2
    assert main(["bench", "--controllers", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("ewb-mj bench: error:") for line in err)
