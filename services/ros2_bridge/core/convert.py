# cyclonedds types its IDL members in its own type language (t.sequence, t.array), which mypy
# reads as those classes, not as the lists they hold: the checks below cannot apply to them.
# mypy: disable-error-code="arg-type, attr-defined, assignment, call-overload, var-annotated"
# mypy: disable-error-code="index, misc, str-unpack, comparison-overlap"
"""Our messages <-> ROS 2 messages (pure: no DDS, no Zenoh, no clock).

Out (stack -> ROS): odometry -> ``nav_msgs/Odometry`` and the ``odom -> base_link`` transform,
the LiDAR frame -> ``sensor_msgs/PointCloud2``, the planner's predicted path -> ``nav_msgs/Path``,
its status -> ``diagnostic_msgs/DiagnosticStatus``, the obstacles -> ``visualization_msgs/MarkerArray``,
stack time -> ``rosgraph_msgs/Clock``. In (ROS -> stack): ``geometry_msgs/PoseStamped`` -> the
mission goal, ``geometry_msgs/Twist`` and ``sensor_msgs/Joy`` -> checked operator inputs
(:mod:`.operator` holds them to the deadman and staleness rules).

Every input is checked and refused with :class:`RosInputError` naming the field and value:
nothing is clamped, wrapped or otherwise quietly repaired.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass

import numpy as np

from shared_msgs import LidarScan, Obstacles, Odometry, PlannerStatus

from .errors import RosInputError
from .ros_types import (
    Clock_,
    ColorRGBA_,
    DiagnosticStatus_,
    Header_,
    Joy_,
    KeyValue_,
    Marker_,
    MarkerArray_,
    Odometry_,
    Path_,
    Point_,
    PointCloud2_,
    PointField_,
    Pose_,
    PoseStamped_,
    PoseWithCovariance_,
    Quaternion_,
    TFMessage_,
    Time_,
    Transform_,
    TransformStamped_,
    Twist_,
    TwistWithCovariance_,
    Vector3_,
)

__all__ = [
    "Frames",
    "ros_time",
    "yaw_quaternion",
    "quaternion_yaw",
    "odometry_to_ros",
    "odometry_tf",
    "lidar_static_tf",
    "lidar_to_cloud",
    "cloud_points",
    "cloud_payload",
    "path_to_ros",
    "status_to_ros",
    "obstacles_to_markers",
    "clock_to_ros",
    "twist_to_command",
    "joy_to_state",
    "goal_from_pose",
    "UNKNOWN_VARIANCE",
]

# variance of what a planar estimate does not estimate (z, roll, pitch and their rates): large, so a
# consumer (robot_localization, nav2) treats it as unknown rather than as exact
UNKNOWN_VARIANCE = 1e6
FLOAT32 = 7  # sensor_msgs/PointField FLOAT32
MARKER_CYLINDER, MARKER_LINE_LIST, MARKER_DELETEALL = 3, 5, 3
DIAG_OK, DIAG_WARN, DIAG_ERROR = 0, 1, 2


@dataclass(frozen=True)
class Frames:
    odom: str = "odom"  # the odometry frame (aligned at start with the scenario's world frame)
    base: str = "base_link"
    lidar: str = "lidar"


def ros_time(stamp_ns: int) -> Time_:
    """Stack time [ns] -> builtin_interfaces/Time (sec, nanosec)."""
    if stamp_ns < 0:
        raise ValueError(f"ros_time: negative stack time {stamp_ns} ns")
    return Time_(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))


def yaw_quaternion(yaw: float) -> Quaternion_:
    return Quaternion_(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def quaternion_yaw(q: Quaternion_) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _planar_cov(c3: np.ndarray) -> list[float]:
    """A 3x3 covariance of (x, y, yaw) in ROS's 6x6 (x, y, z, roll, pitch, yaw), row major."""
    c = np.zeros((6, 6))
    idx = (0, 1, 5)
    for i, a in enumerate(idx):
        for j, b in enumerate(idx):
            c[a, b] = c3[i, j]
    for k in (2, 3, 4):
        c[k, k] = UNKNOWN_VARIANCE
    return [float(v) for v in c.ravel()]


def _pose_stamp(o: Odometry) -> int:
    return int(o.valid_ns) if o.valid_ns else int(o.header.stamp_ns)


