# cyclonedds types its IDL members in its own type language (t.sequence, t.array), which mypy
# reads as those classes, not as the lists they hold: the checks below cannot apply to them.
# mypy: disable-error-code="arg-type, attr-defined, assignment, call-overload, var-annotated"
# mypy: disable-error-code="index, misc, str-unpack, comparison-overlap"
"""A ROS 2 node's side of DDS for the tests, written independently of the bridge's types.

The DDS types are generated here from ``rosbags``' typestore (ROS 2's own ``.msg``
definitions): for ``pkg/msg/Name`` a Cyclone DDS final struct named ``pkg::msg::dds_::Name_``
with rosbags' fields, in rosbags' order, as rosbags types them. Nothing of
``services.ros2_bridge`` is imported.
"""

from __future__ import annotations

import types
from dataclasses import dataclass, field
from typing import Any

import cyclonedds.idl.types as t
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

TS = get_typestore(Stores.ROS2_HUMBLE)
_BASE = {
    "bool": bool,
    "byte": t.byte,
    "char": t.uint8,
    "int8": t.int8,
    "uint8": t.uint8,
    "int16": t.int16,
    "uint16": t.uint16,
    "int32": t.int32,
    "uint32": t.uint32,
    "int64": t.int64,
    "uint64": t.uint64,
    "float32": t.float32,
    "float64": t.float64,
    "string": str,
}
_ZERO = {"bool": False, "string": "", "float32": 0.0, "float64": 0.0}
_CACHE: dict[str, type] = {}


def ros_type(name: str) -> type:
    """The Cyclone DDS class of ROS 2 message ``name`` (``geometry_msgs/msg/Twist``)."""
    if name in _CACHE:
        return _CACHE[name]
    _, fields = TS.fielddefs[name]
    ann: dict[str, Any] = {}
    ns: dict[str, Any] = {}
    for fname, (kind, desc) in fields:
        if kind == Nodetype.NAME:
            sub = ros_type(desc)
            ann[fname] = sub
            ns[fname] = field(default_factory=sub)
        elif kind == Nodetype.BASE:
            ann[fname] = _BASE[desc[0]]
            ns[fname] = _ZERO.get(desc[0], 0)
        else:
            (ek, ed), n = desc
            et = ros_type(ed) if ek == Nodetype.NAME else _BASE[ed[0]]
            if kind == Nodetype.ARRAY:
                ann[fname] = t.array[et, n]
                if ek == Nodetype.NAME:
                    ns[fname] = field(default_factory=lambda et=et, n=n: [et() for _ in range(n)])
                else:
                    zero = _ZERO.get(ed[0], 0)
                    ns[fname] = field(default_factory=lambda z=zero, n=n: [z] * n)
            else:
                ann[fname] = t.sequence[et]
                ns[fname] = field(default_factory=list)
    pkg, _, short = name.split("/")

    def body(d: dict[str, Any]) -> None:
        d["__annotations__"] = ann
        d.update(ns)

    cls = types.new_class(short + "_", (IdlStruct,), {"typename": f"{pkg}.msg.dds_.{short}_"}, body)
    cls = final(dataclass(cls))
    _CACHE[name] = cls
    return cls


def loopback_xml() -> str:
    return (
        '<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>'
        "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
        '<MaxAutoParticipantIndex>60</MaxAutoParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers>'
        "</Discovery></Domain></CycloneDDS>"
    )


RELIABLE = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(10))
BEST_EFFORT = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10))


class RosPeer:
    """A participant on ``domain_id`` (loopback) with ROS 2 publishers and subscriptions by ROS name."""

    def __init__(self, domain_id: int) -> None:
        self.domain = Domain(domain_id, loopback_xml())
        self.dp = DomainParticipant(domain_id)
        self.pubs: dict[str, Any] = {}
        self.subs: dict[str, Any] = {}

    def publisher(self, topic: str, msg: str, qos: Qos = RELIABLE) -> Any:
        self.pubs[topic] = DataWriter(self.dp, Topic(self.dp, "rt" + topic, ros_type(msg)), qos=qos)
        return self.pubs[topic]

    def subscription(self, topic: str, msg: str, qos: Qos = RELIABLE) -> Any:
        self.subs[topic] = DataReader(self.dp, Topic(self.dp, "rt" + topic, ros_type(msg)), qos=qos)
        return self.subs[topic]
