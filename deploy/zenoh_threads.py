"""How many threads Zenoh runs in each service of the stack (the ``ZENOH_RUNTIME`` environment variable).

Zenoh (eclipse-zenoh 1.x) runs its work on tokio runtimes of its own: ``rx`` (two worker threads: reading
the links), ``tx`` (one: writing them), ``app`` (one or two: the API), ``acc`` and ``net``. A message
received wakes an rx thread, a message put wakes the tx thread, and with two rx workers tokio also
wakes the idle one to look for work. At 500 Hz each wake-up is a futex and a context switch
(docs/realtime.md, "What a 500 Hz link costs").

``one`` (the stack's default) hands rx and tx over to the app runtime and gives it one worker thread, so
each service reads and writes its links on one thread. The router keeps Zenoh's defaults: with one
thread it lost the clock master's stop clock on its way to ``tandem up``'s session in 4 of 8 runs of the
toy stack (the master closes its session right after it; with the router on Zenoh's defaults, 8 of 8
arrived). Measured on the 2-core development VM (``tandem bench stack --duration 20``, legged, two runs
each, alternated, steal 0.1 %), as shipped: transport and runtime alone 1.44-1.60 -> 1.30-1.35 cores;
with the work, misses in 20 s 2,887-3,009 -> 1,757-2,844 (both cores stay full). With the router on one
thread too (and a busier host): 1.54-1.72 -> 1.29-1.42 cores, misses 4,294-4,536 -> 2,082-2,367.
``zenoh`` leaves Zenoh's defaults. A ``ZENOH_RUNTIME`` already in the environment is always kept (the
user's choice), for the router too.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["CHOICES", "ONE_THREAD", "ENV", "zenoh_runtime_env"]

ENV = "ZENOH_RUNTIME"
ONE_THREAD = "(rx: (handover: app), tx: (handover: app), app: (worker_threads: 1))"
CHOICES = ("one", "zenoh")


def zenoh_runtime_env(choice: str, environ: Mapping[str, str]) -> tuple[str | None, str]:
    """(the ``ZENOH_RUNTIME`` value to give the stack's processes or None to leave it as it is, what was done)."""
    if choice not in CHOICES:
        raise ValueError(f"zenoh threads: {choice!r} is not one of {', '.join(CHOICES)}")
    if ENV in environ:
        return None, f"{ENV} from the environment: {environ[ENV]}"
    if choice == "zenoh":
        return None, "Zenoh's default runtimes (rx 2 threads, tx 1, app 1, acc 1, net 1)"
    return ONE_THREAD, "one Zenoh thread per service for rx, tx and the API (the router: Zenoh's defaults)"
