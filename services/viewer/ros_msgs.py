"""The stack's messages as ROS 2 messages (``rosbags``' types: the ROS 2 ``.msg`` definitions,
CDR, no ROS installation), for ``tandem export --to rosbag2``. Pure: messages in, ROS messages out.

| ROS 2 topic | type | from | what |
|---|---|---|---|
| `/cmd_vel` | geometry_msgs/msg/Twist | `safety/cmd_vel` | the command the base follows (after the safety stage) |
| `/planner/cmd_vel` | geometry_msgs/msg/Twist | `planner/cmd_vel` | the planner's blended command |
| `/joy` | sensor_msgs/msg/Joy | `teleop/command` | operator: axes (v [m/s], omega [rad/s]), buttons (deadman, e-stop) |
| `/odom` | nav_msgs/msg/Odometry | `perception/odometry` | pose of `base` in `odom`, its (x, y, yaw) covariance |
| `/scan` | sensor_msgs/msg/PointCloud2 | `go2/lidar` | the scan in the `lidar` frame: x y z (float32), intensity |
| `/tf` | tf2_msgs/msg/TFMessage | odometry, sim truth | `world->odom` (identity), `odom->base`, `world->truth` (sim) |
| `/tf_static` | tf2_msgs/msg/TFMessage | `go2/lidar` | `base->lidar` (the sensor's mount) when first seen or changed |
| `/planner/path` | nav_msgs/msg/Path | `planner/status` | the predicted robot path over the horizon, in `odom` |
| `/goal_pose` | geometry_msgs/msg/PoseStamped | `mission/goal` | the mission goal in `odom` |

Stamps are the stack time (ns since the run's start: 1970-01-01 in ROS's clock). The axes of
``/joy`` are the operator's command itself in SI units, not a stick's [-1, 1]. Twist has no
stamp: its bag timestamp is the message's stack time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from services.common.scenario import Scenario
from shared_msgs.errors import TandemError

__all__ = ["ROS_TOPICS", "RosConverter", "RosInputError", "typestore"]

ROS_TOPICS: dict[str, str] = {
    "/cmd_vel": "geometry_msgs/msg/Twist",
    "/planner/cmd_vel": "geometry_msgs/msg/Twist",
    "/joy": "sensor_msgs/msg/Joy",
    "/odom": "nav_msgs/msg/Odometry",
    "/scan": "sensor_msgs/msg/PointCloud2",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/planner/path": "nav_msgs/msg/Path",
    "/goal_pose": "geometry_msgs/msg/PoseStamped",
}
FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32


class RosInputError(TandemError, ValueError):
    """A message that has no ROS 2 form (not finite); the message names it."""


def typestore() -> Any:
    """The ROS 2 (Humble) message definitions of rosbags."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


