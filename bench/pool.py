"""Worker pools for the long experiments that stop when asked.

``concurrent.futures.ProcessPoolExecutor`` alone does not: on Ctrl-C its ``with`` block waits for
every queued job, and a SIGTERM to the parent leaves its workers running the queue (a study's
workers went on starting trials after the parent was gone). :func:`pool_map` cancels the queue,
asks the running jobs to stop (SIGINT to each worker: a trial's launcher then stops its stack, as
``tandem up`` does on Ctrl-C), waits ``grace_s`` and kills what is left (a trial's guard process
then stops that trial's services). Every result received before the stop has been yielded.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

__all__ = ["pool_map"]

J = TypeVar("J")
R = TypeVar("R")

_stopping = False  # in a worker: a stop was asked, start no further job


def _on_stop(_signum: int, _frame: Any) -> None:
    global _stopping
    _stopping = True


def _init_worker() -> None:
    # SIGUSR1: the parent's stop (a trial's launcher replaces the SIGINT handler while it runs, not this
    # one); SIGINT (Ctrl-C reaches the whole process group): noted, an idle worker must not die of it
    signal.signal(signal.SIGUSR1, _on_stop)
    signal.signal(signal.SIGINT, _on_stop)


def _call(fn: Callable[[Any], Any], job: Any) -> Any:
    if _stopping:
        raise RuntimeError("stopping: job not started")
    return fn(job)


def _raise_interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def pool_map(
    fn: Callable[[J], R],
    jobs: Iterable[J],
    n_jobs: int,
    ordered: bool = True,
    mp_context: Any = None,
    grace_s: float = 20.0,
    label: str = "pool",
) -> Iterator[R]:
    """``fn(job)`` for every job in ``n_jobs`` worker processes; yields the results in job order
    (``ordered``) or as they finish. Ctrl-C or SIGTERM stops the pool (module docstring) and raises
    KeyboardInterrupt once no worker is left."""
    jobs = list(jobs)
    ex = ProcessPoolExecutor(max_workers=max(1, n_jobs), mp_context=mp_context, initializer=_init_worker)
    main = threading.current_thread() is threading.main_thread()
    # SIGINT too: a process started in the background of a script inherits SIGINT ignored, and
    # Python then installs no KeyboardInterrupt for it; a Ctrl-C or kill -INT must stop the pool anyway
    old = {sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGTERM, signal.SIGINT)} if main else {}
    done_ok = False
    try:
        futs: list[Future[R]] = [ex.submit(_call, fn, j) for j in jobs]
        for fu in futs if ordered else as_completed(futs):
            yield fu.result()
        done_ok = True
    finally:
        if done_ok:
            ex.shutdown(wait=True)
        else:
            _stop(ex, grace_s, label)
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _stop(ex: ProcessPoolExecutor, grace_s: float, label: str) -> None:
    procs = list(getattr(ex, "_processes", {}).values())  # the workers (CPython's executor keeps them here)
    print(f"[{label}] stopping: queued jobs cancelled, {len(procs)} worker(s) asked to stop", file=sys.stderr)
    ex.shutdown(wait=False, cancel_futures=True)
    for sig in (signal.SIGUSR1, signal.SIGINT):
        for p in procs:
            if p.is_alive() and p.pid:
                try:
                    os.kill(p.pid, sig)
                except ProcessLookupError:
                    pass
    deadline = time.monotonic() + grace_s
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
    left = [p for p in procs if p.is_alive()]
    for p in left:
        p.kill()
        p.join(5.0)
    if left:
        print(f"[{label}] {len(left)} worker(s) did not stop within {grace_s:.0f} s: killed", file=sys.stderr)
