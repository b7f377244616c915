"""Typed inputs and outputs of a node, with lockstep visibility.

Every message carries ``header.stamp_ns``: the stack time at which it becomes visible. In
lockstep a node released at tick k sees exactly the messages stamped at or before k's time
(logical execution time); later ones wait in the buffer. In real time everything received
is visible.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from typing import Any, Generic, Protocol, TypeVar

import shared_msgs
from shared_msgs import DecodeError, Header
from shared_msgs.topics import Topic

__all__ = ["LatestInput", "QueueInput", "Publisher", "InputBase", "Stamped", "Put"]

NEVER = -1.0


class Stamped(Protocol):
    """Every message: its header says when it becomes visible."""

    header: Header


M = TypeVar("M", bound=Stamped)
OnBad = Callable[[str, str], None]  # (topic, why) of a rejected message
Put = Callable[[bytes], object]  # puts one encoded message on a Zenoh key


class InputBase(Generic[M]):
    """Common part: decoding, bad-message counting, the visibility cut."""

    def __init__(self, topic: Topic, on_bad: OnBad) -> None:
        self.topic = topic
        self.cls: type[M] = topic.type
        self._on_bad = on_bad
        self._lock = threading.Lock()
        self.received = 0
        self.bad = 0
        self._cut_ns: int | None = None  # None: everything visible (real time)
        self._now_ns = 0

    def on_payload(self, payload: bytes) -> None:
        """Subscriber callback (Zenoh's receive thread): decode and buffer."""
        raise NotImplementedError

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

    def _visible(self, stamp: int) -> bool:
        return self._cut_ns is None or stamp <= self._cut_ns


class LatestInput(InputBase[M]):
    """Latest value (a ring of size one as seen by the core), with lockstep visibility."""

    def __init__(self, topic: Topic, on_bad: OnBad, max_age_ms: float | None = None, depth: int = 64) -> None:
        super().__init__(topic, on_bad)
        self.max_age_ms = max_age_ms
        self._buf: deque[M] = deque(maxlen=depth)

    def on_payload(self, payload: bytes) -> None:
        msg = self._decode(payload)
        if msg is not None:
            with self._lock:
                self._buf.append(msg)

    def get(self) -> M | None:
        """The newest message visible at this release, or None."""
        with self._lock:
            for msg in reversed(self._buf):
                if self._visible(msg.header.stamp_ns):
                    return msg
        return None

    def age_ms(self) -> float:
        """Age of :meth:`get` at this release [ms]; -1 if nothing was received."""
        m = self.get()
        if m is None:
            return NEVER
        return max(0.0, (self._now_ns - m.header.stamp_ns) / 1e6)

    def fresh(self) -> bool:
        """A message is visible and not older than ``max_age_ms``."""
        a = self.age_ms()
        return a >= 0 and (self.max_age_ms is None or a <= self.max_age_ms)


class QueueInput(InputBase[M]):
    """Every message, in order, handed out once when it becomes visible."""

    def __init__(self, topic: Topic, on_bad: OnBad, maxlen: int = 10000) -> None:
        super().__init__(topic, on_bad)
        self._q: deque[M] = deque()
        self.maxlen = maxlen
        self.dropped = 0
        self._last: M | None = None

    def on_payload(self, payload: bytes) -> None:
        msg = self._decode(payload)
        if msg is not None:
            with self._lock:
                if len(self._q) >= self.maxlen:
                    self._q.popleft()
                    self.dropped += 1
                self._q.append(msg)

    def drain(self) -> list[M]:
        """Messages visible at this release that were not handed out yet, oldest first."""
        out: list[M] = []
        with self._lock:
            keep: deque[M] = deque()
            while self._q:
                m = self._q.popleft()
                (out if self._visible(m.header.stamp_ns) else keep).append(m)
            self._q = keep
        out.sort(key=lambda m: (m.header.stamp_ns, m.header.seq))
        if out:
            self._last = out[-1]
        return out

    def age_ms(self) -> float:
        if self._last is None:
            return NEVER
        return max(0.0, (self._now_ns - self._last.header.stamp_ns) / 1e6)


class Publisher(Generic[M]):
    """Encodes, stamps and puts messages of one topic."""

    def __init__(self, topic: Topic, zpub: Any, source: str, stamp: Callable[[], int]) -> None:
        self.topic = topic
        self._zpub = zpub
        self._source = source
        self._stamp = stamp
        self.seq = 0
        self.last_payload: bytes | None = None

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
        return payload
