# cyclonedds types its IDL members in its own type language (t.sequence, t.array), which mypy
# reads as those classes, not as the lists they hold: the checks below cannot apply to them.
# mypy: disable-error-code="arg-type, attr-defined, assignment, call-overload, var-annotated"
# mypy: disable-error-code="index, misc, str-unpack, comparison-overlap"
"""Our ROS 2 DDS types against ROS 2's own definitions: byte-equal CDR payloads.

Every sample is serialised twice: by cyclonedds with the classes of
services/ros2_bridge/core/ros_types.py, and by ``rosbags`` (its typestore is built from ROS 2's
``.msg`` files, Humble and Jazzy; code we did not write). The rosbags message is built by
walking *rosbags'* field list and reading each field by name from our sample, so a field
missing, renamed, reordered or of another width shows as a difference in the bytes. The
payloads must be equal byte for byte, after an encapsulation header that both write as CDR
little endian (00 01 00 00); rosbags must decode our bytes and we must decode rosbags'.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

from services.ros2_bridge.core import ros_types as R
from services.ros2_bridge.core.convert import (
    cloud_payload,
    lidar_to_cloud,
    obstacles_to_markers,
    odometry_tf,
    odometry_to_ros,
    path_to_ros,
    status_to_ros,
)
from shared_msgs import Header, LidarScan, Obstacles, Odometry, PlannerStatus

STORES = (Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY)
NP = {
    "bool": np.bool_,
    "int8": np.int8,
    "uint8": np.uint8,
    "byte": np.uint8,
    "char": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def _to_rosbags(ts, typename: str, obj):
    """Our sample -> rosbags' message of ``typename``, field by field in rosbags' order."""
    cls = ts.types[typename]
    _, fields = ts.fielddefs[typename]
    kw = {}
    for name, (kind, desc) in fields:
        v = getattr(obj, name)  # AttributeError: our type lacks ROS's field
        kw[name] = _value(ts, kind, desc, v)
    return cls(**kw)


def _value(ts, kind, desc, v):
    if kind == Nodetype.NAME:
        return _to_rosbags(ts, desc, v)
    if kind == Nodetype.BASE:
        base = desc[0]
        if base == "string":
            assert isinstance(v, str)
            return v
        if base == "bool":
            return bool(v)
        if base in ("float32", "float64"):
            return float(v)
        return int(v)
    # ARRAY / SEQUENCE: ((kind, desc), length)
    (ekind, edesc), _n = desc
    if ekind == Nodetype.BASE and edesc[0] != "string":
        seq = list(v) if not isinstance(v, (bytes, bytearray)) else list(v)
        return np.array(seq, dtype=NP[edesc[0]])
    return [_value(ts, ekind, edesc, e) for e in v]


def _samples():
    hdr = Header(stamp_ns=12_345_678_901, seq=3, source="perception")
    odo = Odometry(
        header=hdr,
        x=1.25,
        y=-0.5,
        yaw=0.7,
        covariance=np.array([[1e-4, 1e-6, 0], [1e-6, 2e-4, 0], [0, 0, 3e-4]]),
        valid_ns=12_300_000_000,
    )
    prev = Odometry(
        header=Header(stamp_ns=12_245_678_901),
        x=1.21,
        y=-0.52,
        yaw=0.69,
        covariance=np.eye(3) * 1e-4,
        valid_ns=12_200_000_000,
    )
    rng = np.random.default_rng(4)
    scan = LidarScan(
        header=hdr,
        points=rng.normal(size=(37, 3)).astype("<f4"),
        time_offsets=np.linspace(0, 0.099, 37).astype("<f4"),
        intensity=rng.uniform(0, 1, 37).astype("<f4"),
        sensor_in_base=np.array([0.28, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0]),
    )
    st = PlannerStatus(
        header=hdr,
        theta_hat=np.array([4.0, 1.0, 0.5, 0.05]),
        u_h_pred=np.array([0.1, 0.0]),
        u_h_meas=np.array([0.2, -0.1]),
        u_r=np.array([0.3, 0.1]),
        u=np.array([0.25, 0.05]),
        predicted_path=np.array([[0.0, 0.0, 0.0], [0.1, 0.01, 0.05], [0.2, 0.03, 0.1]]),
        mode="shared",
        solver_status="Solve_Succeeded",
    )
    ob = Obstacles(
        header=hdr,
        centres=np.array([[1.9, 0.9], [2.6, 2.2]]),
        radii=np.array([0.125, 0.2]),
        ids=np.array([4, 9]),
        confidence=np.array([1.0, 0.5]),
        walls=np.array([[0.0, 0.0, 5.0, 0.0]]),
    )
    joy = R.Joy_(
        header=R.Header_(stamp=R.Time_(sec=7, nanosec=5), frame_id="joy"),
        axes=[0.0, 0.5, -0.25, 1.0, -1.0, 0.125],
        buttons=[0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1],
    )
    return {
        "geometry_msgs/msg/Twist": R.Twist_(
            linear=R.Vector3_(x=0.3, y=-0.0, z=1e-300), angular=R.Vector3_(x=math.pi, y=-2.5, z=0.8)
        ),
        "nav_msgs/msg/Odometry": odometry_to_ros(odo, prev),
        "geometry_msgs/msg/PoseStamped": R.PoseStamped_(
            header=R.Header_(stamp=R.Time_(sec=1_700_000_000, nanosec=999_999_999), frame_id="odom"),
            pose=R.Pose_(
                position=R.Point_(x=3.0, y=1.5, z=0.0), orientation=R.Quaternion_(x=0.0, y=0.0, z=0.38268, w=0.92388)
            ),
        ),
        "sensor_msgs/msg/Joy": joy,
        "sensor_msgs/msg/PointCloud2": lidar_to_cloud(scan),
        "tf2_msgs/msg/TFMessage": odometry_tf(odo),
        "nav_msgs/msg/Path": path_to_ros(st),
        # beyond the seven: the bridge's other outputs
        "diagnostic_msgs/msg/DiagnosticStatus": status_to_ros(st, "go2", "low_fitness"),
        "visualization_msgs/msg/MarkerArray": obstacles_to_markers(ob),
        "rosgraph_msgs/msg/Clock": R.Clock_(clock=R.Time_(sec=12, nanosec=345_678_901)),
        "tf2_msgs/msg/TFMessage#empty": R.TFMessage_(transforms=[]),
        "nav_msgs/msg/Path#empty": R.Path_(header=R.Header_(frame_id="o"), poses=[]),
    }


SAMPLES = _samples()


@pytest.mark.parametrize("store", STORES, ids=lambda s: s.value)
@pytest.mark.parametrize("key", list(SAMPLES))
def test_payload_bytes_equal_rosbags(store, key):
    ts = get_typestore(store)
    typename = key.split("#")[0]
    ours = SAMPLES[key]
    assert R.ROS_NAMES[type(ours)] == typename
    # ROS 2's DDS type name for pkg/msg/Name
    pkg, _, name = typename.split("/")
    assert type(ours).__idl__.idl_transformed_typename == f"{pkg}::msg::dds_::{name}_"
    mine = ours.serialize()
    theirs = ts.serialize_cdr(_to_rosbags(ts, typename, ours), typename)
    assert mine[:4] == b"\x00\x01\x00\x00" and theirs[:4] == b"\x00\x01\x00\x00"  # CDR_LE
    assert len(mine) > 4
    diff = [i for i, (a, b) in enumerate(zip(mine[4:], theirs[4:], strict=False)) if a != b]
    assert mine[4:] == bytes(theirs[4:]), (
        f"{typename}: {len(mine) - 4} vs {len(theirs) - 4} bytes; first difference at byte {diff[:1]}"
    )
    # each side reads the other's bytes
    back = ts.deserialize_cdr(mine, typename)
    assert ts.serialize_cdr(back, typename) == theirs
    # (our decoder gives uint8 sequences as lists where the sample may hold bytes: compare decoded)
    assert type(ours).deserialize(bytes(theirs)) == type(ours).deserialize(mine)


@pytest.mark.parametrize("n", [0, 1, 37, 20_000])
def test_cloud_fast_path_is_the_same_payload(n):
    """The bridge writes /scan through cloud_payload (the data spliced in as bytes): the same bytes
    as cyclonedds' own serialiser and as rosbags'."""
    rng = np.random.default_rng(n)
    scan = LidarScan(
        header=Header(stamp_ns=n), points=rng.normal(size=(n, 3)).astype("<f4"), intensity=np.ones(n, "<f4")
    )
    c = lidar_to_cloud(scan)
    fast = cloud_payload(c)
    assert fast == c.serialize()
    ts = get_typestore(Stores.ROS2_JAZZY)
    name = "sensor_msgs/msg/PointCloud2"
    assert fast == bytes(ts.serialize_cdr(_to_rosbags(ts, name, c), name))


def test_values_survive_as_ros_reads_them():
    """Not only bytes: rosbags reads the values we meant (a check that does not rely on our own decoder)."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    odo = ts.deserialize_cdr(SAMPLES["nav_msgs/msg/Odometry"].serialize(), "nav_msgs/msg/Odometry")
    assert odo.header.frame_id == "odom" and odo.child_frame_id == "base_link"
    assert (odo.header.stamp.sec, odo.header.stamp.nanosec) == (12, 300_000_000)
    assert (odo.pose.pose.position.x, odo.pose.pose.position.y) == (1.25, -0.5)
    q = odo.pose.pose.orientation
    assert math.isclose(2 * math.atan2(q.z, q.w), 0.7, abs_tol=1e-12)
    assert odo.pose.covariance[0] == 1e-4 and odo.pose.covariance[35] == 3e-4 and odo.pose.covariance[1] == 1e-6
    # forward speed over the 0.1 s between the two poses: |(0.04, 0.02)| along yaw ~0.695
    assert 0.3 < odo.twist.twist.linear.x < 0.6 and math.isclose(odo.twist.twist.angular.z, 0.1, rel_tol=1e-9)
    pc = ts.deserialize_cdr(SAMPLES["sensor_msgs/msg/PointCloud2"].serialize(), "sensor_msgs/msg/PointCloud2")
    assert [f.name for f in pc.fields] == ["x", "y", "z", "intensity", "t"] and pc.width == 37
    xyz = pc.data.reshape(37, pc.point_step)[:, :12].copy().view("<f4")
    rng = np.random.default_rng(4)
    assert np.array_equal(xyz, rng.normal(size=(37, 3)).astype("<f4"))
    joy = ts.deserialize_cdr(SAMPLES["sensor_msgs/msg/Joy"].serialize(), "sensor_msgs/msg/Joy")
    assert list(joy.axes) == [0.0, 0.5, -0.25, 1.0, -1.0, 0.125] and joy.buttons[4] == 1
