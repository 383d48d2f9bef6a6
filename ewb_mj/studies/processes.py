"""Cases in worker processes: longest first, results back in case order, stopped at once on an
interrupt or a failure (the one pool of the validation campaign and the stopping table)."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Sequence
from typing import Any

__all__ = ["map_in_processes"]


def _indexed(item: tuple[Callable, int, Any]) -> tuple[int, Any]:
    function, i, case = item
    return i, function(case)


def map_in_processes(function: Callable[[Any], Any], cases: Sequence[Any], workers: int,
                     cost: Callable[[Any], float] | None = None,
                     progress: Callable[[Iterable, int], Iterable] | None = None) -> list[Any]:
    """``[function(case) for case in cases]``, in ``workers`` processes (in this one for 1);
    ``function`` and the cases must pickle (a module-level function, plain data).

    ``cost(case)`` orders the queue, the costliest first, for a balanced pool; ``progress(iterable,
    total)`` wraps the results as they come (a progress bar). An interrupt (SIGINT, SIGTERM) or a
    failed case terminates the workers at once rather than after the whole queue.
    """
    wrap = progress or (lambda iterable, total: iterable)
    order = sorted(range(len(cases)), key=lambda i: -cost(cases[i])) if cost else list(range(len(cases)))
    done: dict[int, Any] = {}
    if workers <= 1:
        for i in wrap(order, len(order)):
            done[i] = function(cases[i])
    else:
        # Workers come from a fresh server process, not forked from this one: a fork copies
        # the thread pool of polars' CSV writer without its threads, and the child's first
        # CSV then waits forever.
        pool = multiprocessing.get_context("forkserver").Pool(processes=workers)
        try:
            for i, result in wrap(pool.imap_unordered(_indexed, [(function, i, cases[i]) for i in order]),
                                  len(order)):
                done[i] = result
            pool.close()
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()
    return [done[i] for i in range(len(cases))]
