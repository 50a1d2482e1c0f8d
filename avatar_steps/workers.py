"""Independent fits in worker processes: the pose search's short fits, several at once.

The pose search (:mod:`avatar_steps.posesearch`) fits the body model from 30 to 50 starts, each
on its own. Python threads gain nothing there (the fit is many small NumPy operations, each under
the interpreter's lock), so the starts of one round are shared among forked processes, which
inherit the loaded body model and the views without copying them. Every fit runs in one BLAS
thread wherever it runs, so the result is the same for any number of workers, one included.

How many: ``AVATAR_STEPS_WORKERS`` where set; else ``OMP_NUM_THREADS`` where set (Snakemake sets
it to a rule's ``threads``: a workflow job keeps to its share of the cores); else every core this
process may use.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor


def worker_count() -> int:
    """Worker processes for the search's fits (at least 1, at most the cores this process may use)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    for name in ("AVATAR_STEPS_WORKERS", "OMP_NUM_THREADS"):
        value = os.environ.get(name, "").strip()
        if value:
            try:
                return max(1, min(int(value), cores))
            except ValueError:
                raise ValueError(f"{name}: a whole number of workers (got {value!r})") from None
    return cores


def _one_blas_thread() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


class Fits:
    """``map(fn, items)``: ``fn`` (a module-level function) on every item, in order, in ``n``
    forked workers, or in this process for ``n == 1``. Made after the state that ``fn`` reads:
    the workers see this process as it was then. A context manager: the workers end with it."""

    def __init__(self, n: int):
        self.pool = None
        if n > 1 and "fork" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("fork")  # the model and the views, not copied
            self.pool = ProcessPoolExecutor(n, mp_context=ctx, initializer=_one_blas_thread)

    def map(self, fn, items) -> list:
        items = list(items)
        if self.pool is None or len(items) < 2:
            return [fn(x) for x in items]
        return list(self.pool.map(fn, items))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        return False
