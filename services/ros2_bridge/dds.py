"""Cyclone DDS I/O for the ROS 2 bridge: one participant, ROS 2 topic names and QoS.

ROS 2 names a topic ``/x`` ``rt/x`` on DDS; the types are those of :mod:`.core.ros_types`
(``geometry_msgs::msg::dds_::Twist_``, ...). QoS, as ROS 2's profiles:

* every output but two: the ROS 2 default (reliable, keep last 10, volatile);
* ``/scan``: sensor data (best effort, keep last 5, volatile);
* ``/clock``: the clock profile (best effort, keep last 1);
* ``/tf_static``: tf2's static profile (reliable, transient local, keep last 1);
* inputs (``/cmd_vel``, ``/joy``, ``/goal_pose``): best effort, keep last 10, volatile, which
  matches reliable and best-effort publishers alike (a reliable reader would refuse a
  best-effort publisher); a lost operator sample is covered by the staleness rule.

Writes never block on a slow reader (keep-last histories). Input samples are taken as raw
CDR payloads and decoded by the node, so a malformed sample is an exception it counts, not a
crash inside the binding. ``loopback`` confines DDS to 127.0.0.1 with unicast discovery
(the tests); otherwise Cyclone's defaults (multicast discovery on its chosen interface, as a
ROS 2 machine does), or ``interface`` / ``peers``.
"""

from __future__ import annotations

from typing import Any

from cyclonedds._clayer import ddspy_take, ddspy_write
from cyclonedds.core import InstanceState, Policy, Qos, SampleState, ViewState
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from services.common.dds import DdsConfig, cyclonedds_xml

from .core import ros_types as R

__all__ = ["DdsConfig", "cyclonedds_xml", "RosLink", "OUT_TOPICS", "IN_TOPICS", "QOS"]

# ROS topic -> (DDS type, QoS profile name)
OUT_TOPICS: dict[str, tuple[type, str]] = {
    "/odom": (R.Odometry_, "default"),
    "/tf": (R.TFMessage_, "default"),
    "/tf_static": (R.TFMessage_, "static"),
    "/scan": (R.PointCloud2_, "sensor"),
    "/planner/path": (R.Path_, "default"),
    "/planner/status": (R.DiagnosticStatus_, "default"),
    "/obstacles": (R.MarkerArray_, "default"),
    "/clock": (R.Clock_, "clock"),
}
IN_TOPICS: dict[str, tuple[type, str]] = {
    "/cmd_vel": (R.Twist_, "input"),
    "/joy": (R.Joy_, "input"),
    "/goal_pose": (R.PoseStamped_, "input"),
}


# writers offer plain CDR (XCDR1), as ROS 2's middlewares write; readers accept XCDR1 and XCDR2
# (the decoder reads either, by the encapsulation header)
_WRITE_REPR = Policy.DataRepresentation(use_cdrv0_representation=True)
_READ_REPR = Policy.DataRepresentation(use_cdrv0_representation=True, use_xcdrv2_representation=True)


def _qos(profile: str) -> Qos:
    reliable = Policy.Reliability.Reliable(duration(milliseconds=100))
    volatile = Policy.Durability.Volatile
    if profile == "default":
        return Qos(reliable, Policy.History.KeepLast(10), volatile, _WRITE_REPR)
    if profile == "sensor":
        return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5), volatile, _WRITE_REPR)
    if profile == "clock":
        return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1), volatile, _WRITE_REPR)
    if profile == "static":
        return Qos(reliable, Policy.History.KeepLast(1), Policy.Durability.TransientLocal, _WRITE_REPR)
    if profile == "input":
        return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10), volatile, _READ_REPR)
    raise ValueError(f"unknown QoS profile {profile!r}")


QOS = {p: _qos(p) for p in ("default", "sensor", "clock", "static", "input")}


def dds_topic(ros_name: str) -> str:
    """``/cmd_vel`` -> ``rt/cmd_vel`` (ROS 2's DDS topic name)."""
    return "rt" + ros_name


class RosLink:
    """One DDS participant with ``writers`` (ROS name -> DataWriter) and ``readers`` (ROS name -> DataReader).

    ``outputs`` / ``inputs``: which of :data:`OUT_TOPICS` / :data:`IN_TOPICS` to create (a
    test's participant playing a ROS 2 node passes them the other way round).
    """

    def __init__(self, cfg: DdsConfig, outputs: dict[str, tuple[type, str]], inputs: dict[str, tuple[type, str]]):
        self.cfg = cfg
        # cyclonedds' entity classes are generic in ways mypy cannot infer: held as Any
        self.domain: Any = Domain(cfg.domain_id, cyclonedds_xml(cfg))
        self.dp: Any = DomainParticipant(cfg.domain_id)
        self.writers: dict[str, Any] = {}
        self.readers: dict[str, Any] = {}
        self.types: dict[str, type] = {}
        for name, (typ, prof) in outputs.items():
            self.writers[name] = DataWriter(self.dp, Topic(self.dp, dds_topic(name), typ), qos=QOS[prof])
            self.types[name] = typ
        for name, (typ, prof) in inputs.items():
            self.readers[name] = DataReader(self.dp, Topic(self.dp, dds_topic(name), typ), qos=QOS[prof])
            self.types[name] = typ
        self.written = {n: 0 for n in self.writers}

    def write(self, name: str, sample: Any) -> None:
        self.writers[name].write(sample)
        self.written[name] += 1

    def write_raw(self, name: str, payload: bytes) -> None:
        """Publish one CDR payload (encapsulation header first) of ``name``'s type."""
        ret = ddspy_write(self.writers[name]._ref, payload)
        if ret < 0:
            raise RuntimeError(f"dds write on {name} failed: {ret}")
        self.written[name] += 1

    def take_raw(self, name: str, n: int = 64) -> list[tuple[bytes, int]]:
        """Every valid-data sample received on ``name`` since the last call: (raw CDR with its
        encapsulation header, the writer's source timestamp [ns, wall clock])."""
        ret = ddspy_take(self.readers[name]._ref, SampleState.Any | ViewState.Any | InstanceState.Any, n)
        if isinstance(ret, int):
            return []
        return [(bytes(data), int(info.source_timestamp)) for data, info in ret if info.valid_data]

    def matched(self, name: str) -> int:
        """How many remote endpoints ``name``'s writer or reader is matched with."""
        e = self.writers.get(name) or self.readers[name]
        try:
            return len(e.get_matched_subscriptions() if name in self.writers else e.get_matched_publications())
        except Exception:
            return -1

    def close(self) -> None:
        self.writers.clear()
        self.readers.clear()
        self.dp = None
        self.domain = None
