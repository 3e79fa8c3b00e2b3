"""Independent per-particle work on several processes.

Each particle's fit depends on its own data and random stream only (:mod:`._streams`), so the
results are the same on one process or many, in the same order. The fits spend most of their
time in Python around small kernel calls, which threads cannot share, hence processes. They are
forked where the system can (a script needs no ``if __name__ == "__main__"`` guard, and no
import is repeated); the workers run only the single-threaded kernels, and hold their
numerical libraries to one thread. Elsewhere they are spawned.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import TypeVar

from .._resources import usable_workers

T = TypeVar("T")
R = TypeVar("R")

#: Fewest items worth starting processes for (each start costs about a second of imports).
MIN_PARALLEL_ITEMS = 8


def _one_thread() -> None:
    """Each worker's numerical libraries on one thread: the workers already fill the cores."""
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def map_particles(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int | None,
    progress: bool = False,
    desc: str = "tracks",
) -> list[R]:
    """``[fn(x) for x in items]``, on up to ``workers`` processes (None: the cores this
    process may use) when there are at least :data:`MIN_PARALLEL_ITEMS`; ``fn`` and the items
    must be picklable. An exception of ``fn`` is raised here, the other items cancelled."""
    from tqdm.auto import tqdm

    n = usable_workers(workers, len(items))
    bar = tqdm(total=len(items), desc=desc, unit="particle", disable=not progress)
    try:
        if n <= 1 or len(items) < MIN_PARALLEL_ITEMS:
            out = []
            for item in items:
                out.append(fn(item))
                bar.update()
            return out
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        executor = ProcessPoolExecutor(n, mp_context=context, initializer=_one_thread)
        try:
            futures = [executor.submit(fn, item) for item in items]
            results = []
            for future in futures:
                results.append(future.result())
                bar.update()
        except BaseException:
            executor.shutdown(wait=False, cancel_futures=True)
            raise
        executor.shutdown()
        return results
    finally:
        bar.close()
