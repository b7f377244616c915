"""A node's Zenoh session: direct subscribers, publishers, the liveliness token, a clean close.

Every subscriber of the runtime is *direct*: its callback runs on Zenoh's receive thread, in
arrival order. zenoh-python's default ("indirect") callbacks run each subscriber on its own
Python thread, which loses the order between subscribers; the lockstep barrier needs it (a
service's data are buffered before its ``lockstep/done`` is seen, because both come down one
FIFO path from that service through the router). The joins and the liveliness watch are
direct too: a join needs no order, and a vanished token is seen after the ``done``s that
arrived before it; a direct callback costs no thread either. A callback only decodes and
records (under a short lock, never held while waiting); it never calls back into Zenoh.

Congestion control is BLOCK in lockstep (every message must arrive: the run is a function of
all of them) and DROP on the wall clock, where a subscriber that cannot keep up (a starved
recorder, a workstation on Wi-Fi) must not stall the router and with it the 500 Hz loops: a
dropped latest value is replaced 2 ms later, a blocked control loop is not. The one exception is
the end of a run: the stop clock is not replaced by a later one, so the clock master sends it on
a BLOCK publisher in every clock mode (:meth:`StackSession.final_put_for`).

The data publishers are not *express* (``EXPRESS``): Zenoh may put the messages a node sends
back to back (the bridge's four states of a tick, a service's output and its ``done``) into one
batch on the link, in their order, instead of one write and one wake-up of the router and of
every receiver per message. Measured on the 2-core development VM, ``tandem bench stack
--kinematic`` (20 s, one run each, same session): 1.55 -> 1.28 cores with the work, 1.02 -> 0.87
cores for transport and runtime alone (router 0.17 -> 0.11); a lockstep kinematic run of 15 s of
stack time 38 -> 28 s of wall time with the same outcome; one-way latency of a 600-byte message
at 500 Hz +50 us median (0.37 -> 0.42 ms). The stop clock and health stay express.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import zenoh

import shared_msgs

from .config import RuntimeConfig, zenoh_config
from .gilstate import keep_thread_state
from .health import HealthCounters
from .io import Put

__all__ = ["StackSession", "direct", "congestion", "decoding", "EXPRESS"]

EXPRESS = False  # the data publishers' Zenoh express flag (see the module docstring)

M = TypeVar("M")


def direct(fn: Callable[[zenoh.Sample], None]) -> zenoh.handlers.Callback[zenoh.Sample]:
    """``fn`` as a callback run on Zenoh's receive thread, in arrival order; the thread keeps its
    Python state between callbacks (:mod:`.gilstate`)."""

    def run(smp: zenoh.Sample) -> None:
        keep_thread_state()
        fn(smp)

    cb: zenoh.handlers.Callback[zenoh.Sample] = zenoh.handlers.Callback(run, indirect=False)
    return cb


def congestion(clock: str) -> zenoh.CongestionControl:
    """BLOCK in lockstep, DROP otherwise (see the module docstring)."""
    return zenoh.CongestionControl.BLOCK if clock == "lockstep" else zenoh.CongestionControl.DROP


def decoding(
    cls: type[M], topic: str, handle: Callable[[M], None], counters: HealthCounters
) -> Callable[[bytes], None]:
    """A payload callback: decode as ``cls`` and hand on; a bad payload is counted on ``topic``."""

    def on_payload(payload: bytes) -> None:
        try:
            msg = shared_msgs.decode(payload, cls)
        except shared_msgs.DecodeError as exc:
            counters.count_bad(topic, str(exc))
            return
        handle(msg)

    return on_payload


class StackSession:
    """The node's Zenoh session and everything it declared on it."""

    def __init__(self, rt: RuntimeConfig, counters: HealthCounters) -> None:
        self.rt = rt
        self.zenoh = zenoh.open(zenoh_config(rt))
        self._counters = counters
        self._subs: list[Any] = []
        self._token: zenoh.LivelinessToken | None = None

    def subscribe(self, key: str, on_payload: Callable[[bytes], object]) -> None:
        """A direct subscriber handing each payload's bytes to ``on_payload``."""

        def on_sample(smp: zenoh.Sample) -> None:
            on_payload(smp.payload.to_bytes())

        self._subs.append(self.zenoh.declare_subscriber(key, direct(on_sample)))

    def subscribe_pull(self, key: str, capacity: int) -> zenoh.Subscriber[Any]:
        """A subscriber keeping the newest ``capacity`` samples in a ring, taken with ``try_recv``
        on the node's own thread (no Python per message on Zenoh's thread; :mod:`.io`)."""
        sub: zenoh.Subscriber[Any] = self.zenoh.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))
        self._subs.append(sub)
        return sub

    def publisher(self, key: str) -> zenoh.Publisher:
        """A publisher with the clock mode's congestion control (see the module docstring)."""
        return self.zenoh.declare_publisher(key, congestion_control=congestion(self.rt.clock), express=EXPRESS)

    def put_for(self, key: str) -> Put:
        """The ``put`` of a new :meth:`publisher` on ``key``."""
        return self.publisher(key).put

    def final_put_for(self, key: str) -> Put:
        """The ``put`` of a BLOCK publisher on ``key`` in every clock mode: for a message that nothing
        later replaces (the stop clock), which a DROP publisher could lose to a full queue under load."""
        pub = self.zenoh.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK, express=True)
        return pub.put

    def health_publisher(self, key: str) -> zenoh.Publisher:
        """The health publisher, with Zenoh's default congestion control (DROP) in every clock mode."""
        return self.zenoh.declare_publisher(key, express=True)

    def declare_token(self, key: str) -> None:
        self._token = self.zenoh.liveliness().declare_token(key)

    def watch_liveliness(self, key: str, on_change: Callable[[str, bool], None]) -> None:
        """``on_change(service, alive)`` for every token under ``key`` (the present ones first)."""

        def on_sample(smp: zenoh.Sample) -> None:
            on_change(str(smp.key_expr).rsplit("/", 1)[-1], smp.kind != zenoh.SampleKind.DELETE)

        self._subs.append(self.zenoh.liveliness().declare_subscriber(key, direct(on_sample), history=True))

    def close(self) -> None:
        """Undeclare the subscribers and the token, close the session; a failure is logged and counted."""
        for sub in self._subs:
            try:
                sub.undeclare()
            except zenoh.ZError as exc:
                self._counters.count_error("undeclaring a subscriber failed", exc)
        if self._token is not None:
            try:
                self._token.undeclare()  # type: ignore[no-untyped-call]
            except zenoh.ZError as exc:
                self._counters.count_error("undeclaring the liveliness token failed", exc)
        self.zenoh.close()  # type: ignore[no-untyped-call]