def odometry_to_ros(o: Odometry, prev: Odometry | None, frames: Frames = Frames()) -> Odometry_:
    """Our planar odometry -> nav_msgs/Odometry.

    The twist (in ``base_link``, as ROS defines it) is the finite difference of this pose and
    ``prev`` (forward speed and yaw rate over their time apart); its variance is the two poses'
    variances propagated through that difference. Without a previous pose (or none earlier in
    time) the twist is zero with unknown variance.
    """
    cov3 = np.asarray(o.covariance, dtype=float).reshape(3, 3)
    tw = TwistWithCovariance_()
    tc = np.zeros((6, 6))
    for k in range(6):
        tc[k, k] = UNKNOWN_VARIANCE
    if prev is not None and _pose_stamp(o) > _pose_stamp(prev):
        dt = (_pose_stamp(o) - _pose_stamp(prev)) / 1e9
        dx, dy = o.x - prev.x, o.y - prev.y
        dyaw = math.atan2(math.sin(o.yaw - prev.yaw), math.cos(o.yaw - prev.yaw))
        v = (dx * math.cos(prev.yaw + dyaw / 2) + dy * math.sin(prev.yaw + dyaw / 2)) / dt
        lat = (-dx * math.sin(prev.yaw + dyaw / 2) + dy * math.cos(prev.yaw + dyaw / 2)) / dt
        tw.twist = Twist_(linear=Vector3_(x=v, y=lat, z=0.0), angular=Vector3_(x=0.0, y=0.0, z=dyaw / dt))
        pc = np.asarray(prev.covariance, dtype=float).reshape(3, 3)
        s = (cov3 + pc) / (dt * dt)  # var(a - b) / dt^2 of independent estimates
        tc[0, 0] = tc[1, 1] = float(s[0, 0] + s[1, 1]) / 2.0
        tc[5, 5] = float(s[2, 2])
    tw.covariance = [float(v) for v in tc.ravel()]
    return Odometry_(
        header=Header_(stamp=ros_time(_pose_stamp(o)), frame_id=frames.odom),
        child_frame_id=frames.base,
        pose=PoseWithCovariance_(
            pose=Pose_(position=Point_(x=float(o.x), y=float(o.y), z=0.0), orientation=yaw_quaternion(float(o.yaw))),
            covariance=_planar_cov(cov3),
        ),
        twist=tw,
    )


def odometry_tf(o: Odometry, frames: Frames = Frames()) -> TFMessage_:
    """The ``odom -> base_link`` transform of an odometry frame."""
    return TFMessage_(
        transforms=[
            TransformStamped_(
                header=Header_(stamp=ros_time(_pose_stamp(o)), frame_id=frames.odom),
                child_frame_id=frames.base,
                transform=Transform_(
                    translation=Vector3_(x=float(o.x), y=float(o.y), z=0.0), rotation=yaw_quaternion(float(o.yaw))
                ),
            )
        ]
    )


def lidar_static_tf(sensor_in_base: np.ndarray, stamp_ns: int, frames: Frames = Frames()) -> TFMessage_:
    """``base_link -> lidar`` from a frame's ``sensor_in_base`` (x y z qw qx qy qz), for /tf_static."""
    s = [float(v) for v in np.asarray(sensor_in_base, dtype=float).ravel()]
    return TFMessage_(
        transforms=[
            TransformStamped_(
                header=Header_(stamp=ros_time(stamp_ns), frame_id=frames.base),
                child_frame_id=frames.lidar,
                transform=Transform_(
                    translation=Vector3_(x=s[0], y=s[1], z=s[2]), rotation=Quaternion_(x=s[4], y=s[5], z=s[6], w=s[3])
                ),
            )
        ]
    )


