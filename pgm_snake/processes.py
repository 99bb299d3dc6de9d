"""Work spread over spawned worker processes, with failures a user can act on.

Every parallel job in the toolkit (``run_many``'s runs, the coach RL protocols' training runs)
goes through :func:`in_processes`. It uses ``spawn``: each worker starts a fresh interpreter,
which is safe with torch and MuJoCo. A worker that dies raises :class:`WorkerDied`, which says
the likely causes. The stdlib would raise ``BrokenProcessPool`` from deep inside, or, with
``multiprocessing.Pool``, restart the worker forever. An interrupt stops the workers still
running instead of waiting for them.

>>> sorted(in_processes(abs, [-1, 2, -3], jobs=1))
[(0, 1), (1, 2), (2, 3)]
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

__all__ = ["WorkerDied", "in_processes"]


class WorkerDied(RuntimeError):
    """A worker process stopped before it returned its result."""


#: what :class:`WorkerDied` says
WORKER_DIED = ("a worker process stopped before it returned its result. The workers are spawned, so each imports "
               "the script that started them: a script that runs work in parallel (jobs > 1) must do so under "
               "`if __name__ == \"__main__\":`. Otherwise the worker ran out of memory or was killed; try fewer jobs")


def in_processes(fn: Callable[[Any], Any], items: Iterable[Any], jobs: int, serial_here: bool = True) -> Iterator[tuple[int, Any]]:
    """``(index, fn(item))`` for each of ``items``, as each finishes. Runs in ``jobs`` spawned
    processes. With ``serial_here``, when ``jobs <= 1`` or there is one item, it runs here
    instead, in order; without it, always in a worker (whose settings, a torch thread count
    say, stay there). ``fn`` must be importable (a module-level function). A dead worker raises :class:`WorkerDied`. An
    exception from ``fn`` is re-raised as it is. On an interrupt, or when the generator is
    closed, the running workers are terminated: iterate it under ``contextlib.closing`` so that
    an exception in the caller's loop closes it at once."""
    items = list(items)
    if serial_here and (jobs <= 1 or len(items) <= 1):
        for i, item in enumerate(items):
            yield i, fn(item)
        return
    pool = ProcessPoolExecutor(max_workers=max(1, min(jobs, len(items))), mp_context=mp.get_context("spawn"))
    try:
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        for fut in as_completed(futures):
            try:
                value = fut.result()
            except BrokenProcessPool as err:
                raise WorkerDied(WORKER_DIED) from err
            yield futures[fut], value
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown()


def _stop(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's workers, running ones too, and drop what is queued."""
    workers = list((getattr(pool, "_processes", None) or {}).values())  # no public way to stop running ones
    for proc in workers:
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in workers:
        proc.join(timeout=5)
