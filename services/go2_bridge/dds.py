"""Cyclone DDS I/O for the Go2: raw rt/lowstate in, raw rt/lowcmd out, discovery facts.

Samples travel as raw XCDR1 payloads (``ddspy_write`` / ``ddspy_take``) encoded and decoded by
:mod:`.core.lowlevel` through layouts derived from the project's IDL types, so a malformed
sample is an exception we count, not a crash inside the binding. The topics are registered
with the IDL classes of :mod:`.core.unitree_idl`, so type names and type objects on the wire
are the robot's ``unitree_go::msg::dds_::LowCmd_`` / ``LowState_``.

The network interface and the domain are configuration (:class:`DdsConfig`); ``loopback``
confines DDS to 127.0.0.1 with unicast discovery (tests, the fake robot).
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from typing import Any

from cyclonedds._clayer import ddspy_take, ddspy_write
from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from services.common.dds import DdsConfig, cyclonedds_xml

from .core.unitree_idl import LowCmd_, LowState_

__all__ = ["DdsConfig", "cyclonedds_xml", "DdsLink", "LOWCMD_TOPIC", "LOWSTATE_TOPIC", "SPORTSTATE_TOPIC"]

LOWCMD_TOPIC = "rt/lowcmd"
LOWSTATE_TOPIC = "rt/lowstate"
SPORTSTATE_TOPIC = "rt/sportmodestate"


@dataclass
class DdsLink:
    """One participant with the Go2's low-level topics.

    ``role="bridge"``: reads rt/lowstate, writes rt/lowcmd (unless ``dry_run``: then no
    rt/lowcmd writer is ever created). ``role="robot"`` (the fake Go2): the reverse.
    """

    cfg: DdsConfig
    role: str = "bridge"
    dry_run: bool = False
    _own_writers: set = field(default_factory=set)

    def __post_init__(self) -> None:
        if self.role not in ("bridge", "robot"):
            raise ValueError(f"role must be 'bridge' or 'robot', got {self.role!r}")
        # cyclonedds' entity classes are generic in ways mypy cannot infer: held as Any
        self.domain: Any = Domain(self.cfg.domain_id, cyclonedds_xml(self.cfg))
        self.dp: Any = DomainParticipant(self.cfg.domain_id)
        self.t_cmd = Topic(self.dp, LOWCMD_TOPIC, LowCmd_)
        self.t_state = Topic(self.dp, LOWSTATE_TOPIC, LowState_)
        rqos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(32))
        wqos = Qos(Policy.Reliability.Reliable(duration(milliseconds=10)), Policy.History.KeepLast(1))
        in_topic, out_topic = (self.t_state, self.t_cmd) if self.role == "bridge" else (self.t_cmd, self.t_state)
        self.reader: Any = DataReader(self.dp, in_topic, qos=rqos)
        self.writer: Any = None
        if not (self.role == "bridge" and self.dry_run):
            self.writer = DataWriter(self.dp, out_topic, qos=wqos)
            self._own_writers.add(self.writer.get_guid())
        self._pubs = BuiltinDataReader(self.dp, BuiltinTopicDcpsPublication)
        self._alive = ReadCondition(self._pubs, InstanceState.Alive | ViewState.Any | SampleState.Any)
        self.written = 0

    def take_raw(self, n: int = 64) -> list[bytes]:
        """Every valid-data payload received since the last call (raw XCDR bytes)."""
        ret = ddspy_take(self.reader._ref, SampleState.Any | ViewState.Any | InstanceState.Any, n)
        if isinstance(ret, int):
            return []
        return [bytes(data) for data, info in ret if info.valid_data]

    def write_raw(self, payload: bytes) -> None:
        """Publish one payload. In dry run there is no writer and this is refused."""
        if self.writer is None:
            raise RuntimeError("dry run: this link has no rt/lowcmd writer")
        ret = ddspy_write(self.writer._ref, payload)
        if ret < 0:
            raise RuntimeError(f"dds write failed: {ret}")
        self.written += 1

    def writers_on(self, topic_name: str) -> list[uuid.UUID]:
        """Alive DataWriters on ``topic_name`` in the domain, other than this link's own."""
        out = []
        for s in self._pubs.read(N=512, condition=self._alive):
            if getattr(s, "topic_name", None) == topic_name and s.key not in self._own_writers:
                out.append(s.key)
        return out

    def close(self) -> None:
        for e in ("reader", "writer", "_pubs"):
            setattr(self, e, None)
        self.dp = None
        self.domain = None