def lidar_to_cloud(scan: LidarScan, frames: Frames = Frames()) -> PointCloud2_:
    """A LiDAR frame -> an unorganised PointCloud2 (height 1) in the sensor frame.

    Fields ``x y z`` [m] (float32), ``intensity`` (float32, when the frame has intensities) and
    ``t`` [s] (float32, the point's time after the frame start), little endian, dense.
    """
    pts = np.asarray(scan.points, dtype="<f4").reshape(-1, 3)
    n = pts.shape[0]
    cols = [pts[:, 0], pts[:, 1], pts[:, 2]]
    names = ["x", "y", "z"]
    inten = np.asarray(scan.intensity, dtype="<f4").ravel()
    if inten.size:
        if inten.size != n:
            raise ValueError(f"lidar_to_cloud: {inten.size} intensities for {n} points")
        cols.append(inten)
        names.append("intensity")
    toff = np.asarray(scan.time_offsets, dtype="<f4").ravel()
    if toff.size == n:
        cols.append(toff)
        names.append("t")
    arr = np.stack(cols, axis=1).astype("<f4") if n else np.zeros((0, len(cols)), "<f4")
    step = 4 * len(cols)
    return PointCloud2_(
        header=Header_(stamp=ros_time(int(scan.header.stamp_ns)), frame_id=frames.lidar),
        height=1,
        width=n,
        fields=[PointField_(name=nm, offset=4 * i, datatype=FLOAT32, count=1) for i, nm in enumerate(names)],
        is_bigendian=False,
        point_step=step,
        row_step=step * n,
        data=np.ascontiguousarray(arr).tobytes(),
        is_dense=True,
    )


def cloud_payload(c: PointCloud2_) -> bytes:
    """The CDR payload (encapsulation header first) of a PointCloud2: ``c.serialize()``, byte for byte.

    The binding serialises a ``uint8`` sequence element by element (about 50 ms for a 20,000
    point cloud); here the cloud is serialised without its data and the data spliced in as
    bytes: ``data`` is the last member but one, followed by ``is_dense`` (one byte, no
    alignment), so the prefix up to its length word does not depend on it.
    """
    data: bytes = bytes(c.data)
    head: bytes = dataclasses.replace(c, data=[]).serialize()
    if head[-5:-1] != b"\x00\x00\x00\x00":  # the empty data's length word
        raise ValueError("cloud_payload: unexpected PointCloud2 layout")
    return head[:-5] + struct.pack("<I", len(data)) + data + head[-1:]


def cloud_points(c: PointCloud2_) -> np.ndarray:
    """(N, 3) x y z of a PointCloud2 with float32 x, y, z fields (the inverse of :func:`lidar_to_cloud`)."""
    offs = {f.name: f.offset for f in c.fields if f.datatype == FLOAT32}
    if not {"x", "y", "z"} <= set(offs):
        raise RosInputError(f"PointCloud2: no float32 x, y, z fields (fields {[f.name for f in c.fields]})")
    raw = np.frombuffer(bytes(c.data), dtype=np.uint8).reshape(-1, c.point_step)
    return np.stack([raw[:, offs[k] : offs[k] + 4].copy().view("<f4").ravel() for k in "xyz"], axis=1)


def path_to_ros(st: PlannerStatus, frames: Frames = Frames()) -> Path_:
    """The planner's predicted robot path over its horizon -> nav_msgs/Path in ``odom``.

    Every pose carries the status's stamp (the time the prediction was made)."""
    hdr = Header_(stamp=ros_time(int(st.header.stamp_ns)), frame_id=frames.odom)
    path = np.asarray(st.predicted_path, dtype=float).reshape(-1, 3)
    return Path_(
        header=hdr,
        poses=[
            PoseStamped_(
                header=Header_(stamp=hdr.stamp, frame_id=frames.odom),
                pose=Pose_(position=Point_(x=float(x), y=float(y), z=0.0), orientation=yaw_quaternion(float(yaw))),
            )
            for x, y, yaw in path
        ],
    )


def _fmt(a: object) -> str:
    return " ".join(f"{float(v):.6g}" for v in np.asarray(a, dtype=float).ravel())


