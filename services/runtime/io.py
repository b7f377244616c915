"""Typed inputs and outputs of a node, with lockstep visibility.

Every message carries ``header.stamp_ns``: the stack time at which it becomes visible. In
lockstep a node released at tick k sees exactly the messages stamped at or before k's time
(logical execution time); later ones wait in the buffer. In real time everything received
is visible.

A decoded message is admitted by :class:`~.freshness.Admission` on the receiver's own clock
(stamps in the future, going backwards, replays are rejected and counted), and its age is
measured from the earlier of its stamp and its arrival: a sender's stamp never makes a
message fresher than its reception does.

An input declared with ``pull=True`` is not a callback: Zenoh keeps its samples in a ring of
``PULL_RING`` samples (far more than the input's own bound: the ring must hold whatever arrives
between two releases, a flood of malformed messages included, so that every one is read and
counted; it allocates only what it holds) and the node's thread takes
them just before each release (:meth:`InputBase.set_cut`), decoding and admitting them in
arrival order, as the callback would (in real time a latest value decodes only the newest sample
it can admit: the older ones are superseded unread, counted in ``superseded``). A release that
finds the ring full cannot know how many older samples it lost: it counts one bad message and an
``overflows`` in health (a lower bound, never silence). A queue also counts what its sender's
``seq`` says was lost. No Python runs
per message on Zenoh's thread (measured: about 125 us of CPU per message with a callback, 45-60
us pulled, for a 500 Hz stream). The
order the lockstep barrier needs holds (the sample is in the ring before the ``done`` behind it
is seen). In real time the arrival a pulled message is judged at is the release that takes it
(at most one period of the receiver after its real arrival): the future-stamp tolerance is
that much wider and an age from arrival that much shorter. The services use it for the 500 Hz
state streams, never for a command.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Generic, Protocol, TypeVar

import msgpack

import shared_msgs
from shared_msgs import DecodeError, Header
from shared_msgs.topics import Topic

from .freshness import Admission, ArrivalClock

__all__ = ["LatestInput", "QueueInput", "Publisher", "InputBase", "Stamped", "Put", "pack_batch", "unpack_batch"]

NEVER = -1.0


class Stamped(Protocol):
    """Every message: its header says when it becomes visible."""

    header: Header


M = TypeVar("M", bound=Stamped)
LOCKSTEP_LEAD_MS = 2000.0  # default lockstep bound on a stamp's lead (see .freshness)
PENDING_MAX = 1024  # messages held while the receiver does not know the stack time yet
PULL_RING = 65536  # samples a pulled input's Zenoh ring holds between two releases
COPY_HISTORY = 2048  # messages a rate-copied publisher keeps for its copies (4 s at 500 Hz)
OnBad = Callable[[str, str], None]  # (topic, why) of a rejected message
Put = Callable[[bytes], object]  # puts one encoded message on a Zenoh key


class InputBase(Generic[M]):
    """Common part: decoding, bad-message counting, the visibility cut."""

    def __init__(self, topic: Topic, on_bad: OnBad, admission: Admission | None = None) -> None:
        self.topic = topic
        self.cls: type[M] = topic.type
        self._on_bad = on_bad
        self._lock = threading.Lock()
        self.received = 0
        self.bad = 0
        self._cut_ns: int | None = None  # None: everything visible (real time)
        self._now_ns = 0
        self.admission = admission or Admission(ArrivalClock("lockstep"), LOCKSTEP_LEAD_MS)
        self._pending: deque[M] = deque()  # arrived before the receiver knew the stack time
        self._admit_lock = threading.Lock()  # admission in arrival order (receive thread, release)
        # called with (message, time.monotonic_ns()) for every admitted message, on the thread that admitted it
        self.on_arrival: Callable[[M, int], None] | None = None
        self.pull = False  # samples pulled from a Zenoh ring before each release (see the module docstring)
        self.ring = PULL_RING  # the Zenoh ring's size when pulled
        self.overflows = 0  # pulled: releases that found the ring full (older samples lost unread)
        self._channel: Any = None
        self.batched = False  # pulled from the master's rate copy: each sample is a batch (pack_batch)
        self.key_name = topic.name  # the key it reads, relative to tandem/<robot>/ (a rate copy's, if so)

    def bind_channel(self, sub: Any) -> None:
        """The Zenoh subscriber (a ring channel of ``self.ring`` samples) a pulled input takes its samples from."""
        self._channel = sub

    def _check_ring(self, n: int) -> None:
        """``n`` samples were waiting: a full ring may have dropped older ones, unread and uncounted."""
        if n >= self.ring:
            self.overflows += 1
            self._reject(f"ring overflow: {n} samples waiting, older ones were dropped unread (ring {self.ring})")

    def _payloads(self, smp: Any) -> list[bytes]:
        """The encoded messages a sample carries: itself, or a batch of them (a rate copy)."""
        data: bytes = smp.payload.to_bytes()
        if not self.batched:
            return [data]
        try:
            return unpack_batch(data)
        except DecodeError as exc:
            self.bad += 1
            self._on_bad(self.topic.name, str(exc))
            return []

    def pull_now(self) -> int:
        """Take every sample waiting in the ring, in arrival order (the node's thread); how many."""
        ch = self._channel
        if ch is None:
            return 0
        n = 0
        while (smp := ch.try_recv()) is not None:
            for payload in self._payloads(smp):
                self.on_payload(payload)
            n += 1
        self._check_ring(n)
        return n

    def on_payload(self, payload: bytes) -> bool:
        """Subscriber callback (Zenoh's receive thread): decode, admit on arrival, buffer; True if kept."""
        msg = self._decode(payload)
        if msg is None:
            return False
        with self._admit_lock:
            arrival = self.admission.clock.now()
            if arrival is None:  # real time before the first tick: judged at the first release
                if len(self._pending) >= PENDING_MAX:
                    self._pending.popleft()
                    self._reject(f"dropped: more than {PENDING_MAX} messages arrived before the first tick")
                self._pending.append(msg)
                return True
            self._admit_pending(arrival)
            return self._admit(msg, arrival)

    def _admit_pending(self, arrival_ns: int) -> None:
        """Admit what arrived before the stack time was known, as if it arrived at ``arrival_ns``."""
        while self._pending:
            self._admit(self._pending.popleft(), arrival_ns)

    def _admit(self, msg: M, arrival_ns: int) -> bool:
        h = msg.header
        rej = self.admission.admit(h.source, h.stamp_ns, h.seq, arrival_ns)
        if rej is not None:
            self._reject(rej.why)
            return False
        self._store(msg, None if self.admission.lockstep else arrival_ns)
        if self.on_arrival is not None:
            self.on_arrival(msg, time.monotonic_ns())
        return True

    def _reject(self, why: str) -> None:
        self.bad += 1
        self._on_bad(self.topic.name, why)

    def _store(self, msg: M, arrival_ns: int | None) -> None:
        """Buffer an admitted message with its arrival time (None: lockstep, its visibility)."""
        raise NotImplementedError

    def _age_from(self, msg: M, arrival_ns: int | None) -> float:
        """Age [ms] at this release of a message that arrived at ``arrival_ns``."""
        t = self.admission.effective_ns(msg.header.stamp_ns, arrival_ns)
        return max(0.0, (self._now_ns - t) / 1e6)

    def age_ms(self) -> float:
        """Age of the newest message handed out at this release [ms]; -1 if none."""
        raise NotImplementedError

    def _decode(self, payload: bytes) -> M | None:
        try:
            msg: M = shared_msgs.decode(payload, self.cls)
        except DecodeError as exc:
            self.bad += 1
            self._on_bad(self.topic.name, str(exc))
            return None
        self.received += 1
        return msg

    def set_cut(self, cut_ns: int | None, now_ns: int) -> None:
        """Called by the runtime before each release: what is visible, and the stack time."""
        self._cut_ns = cut_ns
        self._now_ns = now_ns
        if self._channel is not None:  # arrived since the last release: judged at the latest known time
            self.pull_now()
        self.admission.clock.on_tick(now_ns)
        if self._pending:
            with self._admit_lock:
                arrival = self.admission.clock.now()
                self._admit_pending(now_ns if arrival is None else arrival)

    def _visible(self, stamp: int) -> bool:
        return self._cut_ns is None or stamp <= self._cut_ns


class LatestInput(InputBase[M]):
    """Latest value (a ring of size one as seen by the core), with lockstep visibility."""

    def __init__(
        self,
        topic: Topic,
        on_bad: OnBad,
        max_age_ms: float | None = None,
        depth: int = 64,
        admission: Admission | None = None,
        pull: bool = False,
    ) -> None:
        super().__init__(topic, on_bad, admission)
        self.max_age_ms = max_age_ms
        self._buf: deque[tuple[M, int | None]] = deque(maxlen=depth)
        self.superseded = 0  # pulled, real time: samples older than the newest admitted one, never decoded
        self.pull = pull

    def _store(self, msg: M, arrival_ns: int | None) -> None:
        with self._lock:
            self._buf.append((msg, arrival_ns))

    def pull_now(self) -> int:
        """Take the waiting samples. In lockstep every one (the cut decides what is visible); in real
        time only the newest that is admitted is decoded, from the newest back: the older ones are
        superseded unread (counted in ``superseded``), as a latest value supersedes them anyway."""
        if self._channel is None:
            return 0
        if self.admission.lockstep:
            return super().pull_now()
        samples = []
        while (smp := self._channel.try_recv()) is not None:
            samples.append(smp)
        self._check_ring(len(samples))
        waiting = [p for smp in samples for p in self._payloads(smp)]
        for i in range(len(waiting) - 1, -1, -1):
            if self.on_payload(waiting[i]):
                self.superseded += i
                break
        return len(samples)

    def _newest(self) -> tuple[M, int | None] | None:
        with self._lock:
            for entry in reversed(self._buf):
                if self._visible(entry[0].header.stamp_ns):
                    return entry
        return None

    def get(self) -> M | None:
        """The newest message visible at this release, or None."""
        e = self._newest()
        return None if e is None else e[0]

    def age_ms(self) -> float:
        """Age of :meth:`get` at this release [ms], from the earlier of its stamp and its arrival; -1 if none."""
        e = self._newest()
        if e is None:
            return NEVER
        return self._age_from(*e)

    def fresh(self) -> bool:
        """A message is visible and not older than ``max_age_ms``."""
        a = self.age_ms()
        return a >= 0 and (self.max_age_ms is None or a <= self.max_age_ms)


class QueueInput(InputBase[M]):
    """Every message, in order, handed out once when it becomes visible."""

    def __init__(
        self,
        topic: Topic,
        on_bad: OnBad,
        maxlen: int = 10000,
        admission: Admission | None = None,
        pull: bool = False,
    ) -> None:
        super().__init__(topic, on_bad, admission)
        self._q: deque[tuple[M, int | None]] = deque()
        self.maxlen = maxlen
        self.dropped = 0
        self._last: tuple[M, int | None] | None = None
        self.pull = pull
        self._seq: dict[str, int] = {}  # pulled: the newest seq per source, to count what the ring dropped

    def _store(self, msg: M, arrival_ns: int | None) -> None:
        if self.pull:  # the ring drops its oldest when full: the gap in the sender's seq says how many
            h = msg.header
            last = self._seq.get(h.source)
            if last is not None and h.seq > last + 1:
                self.dropped += h.seq - last - 1
            self._seq[h.source] = h.seq
        with self._lock:
            if len(self._q) >= self.maxlen:
                self._q.popleft()
                self.dropped += 1
            self._q.append((msg, arrival_ns))

    def drain(self) -> list[M]:
        """Messages visible at this release that were not handed out yet, oldest first."""
        out: list[tuple[M, int | None]] = []
        with self._lock:
            keep: deque[tuple[M, int | None]] = deque()
            while self._q:
                e = self._q.popleft()
                (out if self._visible(e[0].header.stamp_ns) else keep).append(e)
            self._q = keep
        out.sort(key=lambda e: (e[0].header.stamp_ns, e[0].header.seq))
        if out:
            self._last = out[-1]
        return [e[0] for e in out]

    def age_ms(self) -> float:
        """Age of the newest message handed out [ms], from the earlier of its stamp and its arrival."""
        if self._last is None:
            return NEVER
        return self._age_from(*self._last)


def pack_batch(payloads: list[bytes]) -> bytes:
    """Several encoded messages as one sample: the clock master's rate copies (a msgpack array of
    the messages' bytes, in order)."""
    packed: bytes = msgpack.packb(payloads, use_bin_type=True)
    return packed


def unpack_batch(data: bytes) -> list[bytes]:
    """The messages of a :func:`pack_batch` sample; :class:`DecodeError` if it is not one."""
    try:
        items = msgpack.unpackb(data, raw=False, use_list=True)
    except (ValueError, TypeError, msgpack.UnpackException) as exc:
        raise DecodeError(f"not a batch of messages: {type(exc).__name__}: {exc}") from None
    if type(items) is not list or not items or not all(type(x) is bytes for x in items):
        raise DecodeError("not a batch of messages: expected a non-empty list of encoded messages")
    return items


class Publisher(Generic[M]):
    """Encodes, stamps and puts messages of one topic."""

    def __init__(
        self, topic: Topic, zpub: Any, source: str, stamp: Callable[[], int], rate_copies: bool = False
    ) -> None:
        self.topic = topic
        self._zpub = zpub
        self._source = source
        self._stamp = stamp
        self.seq = 0
        self.last_payload: bytes | None = None
        self.rate_copies = rate_copies  # clock master: also put at each follower rate's release ticks
        self.copy_always_hz: tuple[float, ...] = ()  # ... at these rates even if no follower asks
        # rate_copies: (stamp, payload) of the messages put lately, for the copies (a 1 Hz rate's
        # release owes the 500 messages of the second before it)
        self.history: deque[tuple[int, bytes]] = deque(maxlen=COPY_HISTORY)

    def bind(self, zpub: Any) -> None:
        """The Zenoh publisher to put on (the runtime declares it when the node runs)."""
        self._zpub = zpub

    def put(self, msg: M) -> bytes:
        """Fill the header (stamp = when it becomes visible, seq, source), encode, put.

        Raises ``shared_msgs.EncodeError`` (and publishes nothing) for an invalid message.
        """
        if not isinstance(msg, self.topic.type):
            raise TypeError(f"{self.topic.name} carries {self.topic.type.__name__}, not {type(msg).__name__}")
        msg.header = Header(stamp_ns=self._stamp(), seq=self.seq, source=self._source)
        payload = shared_msgs.encode(msg)
        self._zpub.put(payload)
        self.seq += 1
        self.last_payload = payload
        if self.rate_copies:
            self.history.append((msg.header.stamp_ns, payload))
        return payload
