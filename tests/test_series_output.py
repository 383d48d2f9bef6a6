"""The time-series writers give back the doubles they were handed, and the campaigns' worker
processes can write series after the parent has."""

from __future__ import annotations

import sys
import threading

import numpy as np

from ewb_mj.studies.metrics import read_timeseries_csv, timeseries_csv
from ewb_mj.studies.processes import map_in_processes

#: Doubles whose text is easy to get wrong: signed zero, the smallest subnormal, the largest
#: double, non-finite values, thirds, a time step's rounding error, values near the switch
#: between positional and exponent notation.
AWKWARD = np.array([0.0, -0.0, 5e-324, sys.float_info.max, -sys.float_info.max, np.nan, np.inf, -np.inf, 1.0 / 3.0,
                    -2.0 / 3.0, 3 * 1e-4, 1e-5, 1e-7, 123456789012345680.0, 1e16, 1e15 + 0.5, 2.0**-1074 * 3,
                    0.1 + 0.2, 87.97653958944281, -4.560821227352067e-7])


def _series(rows: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    values = np.concatenate([AWKWARD, rng.standard_normal(rows) * 10.0 ** rng.integers(-12, 12, rows)])
    return {"t_s": (np.arange(values.size) + 1) * 1e-4, "clamp_force_n": values,
            "mu": rng.uniform(0, 1, values.size), "diagnosis_flag": rng.uniform(size=values.size) < 0.5}


def test_csv_reads_back_the_same_doubles_bit_for_bit(tmp_path):
    series = _series(50_000, 1)  # more rows than one block: the writer's threads are used
    path = tmp_path / "timeseries.csv"
    path.write_text(timeseries_csv(series, tuple(series)))
    back = read_timeseries_csv(path)
    assert list(back) == list(series)
    for name, value in series.items():
        if value.dtype == bool:
            assert np.array_equal(back[name], value)
        else:  # the bits themselves: -0.0 stays negative, every NaN a NaN
            assert np.array_equal(back[name].view(np.int64)[~np.isnan(value)], value.view(np.int64)[~np.isnan(value)])
            assert np.array_equal(np.isnan(back[name]), np.isnan(value))
    text = path.read_text()
    assert text.splitlines()[0] == ",".join(series) and text.count("\n") == len(series["t_s"]) + 1


def _csv_lines(seed: int) -> int:
    series = _series(30_000, seed)
    return timeseries_csv(series, tuple(series)).count("\n")


def test_worker_processes_write_series_after_the_parent_has():
    """A forked worker inherited the CSV writer's thread pool without its threads and hung on its
    first series (seen in the suite); the workers come from a forkserver now."""
    assert _csv_lines(0) == 30_000 + len(AWKWARD) + 1  # the parent writes first: its writer's threads start
    results: list = []
    worker = threading.Thread(target=lambda: results.append(map_in_processes(_csv_lines, [1, 2, 3], workers=2)),
                              daemon=True)
    worker.start()
    worker.join(timeout=120.0)
    assert not worker.is_alive(), "the worker processes hung"
    assert results == [[30_000 + len(AWKWARD) + 1] * 3]