def status_to_ros(st: PlannerStatus, robot: str = "go2", odom_quality: str = "") -> DiagnosticStatus_:
    """The planner's status -> diagnostic_msgs/DiagnosticStatus (name ``tandem/planner``).

    level: OK, WARN in the fallback mode or after a failed solve or while the odometry is
    degraded; message: the mode and lambda; values: every field, as text (vectors space-separated).
    """
    warn = st.mode == "fallback" or st.failed_solves > 0 or bool(odom_quality)
    values = {
        "mode": st.mode,
        "lambda": f"{st.lam:.6g}",
        "idle": str(bool(st.idle)).lower(),
        "adapting": str(bool(st.adapting)).lower(),
        "theta_hat": _fmt(st.theta_hat),
        "u_h_pred": _fmt(st.u_h_pred),
        "u_h_meas": _fmt(st.u_h_meas),
        "u_r": _fmt(st.u_r),
        "u": _fmt(st.u),
        "solve_ms": f"{st.solve_ms:.6g}",
        "iterations": str(int(st.iterations)),
        "solver_status": st.solver_status,
        "max_slack": f"{st.max_slack:.6g}",
        "min_barrier": f"{st.min_barrier:.6g}",
        "failed_solves": str(int(st.failed_solves)),
        "stamp_ns": str(int(st.header.stamp_ns)),
        "odometry_degraded": odom_quality,
    }
    return DiagnosticStatus_(
        level=DIAG_WARN if warn else DIAG_OK,
        name="tandem/planner",
        message=f"mode {st.mode}, lambda {st.lam:.2f}"
        + (f", odometry degraded ({odom_quality})" if odom_quality else ""),
        hardware_id=robot,
        values=[KeyValue_(key=k, value=v) for k, v in values.items()],
    )