class RosConverter:
    """One stack message -> ``[(ros topic, type name, ROS message, stamp ns), ...]``."""

    def __init__(self, ts: Any | None = None, scenario: Scenario | None = None, truth_hz: float = 50.0) -> None:
        self.ts = ts if ts is not None else typestore()
        self.T = self.ts.types
        self.scenario = scenario
        self._lidar_mount: tuple[float, ...] | None = None
        self._truth_period = int(1e9 / truth_hz) if truth_hz > 0 else 0
        self._truth_next = 0

    # ---- building blocks ------------------------------------------------------------------

    def _time(self, ns: int) -> Any:
        ns = max(0, int(ns))
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _header(self, ns: int, frame: str) -> Any:
        return self.T["std_msgs/msg/Header"](stamp=self._time(ns), frame_id=frame)

    def _vec(self, x: float, y: float, z: float) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def _quat(self, w: float, x: float, y: float, z: float) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))

    def _yaw(self, yaw: float) -> Any:
        return self._quat(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))

    def _pose(self, x: float, y: float, yaw: float) -> Any:
        return self.T["geometry_msgs/msg/Pose"](
            position=self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0), orientation=self._yaw(yaw)
        )

    def _tf(self, ns: int, parent: str, child: str, xyz: Any, q: Any) -> Any:
        return self.T["geometry_msgs/msg/TransformStamped"](
            header=self._header(ns, parent),
            child_frame_id=child,
            transform=self.T["geometry_msgs/msg/Transform"](translation=self._vec(*xyz), rotation=q),
        )

    def _twist(self, v: float, omega: float) -> Any:
        return self.T["geometry_msgs/msg/Twist"](linear=self._vec(v, 0, 0), angular=self._vec(0, 0, omega))

    # ---- per topic ------------------------------------------------------------------------

    def feed(self, topic: str, msg: Any) -> list[tuple[str, str, Any, int]]:
        t = int(msg.header.stamp_ns)
        fn = getattr(self, "_" + topic.replace("/", "_"), None)
        if fn is None:
            return []
        out: list[tuple[str, str, Any, int]] = fn(msg, t)
        return out

    @staticmethod
    def _finite(topic: str, *vals: Any) -> None:
        for v in vals:
            if not np.all(np.isfinite(np.asarray(v, dtype=float))):
                raise RosInputError(f"{topic}: not finite")

    def _safety_cmd_vel(self, msg: Any, t: int) -> list[tuple[str, str, Any, int]]:
        self._finite("safety/cmd_vel", msg.v, msg.omega)
        return [("/cmd_vel", ROS_TOPICS["/cmd_vel"], self._twist(msg.v, msg.omega), t)]

    def _planner_cmd_vel(self, msg: Any, t: int) -> list[tuple[str, str, Any, int]]:
        self._finite("planner/cmd_vel", msg.v, msg.omega)
        return [("/planner/cmd_vel", ROS_TOPICS["/planner/cmd_vel"], self._twist(msg.v, msg.omega), t)]

    def _teleop_command(self, msg: Any, t: int) -> list[tuple[str, str, Any, int]]:
        self._finite("teleop/command", msg.v, msg.omega)
        joy = self.T["sensor_msgs/msg/Joy"](
            header=self._header(t, ""),
            axes=np.array([msg.v, msg.omega], dtype=np.float32),
            buttons=np.array([int(msg.deadman), int(msg.estop)], dtype=np.int32),
        )
        return [("/joy", ROS_TOPICS["/joy"], joy, t)]

    def _perception_odometry(self, msg: Any, t: int) -> list[tuple[str, str, Any, int]]:
        self._finite("perception/odometry", msg.x, msg.y, msg.yaw, msg.covariance)
        frame = msg.frame or "odom"
        cov3 = np.asarray(msg.covariance, float).reshape(3, 3)
        cov = np.zeros((6, 6))
        idx = (0, 1, 5)  # x, y, yaw in ROS's (x, y, z, rot x, rot y, rot z)
        for i, a in enumerate(idx):
            for j, b in enumerate(idx):
                cov[a, b] = cov3[i, j]
        odom = self.T["nav_msgs/msg/Odometry"](
            header=self._header(t, frame),
            child_frame_id="base",
            pose=self.T["geometry_msgs/msg/PoseWithCovariance"](
                pose=self._pose(msg.x, msg.y, msg.yaw), covariance=cov.reshape(-1)
            ),
            twist=self.T["geometry_msgs/msg/TwistWithCovariance"](twist=self._twist(0.0, 0.0), covariance=np.zeros(36)),
        )
        tf = self.T["tf2_msgs/msg/TFMessage"](
            transforms=[
                self._tf(t, "world", frame, (0, 0, 0), self._yaw(0.0)),
                self._tf(t, frame, "base", (msg.x, msg.y, 0.0), self._yaw(msg.yaw)),
            ]
        )
        return [("/odom", ROS_TOPICS["/odom"], odom, t), ("/tf", ROS_TOPICS["/tf"], tf, t)]

    def _sim_truth(self, msg: Any, t: int) -> list[tuple[str, str, Any, int]]:
        if self._truth_period and t < self._truth_next:
            return []
        self._truth_next = (t // self._truth_period + 1) * self._truth_period if self._truth_period else 0
        self._finite("sim/truth", msg.position, msg.quat)
        w, x, y, z = (float(v) for v in msg.quat)
        tf = self.T["tf2_msgs/msg/TFMessage"](
            transforms=[self._tf(t, "world", "truth", tuple(msg.position), self._quat(w, x, y, z))]
        )
        return [("/tf", ROS_TOPICS["/tf"], tf, t)]

    def _go2_lidar(self, msg: Any, t: int) -> list[tuple[str, str, Any, int]]:
        pts = np.asarray(msg.points, dtype="<f4").reshape(-1, 3)
        s = tuple(float(v) for v in np.asarray(msg.sensor_in_base, float))
        self._finite("go2/lidar", s)
        inten = np.asarray(msg.intensity, dtype="<f4")
        if inten.shape != (len(pts),):
            inten = np.zeros(len(pts), dtype="<f4")
        data = np.column_stack([pts, inten]).astype("<f4")
        PF = self.T["sensor_msgs/msg/PointField"]
        cloud = self.T["sensor_msgs/msg/PointCloud2"](
            header=self._header(t, "lidar"),
            height=1,
            width=len(pts),
            fields=[
                PF(name=n, offset=4 * i, datatype=FLOAT32, count=1) for i, n in enumerate("x y z intensity".split())
            ],
            is_bigendian=False,
            point_step=16,
            row_step=16 * len(pts),
            data=np.frombuffer(data.tobytes(), dtype=np.uint8),
            is_dense=bool(np.all(np.isfinite(pts))),
        )
        out = []
        if s != self._lidar_mount:
            self._lidar_mount = s
            tf = self.T["tf2_msgs/msg/TFMessage"](
                transforms=[self._tf(t, "base", "lidar", s[:3], self._quat(s[3], s[4], s[5], s[6]))]
            )
            out.append(("/tf_static", ROS_TOPICS["/tf_static"], tf, t))
        out.append(("/scan", ROS_TOPICS["/scan"], cloud, t))
        return out

    def _planner_status(self, msg: Any, t: int) -> list[tuple[str, str, Any, int]]:
        path = np.asarray(msg.predicted_path, float).reshape(-1, 3)
        self._finite("planner/status", path)
        PS = self.T["geometry_msgs/msg/PoseStamped"]
        p = self.T["nav_msgs/msg/Path"](
            header=self._header(t, "odom"),
            poses=[PS(header=self._header(t, "odom"), pose=self._pose(*row)) for row in path],
        )
        return [("/planner/path", ROS_TOPICS["/planner/path"], p, t)]

    def _mission_goal(self, msg: Any, t: int) -> list[tuple[str, str, Any, int]]:
        self._finite("mission/goal", msg.x, msg.y, msg.yaw)
        g = self.T["geometry_msgs/msg/PoseStamped"](
            header=self._header(t, "odom"), pose=self._pose(msg.x, msg.y, msg.yaw)
        )
        return [("/goal_pose", ROS_TOPICS["/goal_pose"], g, t)]