def obstacles_to_markers(ob: Obstacles, height: float = 0.5, frames: Frames = Frames()) -> MarkerArray_:
    """The obstacle list -> visualization_msgs/MarkerArray in ``odom``.

    First a DELETEALL (tracks that vanished disappear), then one CYLINDER per obstacle (ns
    ``obstacles``, id = track id, diameter 2 r, ``height`` tall, opacity = confidence) and the
    walls as one LINE_LIST (ns ``walls``)."""
    hdr = Header_(stamp=ros_time(int(ob.header.stamp_ns)), frame_id=frames.odom)
    out = [Marker_(header=hdr, ns="", id=0, action=MARKER_DELETEALL)]
    centres = np.asarray(ob.centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(ob.radii, dtype=float).ravel()
    ids = np.asarray(ob.ids).ravel()
    conf = np.asarray(ob.confidence, dtype=float).ravel()
    for i in range(centres.shape[0]):
        out.append(
            Marker_(
                header=hdr,
                ns="obstacles",
                id=int(ids[i]) if i < ids.size else i,
                type=MARKER_CYLINDER,
                pose=Pose_(position=Point_(x=float(centres[i, 0]), y=float(centres[i, 1]), z=height / 2)),
                scale=Vector3_(x=2 * float(radii[i]), y=2 * float(radii[i]), z=height),
                color=ColorRGBA_(r=1.0, g=0.4, b=0.1, a=float(conf[i]) if i < conf.size else 1.0),
            )
        )
    walls = np.asarray(ob.walls, dtype=float).reshape(-1, 4)
    if walls.shape[0]:
        pts = []
        for x0, y0, x1, y1 in walls:
            pts += [Point_(x=float(x0), y=float(y0), z=0.0), Point_(x=float(x1), y=float(y1), z=0.0)]
        out.append(
            Marker_(
                header=hdr,
                ns="walls",
                id=0,
                type=MARKER_LINE_LIST,
                scale=Vector3_(x=0.05, y=0.0, z=0.0),
                color=ColorRGBA_(r=0.6, g=0.6, b=0.6, a=1.0),
                points=pts,
            )
        )
    return MarkerArray_(markers=out)


def clock_to_ros(stamp_ns: int) -> Clock_:
    return Clock_(clock=ros_time(stamp_ns))


# ---- in: ROS -> stack -------------------------------------------------------------------------


def _finite(topic: str, name: str, v: float) -> float:
    if not math.isfinite(v):
        raise RosInputError(f"{topic}: {name} = {v!r} is not finite")
    return float(v)


def twist_to_command(tw: Twist_, v_max: float, omega_max: float, topic: str = "/cmd_vel") -> tuple[float, float]:
    """A Twist -> (v [m/s], omega [rad/s]) of the unicycle, or :class:`RosInputError`.

    Refused: a non-finite component; a lateral, vertical, roll or pitch component (the
    command is a unicycle's: linear.x and angular.z only); |linear.x| > v_max or
    |angular.z| > omega_max (the planner's box): set the ROS driver's scale to the box.
    """
    comps = {
        "linear.x": tw.linear.x,
        "linear.y": tw.linear.y,
        "linear.z": tw.linear.z,
        "angular.x": tw.angular.x,
        "angular.y": tw.angular.y,
        "angular.z": tw.angular.z,
    }
    for k, v in comps.items():
        _finite(topic, k, v)
    for k in ("linear.y", "linear.z", "angular.x", "angular.y"):
        if comps[k] != 0.0:
            raise RosInputError(
                f"{topic}: {k} = {comps[k]!r}: the robot takes a unicycle command (linear.x, angular.z) only"
            )
    v, w = float(tw.linear.x), float(tw.angular.z)
    if abs(v) > v_max:
        raise RosInputError(f"{topic}: linear.x = {v!r} m/s is outside the command box |v| <= {v_max} m/s")
    if abs(w) > omega_max:
        raise RosInputError(f"{topic}: angular.z = {w!r} rad/s is outside the command box |omega| <= {omega_max} rad/s")
    return v, w


def joy_to_state(j: Joy_, topic: str = "/joy") -> tuple[list[float], list[bool]]:
    """A Joy -> (axes in [-1, 1], buttons pressed), or :class:`RosInputError`.

    Refused: a non-finite axis, an axis outside [-1, 1], a button other than 0 or 1, more
    than 64 axes or 128 buttons."""
    if len(j.axes) > 64 or len(j.buttons) > 128:
        raise RosInputError(f"{topic}: {len(j.axes)} axes, {len(j.buttons)} buttons: at most 64 and 128")
    axes = []
    for i, a in enumerate(j.axes):
        a = _finite(topic, f"axes[{i}]", a)
        if not -1.0 <= a <= 1.0:
            raise RosInputError(f"{topic}: axes[{i}] = {a!r} is outside [-1, 1]")
        axes.append(a)
    buttons = []
    for i, b in enumerate(j.buttons):
        if b not in (0, 1):
            raise RosInputError(f"{topic}: buttons[{i}] = {b!r} is not 0 or 1")
        buttons.append(bool(b))
    return axes, buttons


def goal_from_pose(
    p: PoseStamped_,
    frames: Frames = Frames(),
    bounds: tuple[float, float] | None = None,
    topic: str = "/goal_pose",
) -> tuple[float, float, float]:
    """A PoseStamped -> the goal (x [m], y [m], yaw [rad]) in ``odom``, or :class:`RosInputError`.

    Refused: another frame than ``odom`` (the bridge does not guess transforms); a non-finite
    value; a quaternion whose norm is off 1 by more than 1e-3; a pose tilted more than 0.05 rad
    out of the floor's plane; a goal outside ``bounds`` (the scenario's floor, 0..W x 0..H)."""
    if p.header.frame_id != frames.odom:
        raise RosInputError(
            f"{topic}: header.frame_id {p.header.frame_id!r}: the goal must be in {frames.odom!r} "
            f"(set rviz2's Fixed Frame to {frames.odom})"
        )
    pos, q = p.pose.position, p.pose.orientation
    for name, v in (("x", pos.x), ("y", pos.y), ("z", pos.z)):
        _finite(topic, f"pose.position.{name}", v)
    for name, v in (("x", q.x), ("y", q.y), ("z", q.z), ("w", q.w)):
        _finite(topic, f"pose.orientation.{name}", v)
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if abs(norm - 1.0) > 1e-3:
        raise RosInputError(f"{topic}: pose.orientation has norm {norm:.6g}, not a unit quaternion")
    # tilt: the angle between the pose's z axis and the floor's normal
    zz = 1.0 - 2.0 * (q.x * q.x + q.y * q.y)
    tilt = math.acos(max(-1.0, min(1.0, zz / (norm * norm))))
    if tilt > 0.05:
        raise RosInputError(f"{topic}: pose.orientation is tilted {tilt:.3f} rad out of the floor plane (max 0.05)")
    x, y = float(pos.x), float(pos.y)
    if bounds is not None and not (0.0 < x < bounds[0] and 0.0 < y < bounds[1]):
        raise RosInputError(
            f"{topic}: goal ({x:.3f}, {y:.3f}) lies outside the floor [0, {bounds[0]}] x [0, {bounds[1]}]"
        )
    return x, y, quaternion_yaw(q)
