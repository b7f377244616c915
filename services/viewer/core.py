"""The stack's messages as Foxglove's own schemas (``foxglove.messages``): a pure function of the
messages it is fed, with no Zenoh and no server, shared by the live view (``node.py``) and by
``tandem export --to foxglove``.

:class:`ViewerCore` turns one decoded message (``feed(topic, msg)``) into a list of
:class:`Out` (a Foxglove channel, a message object or a plain JSON dict, its log time = the
stack time of the source message). The channels (:data:`CHANNELS`):

* ``/tf`` ``FrameTransforms``: ``world -> odom`` (identity: the odometry frame is the lab's,
  aligned with the scenario's start), ``odom -> base`` (perception's odometry) and, in the sim,
  ``world -> truth`` (the ground-truth base pose, on ``/tf/truth``), so the odometry's drift is
  the gap between ``base`` and ``truth``. One channel per source: after a seek, Foxglove
  restores the newest message of each channel, so each source's newest transform is there;
* ``/tf/legs`` (legged profile): ``base -> body`` (the trunk at the nominal standing height)
  and, per leg, ``body -> XX_hip -> XX_thigh -> XX_calf -> XX_foot`` from the joint angles of
  ``go2/low_state`` and the joint origins and axes of ``services/go2_model``'s parameters;
* ``/scene/room`` ``SceneUpdate``: the room's walls, the scenario's cylinders with their d_th
  circles, the start and the goal (with its tolerance);
* ``/scene/robot``: the Go2's footprint box (``services/go2_model/footprint.py``) on ``base``
  and, in the sim, on ``truth``;
* ``/scene/obstacles``: the detected cylinders (with their d_th circles) and wall segments;
* ``/scene/plan``: the planner's predicted robot path and the predicted human path (lines);
* ``/planner/path``, ``/planner/human_path`` ``PosesInFrame``: the same two paths as poses;
* ``/scene/commands``: the operator's command, the blended command and the command after the
  safety stage as arrows on the base, lambda and the mode as text;
* ``/lidar`` ``PointCloud``: the scan in the ``base`` frame (the sensor's pose as the cloud's pose);
* ``/plot/planner``, ``/plot/commands``, ``/plot/clearance``, ``/plot/misses``: JSON for the
  Plot panel (theta-hat, lambda, solve time, failed solves; the commands; the minimum
  clearances; the deadline misses per service).

The predicted human path: the planner predicts the operator's action for the current step,
u^H_{t|t} (``PlannerStatus.u_h_pred``); the path drawn is that action held over the robot's
horizon from the current pose (the unicycle, T_s = 0.1 s), which is what the prediction says
about where the operator is steering.

Heavy channels are thinned by stack time (``lidar_hz``, ``truth_hz``, ``commands_hz``): the
output is a pure function of the messages fed, so the export of a run is too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from services.common.scenario import Scenario
from services.go2_model.footprint import FOOTPRINT
from services.go2_model.params import load_params
from shared_msgs.errors import TandemError

__all__ = [
    "CHANNELS",
    "JSON_SCHEMAS",
    "Out",
    "ViewerCore",
    "ViewerCoreConfig",
    "ViewerInputError",
    "schema_class",
    "TOPICS_IN",
    "open_channels",
    "log_out",
]

# channel -> Foxglove message type name (foxglove.messages) or "json"
CHANNELS: dict[str, str] = {
    "/tf": "FrameTransforms",
    "/tf/truth": "FrameTransforms",
    "/tf/legs": "FrameTransforms",
    "/scene/room": "SceneUpdate",
    "/scene/robot": "SceneUpdate",
    "/scene/obstacles": "SceneUpdate",
    "/scene/plan": "SceneUpdate",
    "/scene/commands": "SceneUpdate",
    "/planner/path": "PosesInFrame",
    "/planner/human_path": "PosesInFrame",
    "/lidar": "PointCloud",
    "/plot/planner": "json",
    "/plot/commands": "json",
    "/plot/clearance": "json",
    "/plot/misses": "json",
}

# the Zenoh topics (relative names) the viewer reads; health/<service> by prefix
TOPICS_IN = (
    "perception/odometry",
    "perception/obstacles",
    "go2/lidar",
    "planner/status",
    "planner/cmd_vel",
    "safety/cmd_vel",
    "teleop/command",
    "mission/goal",
    "sim/truth",
    "go2/low_state",
    "health",
)

_NUM = {"type": "number"}
JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "/plot/planner": {
        "type": "object",
        "title": "tandem.PlannerPlot",
        "properties": {
            "theta_hat": {"type": "array", "items": _NUM, "description": "theta1_xy, theta1_yaw, theta2, theta3"},
            "lambda": _NUM,
            "solve_ms": _NUM,
            "iterations": _NUM,
            "max_slack": _NUM,
            "min_barrier_m": _NUM,
            "failed_solves": _NUM,
            "adapting": {"type": "boolean"},
            "idle": {"type": "boolean"},
            "mode": {"type": "string"},
            "solver_status": {"type": "string"},
        },
    },
    "/plot/commands": {
        "type": "object",
        "title": "tandem.CommandsPlot",
        "properties": {
            "operator_v": _NUM,
            "operator_omega": _NUM,
            "deadman": {"type": "boolean"},
            "blended_v": _NUM,
            "blended_omega": _NUM,
            "safe_v": _NUM,
            "safe_omega": _NUM,
            "lambda": _NUM,
            "mode": {"type": "string"},
        },
    },
    "/plot/clearance": {
        "type": "object",
        "title": "tandem.ClearancePlot",
        "properties": {
            "footprint_obstacle_m": _NUM,
            "footprint_wall_m": _NUM,
            "centre_to_surface_m": _NUM,
            "min_barrier_m": _NUM,
        },
    },
    "/plot/misses": {
        "type": "object",
        "title": "tandem.DeadlineMisses",
        "properties": {"total": _NUM},
        "additionalProperties": _NUM,
    },
}

# colours (r, g, b, a)
_ROOM = (0.55, 0.55, 0.6, 0.35)
_CYL = (0.35, 0.35, 0.35, 0.9)
_DTH = (0.85, 0.15, 0.15, 1.0)
_DETECTED = (1.0, 0.55, 0.0, 0.8)
_WALL_DET = (1.0, 0.55, 0.0, 1.0)
_ROBOT = (0.1, 0.45, 0.95, 0.85)
_TRUTH = (0.2, 0.8, 0.3, 0.35)
_GOAL = (0.1, 0.3, 1.0, 0.9)
_PATH_R = (0.1, 0.75, 0.2, 1.0)
_PATH_H = (0.95, 0.35, 0.85, 1.0)
_OPERATOR = (0.95, 0.35, 0.85, 1.0)
_BLENDED = (0.1, 0.75, 0.2, 1.0)
_SAFE = (0.95, 0.85, 0.1, 1.0)

HUMAN_TS = 0.1  # [s] the planner's sampling time T_s: the step of the human path's rollout
ARROW_LOOKAHEAD_S = 0.5  # a command's arrow points where the heading is after this long [s]


class ViewerInputError(TandemError, ValueError):
    """A message the viewer cannot draw (not finite, wrong shape); the message names the input."""


@dataclass(frozen=True)
class ViewerCoreConfig:
    lidar_hz: float = 5.0  # point clouds out at most this often [Hz of stack time]; 0: every scan
    truth_hz: float = 20.0  # sim truth (TF, footprint, clearance) at most this often; 0: every message
    commands_hz: float = 10.0  # the command arrows and plots at most this often; 0: every message
    legs_hz: float = 20.0  # the legs' TF (go2/low_state, 500 Hz) at most this often; 0: every message
    d_th: float = 0.5  # CBF keep-out distance drawn around every obstacle [m] (the scenario's if given)


@dataclass(frozen=True)
class Out:
    channel: str
    message: Any  # a foxglove.messages object, or a dict for the JSON channels
    log_time_ns: int


def schema_class(name: str) -> Any:
    """The ``foxglove.messages`` class of a schema name."""
    from foxglove import messages

    return getattr(messages, name)


def open_channels(context: Any) -> dict[str, Any]:
    """Every channel of :data:`CHANNELS` on a foxglove ``Context`` (a WebSocket server's or an MCAP file's)."""
    import foxglove
    from foxglove import channels as fch

    out: dict[str, Any] = {}
    for name, schema in CHANNELS.items():
        if schema == "json":
            out[name] = foxglove.Channel(name, schema=JSON_SCHEMAS[name], context=context)
        else:
            out[name] = getattr(fch, f"{schema}Channel")(name, context=context)
    return out


def log_out(channels: dict[str, Any], outs: list[Out]) -> int:
    """Log core outputs to their channels (log time = the source's stack time); how many were logged."""
    for o in outs:
        channels[o.channel].log(o.message, log_time=o.log_time_ns)
    return len(outs)


def _m() -> Any:
    from foxglove import messages

    return messages


def _color(c: tuple[float, float, float, float]) -> Any:
    return _m().Color(r=c[0], g=c[1], b=c[2], a=c[3])


def _quat_yaw(yaw: float) -> Any:
    return _m().Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> Any:
    m = _m()
    return m.Pose(position=m.Vector3(x=float(x), y=float(y), z=float(z)), orientation=_quat_yaw(float(yaw)))


def _ts(ns: int) -> Any:
    ns = max(0, int(ns))
    return _m().Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _tf(t_ns: int, parent: str, child: str, xyz: tuple[float, ...] = (0.0, 0.0, 0.0), rot: Any = None) -> Any:
    """One FrameTransform ``parent -> child`` at stack time ``t_ns`` (no rotation unless ``rot``)."""
    m = _m()
    return m.FrameTransform(
        timestamp=_ts(t_ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=m.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
        rotation=rot if rot is not None else _quat_yaw(0.0),
    )


_Joint = tuple[str, str, tuple[float, ...], tuple[float, ...]]  # parent, child, origin [m], axis
_Foot = tuple[str, str, tuple[float, ...]]  # calf, foot, foot centre in the calf [m]


def _leg_frames() -> tuple[list[_Joint], list[_Foot]]:
    """(parent, child, joint origin, joint axis) of the 12 joints in the wire's order, and
    (calf, foot, foot centre) of the 4 feet, from the Go2's parameters (services/go2_model)."""
    from services.go2_model.params import load_params

    joints: list[_Joint] = []
    feet: list[_Foot] = []
    for leg in load_params().legs:
        parent = "body"
        for b in leg.bodies:
            joints.append((parent, b.name, tuple(map(float, b.pos)), tuple(map(float, b.axis))))
            parent = b.name
        feet.append((parent, f"{leg.name}_foot", tuple(map(float, leg.foot_pos))))
    return joints, feet


def _circle(x: float, y: float, r: float, color: tuple[float, float, float, float], z: float = 0.02) -> Any:
    m = _m()
    pts = [m.Point3(x=x + r * math.cos(a), y=y + r * math.sin(a), z=z) for a in np.linspace(0, 2 * math.pi, 49)[:-1]]
    return m.LinePrimitive(
        type=m.LinePrimitiveLineType.LineLoop, thickness=0.02, points=pts, color=_color(color), pose=_pose(0, 0)
    )


def _finite(name: str, *vals: Any) -> None:
    for v in vals:
        if not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise ViewerInputError(f"{name}: not finite")


class _Thin:
    """At most one output per ``period_ns`` of stack time (the first message of each period)."""

    def __init__(self, hz: float) -> None:
        self.period_ns = int(1e9 / hz) if hz > 0 else 0
        self.next_ns: int | None = None

    def due(self, t_ns: int) -> bool:
        if self.period_ns == 0:
            return True
        if self.next_ns is not None and t_ns < self.next_ns:
            return False
        self.next_ns = (t_ns // self.period_ns + 1) * self.period_ns
        return True


_LEG_JOINTS, _FEET = _leg_frames()
_STANDING_HEIGHT = float(load_params().standing_height_nominal)  # the trunk's height drawn [m]


class ViewerCore:
    """Messages in, Foxglove messages out; keeps the latest pose, commands and health."""

    def __init__(self, scenario: Scenario | None = None, cfg: ViewerCoreConfig = ViewerCoreConfig()) -> None:
        self.scenario = scenario
        self.cfg = cfg
        self.d_th = scenario.planner.d_th if scenario is not None else cfg.d_th
        self.goal: tuple[float, float, float, float] | None = (
            (*scenario.goal.pose, scenario.goal.tolerance) if scenario is not None else None
        )
        self.pose: tuple[float, float, float] | None = None  # odometry (x, y, yaw)
        self.operator: tuple[float, float, bool] | None = None  # v, omega, deadman
        self.blended: tuple[float, float, str] | None = None  # v, omega, mode
        self.safe: tuple[float, float] | None = None
        self.lam: float | None = None
        self.misses: dict[str, int] = {}
        self.min_barrier: float | None = None
        self._lidar = _Thin(cfg.lidar_hz)
        self._truth = _Thin(cfg.truth_hz)
        self._cmds = _Thin(cfg.commands_hz)
        self._legs = _Thin(cfg.legs_hz)
        self.rejected: dict[str, int] = {}  # topic -> messages the viewer could not draw
        self._handlers: dict[str, Callable[[Any, int], list[Out]]] = {
            "perception/odometry": self._odometry,
            "perception/obstacles": self._obstacles,
            "go2/lidar": self._lidar_scan,
            "planner/status": self._status,
            "planner/cmd_vel": self._cmd_vel,
            "safety/cmd_vel": self._safe_cmd,
            "teleop/command": self._teleop,
            "mission/goal": self._goal,
            "sim/truth": self._sim_truth,
            "go2/low_state": self._low_state,
        }

    # ---- entry points ---------------------------------------------------------------------

    def feed(self, topic: str, msg: Any) -> list[Out]:
        """The Foxglove messages one stack message gives (often none: thinned or not drawn).

        Raises :class:`ViewerInputError` for a message it cannot draw (counted in ``rejected``).
        """
        t = int(msg.header.stamp_ns)
        if topic.startswith("health/"):
            return self._health(msg, t)
        h = self._handlers.get(topic)
        if h is None:
            return []
        try:
            return h(msg, t)
        except ViewerInputError as exc:
            self.rejected[topic] = self.rejected.get(topic, 0) + 1
            raise ViewerInputError(f"{topic}: {exc}") from None

    def room(self, t_ns: int = 0) -> list[Out]:
        """The static scene (walls, cylinders with d_th circles, start, goal) and the root TF."""
        m = _m()
        ents = []
        sc = self.scenario
        if sc is not None:
            sx, sy = sc.world.size
            hgt = sc.world.wall_height
            if sc.world.walls:
                th = 0.05
                cubes = [
                    m.CubePrimitive(pose=_pose(cx, cy, hgt / 2), size=m.Vector3(x=lx, y=ly, z=hgt), color=_color(_ROOM))
                    for cx, cy, lx, ly in (
                        (sx / 2, -th / 2, sx + 2 * th, th),
                        (sx / 2, sy + th / 2, sx + 2 * th, th),
                        (-th / 2, sy / 2, th, sy),
                        (sx + th / 2, sy / 2, th, sy),
                    )
                ]
                ents.append(m.SceneEntity(timestamp=_ts(t_ns), frame_id="world", id="walls", cubes=cubes))
            floor = m.LinePrimitive(
                type=m.LinePrimitiveLineType.LineLoop,
                thickness=0.02,
                points=[m.Point3(x=a, y=b, z=0.0) for a, b in ((0, 0), (sx, 0), (sx, sy), (0, sy))],
                color=_color((0.3, 0.3, 0.3, 1.0)),
                pose=_pose(0, 0),
            )
            oh = sc.world.obstacle_height
            cyl = [
                m.CylinderPrimitive(
                    pose=_pose(o.x, o.y, oh / 2),
                    size=m.Vector3(x=2 * o.r, y=2 * o.r, z=oh),
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=_color(_CYL),
                )
                for o in sc.world.obstacles
            ]
            circles = [_circle(o.x, o.y, self.d_th, _DTH) for o in sc.world.obstacles]
            ents.append(
                m.SceneEntity(
                    timestamp=_ts(t_ns), frame_id="world", id="cylinders", cylinders=cyl, lines=[floor, *circles]
                )
            )
            x0, y0, yaw0 = sc.robot.start
            ents.append(
                m.SceneEntity(
                    timestamp=_ts(t_ns),
                    frame_id="world",
                    id="start",
                    texts=[
                        m.TextPrimitive(
                            pose=_pose(x0, y0, 0.3),
                            billboard=True,
                            font_size=14.0,
                            text="start",
                            scale_invariant=True,
                            color=_color((0.1, 0.6, 0.1, 1.0)),
                        )
                    ],
                )
            )
        if self.goal is not None:
            gx, gy, gyaw, tol = self.goal
            ents.append(
                m.SceneEntity(
                    timestamp=_ts(t_ns),
                    frame_id="world",
                    id="goal",
                    arrows=[
                        m.ArrowPrimitive(
                            pose=_pose(gx, gy, 0.05, gyaw),
                            shaft_length=0.25,
                            shaft_diameter=0.04,
                            head_length=0.1,
                            head_diameter=0.1,
                            color=_color(_GOAL),
                        )
                    ],
                    lines=[_circle(gx, gy, tol, _GOAL)],
                    texts=[
                        m.TextPrimitive(
                            pose=_pose(gx, gy, 0.3),
                            billboard=True,
                            font_size=14.0,
                            text="goal",
                            scale_invariant=True,
                            color=_color(_GOAL),
                        )
                    ],
                )
            )
        root = m.FrameTransforms(transforms=[_tf(t_ns, "world", "odom")])
        return [Out("/scene/room", m.SceneUpdate(entities=ents), t_ns), Out("/tf", root, t_ns)]

    # ---- per topic ------------------------------------------------------------------------

    def _odometry(self, msg: Any, t: int) -> list[Out]:
        m = _m()
        _finite("pose", msg.x, msg.y, msg.yaw)
        self.pose = (msg.x, msg.y, msg.yaw)
        tf = m.FrameTransforms(
            transforms=[
                _tf(t, "world", "odom"),
                _tf(t, "odom", "base", (msg.x, msg.y, 0.0), _quat_yaw(msg.yaw)),
            ]
        )
        colour = (0.9, 0.2, 0.2, 0.85) if msg.degraded else _ROBOT
        robot = m.SceneUpdate(entities=[self._footprint(t, "base", "robot", colour)])
        return [Out("/tf", tf, t), Out("/scene/robot", robot, t)]

    def _footprint(self, t: int, frame: str, eid: str, colour: tuple[float, float, float, float]) -> Any:
        m = _m()
        h = 0.28  # the base height reference [m]; the box spans the floor to it
        return m.SceneEntity(
            timestamp=_ts(t),
            frame_id=frame,
            id=eid,
            frame_locked=True,
            cubes=[
                m.CubePrimitive(
                    pose=_pose(0.0, 0.0, h / 2),
                    size=m.Vector3(x=FOOTPRINT.length, y=FOOTPRINT.width, z=h),
                    color=_color(colour),
                )
            ],
            arrows=[
                m.ArrowPrimitive(
                    pose=_pose(0.0, 0.0, h + 0.02),
                    shaft_length=0.25,
                    shaft_diameter=0.03,
                    head_length=0.1,
                    head_diameter=0.07,
                    color=_color((colour[0], colour[1], colour[2], 1.0)),
                )
            ],
        )

    def _sim_truth(self, msg: Any, t: int) -> list[Out]:
        if not self._truth.due(t):
            return []
        m = _m()
        _finite("position", msg.position, msg.quat)
        tf = m.FrameTransforms(
            transforms=[_tf(t, "world", "truth", (msg.position[0], msg.position[1], 0.0), _quat_yaw(float(msg.yaw)))]
        )
        # 1e6 means "nothing there" (no obstacles, no walls): such a key is left out, not plotted
        clear = {
            k: float(v)
            for k, v in (
                ("footprint_obstacle_m", msg.footprint_clearance),
                ("footprint_wall_m", msg.footprint_wall_clearance),
                ("centre_to_surface_m", msg.min_obstacle_clearance),
            )
            if abs(v) < 1e5
        }
        if self.min_barrier is not None:
            clear["min_barrier_m"] = self.min_barrier
        robot = m.SceneUpdate(entities=[self._footprint(t, "truth", "truth", _TRUTH)])
        return [Out("/tf/truth", tf, t), Out("/scene/robot", robot, t), Out("/plot/clearance", clear, t)]

    def _low_state(self, msg: Any, t: int) -> list[Out]:
        if not self._legs.due(t):
            return []
        q = np.asarray(msg.q, dtype=float)
        if q.shape != (12,) or not np.all(np.isfinite(q)):
            raise ViewerInputError(f"low_state.q: expected 12 finite joint angles, got {q.tolist()}")
        m = _m()
        tfs = [_tf(t, "base", "body", (0.0, 0.0, _STANDING_HEIGHT))]
        for (parent, child, pos, axis), angle in zip(_LEG_JOINTS, q, strict=True):
            sn = math.sin(0.5 * angle)  # the rotation by the joint angle about the joint's axis
            quat = m.Quaternion(x=axis[0] * sn, y=axis[1] * sn, z=axis[2] * sn, w=math.cos(0.5 * angle))
            tfs.append(_tf(t, parent, child, pos, quat))
        tfs += [_tf(t, calf, foot, pos) for calf, foot, pos in _FEET]
        return [Out("/tf/legs", m.FrameTransforms(transforms=tfs), t)]

    def _lidar_scan(self, msg: Any, t: int) -> list[Out]:
        if not self._lidar.due(t):
            return []
        m = _m()
        pts = np.asarray(msg.points, dtype="<f4").reshape(-1, 3)
        s = np.asarray(msg.sensor_in_base, dtype=float)
        _finite("sensor_in_base", s)
        inten = np.asarray(msg.intensity, dtype="<f4")
        fields = [
            m.PackedElementField(name="x", offset=0, type=m.PackedElementFieldNumericType.Float32),
            m.PackedElementField(name="y", offset=4, type=m.PackedElementFieldNumericType.Float32),
            m.PackedElementField(name="z", offset=8, type=m.PackedElementFieldNumericType.Float32),
        ]
        if inten.shape == (pts.shape[0],) and pts.shape[0] > 0:
            fields.append(
                m.PackedElementField(name="intensity", offset=12, type=m.PackedElementFieldNumericType.Float32)
            )
            data = np.column_stack([pts, inten]).astype("<f4").tobytes()
            stride = 16
        else:
            data = np.ascontiguousarray(pts).tobytes()
            stride = 12
        pose = m.Pose(
            position=m.Vector3(x=s[0], y=s[1], z=s[2]),
            orientation=m.Quaternion(w=s[3], x=s[4], y=s[5], z=s[6]),
        )
        cloud = m.PointCloud(
            timestamp=_ts(t), frame_id="base", pose=pose, point_stride=stride, fields=fields, data=data
        )
        return [Out("/lidar", cloud, t)]

    def _obstacles(self, msg: Any, t: int) -> list[Out]:
        m = _m()
        c = np.asarray(msg.centres, float).reshape(-1, 2)
        r = np.asarray(msg.radii, float).reshape(-1)
        walls = np.asarray(msg.walls, float).reshape(-1, 4)
        _finite("centres", c, r, walls)
        oh = self.scenario.world.obstacle_height if self.scenario is not None else 1.0
        cyl = [
            m.CylinderPrimitive(
                pose=_pose(x, y, oh / 2 + 0.01),
                size=m.Vector3(x=2 * rr, y=2 * rr, z=oh + 0.02),
                bottom_scale=1.0,
                top_scale=1.0,
                color=_color(_DETECTED),
            )
            for (x, y), rr in zip(c, r, strict=False)
        ]
        lines = [_circle(float(x), float(y), self.d_th, _DETECTED, z=0.03) for x, y in c]
        if len(walls):
            lines.append(
                m.LinePrimitive(
                    type=m.LinePrimitiveLineType.LineList,
                    thickness=0.06,
                    points=[m.Point3(x=float(v[0]), y=float(v[1]), z=0.05) for w in walls for v in (w[:2], w[2:])],
                    color=_color(_WALL_DET),
                    pose=_pose(0, 0),
                )
            )
        texts = [
            m.TextPrimitive(
                pose=_pose(float(x), float(y), oh + 0.15),
                billboard=True,
                font_size=12.0,
                scale_invariant=True,
                text=f"#{int(i)}",
                color=_color(_DETECTED),
            )
            for (x, y), i in zip(c, np.asarray(msg.ids).reshape(-1), strict=False)
        ]
        frame = msg.frame or "odom"
        ent = m.SceneEntity(timestamp=_ts(t), frame_id=frame, id="detected", cylinders=cyl, lines=lines, texts=texts)
        return [Out("/scene/obstacles", m.SceneUpdate(entities=[ent]), t)]

    def _status(self, msg: Any, t: int) -> list[Out]:
        m = _m()
        path = np.asarray(msg.predicted_path, float).reshape(-1, 3)
        _finite("predicted_path", path, msg.u_h_pred, msg.theta_hat)
        self.lam = float(msg.lam)
        self.min_barrier = float(msg.min_barrier)
        out: list[Out] = []
        human = self._human_path(np.asarray(msg.u_h_pred, float), max(len(path) - 1, 1))
        poses_r = [_pose(p[0], p[1], 0.05, p[2]) for p in path]
        out.append(Out("/planner/path", m.PosesInFrame(timestamp=_ts(t), frame_id="odom", poses=poses_r), t))
        if human is not None:
            poses_h = [_pose(p[0], p[1], 0.05, p[2]) for p in human]
            out.append(Out("/planner/human_path", m.PosesInFrame(timestamp=_ts(t), frame_id="odom", poses=poses_h), t))
        lines = []
        if len(path):
            lines.append(
                m.LinePrimitive(
                    type=m.LinePrimitiveLineType.LineStrip,
                    thickness=0.04,
                    points=[m.Point3(x=p[0], y=p[1], z=0.05) for p in path],
                    color=_color(_PATH_R),
                    pose=_pose(0, 0),
                )
            )
        if human is not None:
            lines.append(
                m.LinePrimitive(
                    type=m.LinePrimitiveLineType.LineStrip,
                    thickness=0.03,
                    points=[m.Point3(x=p[0], y=p[1], z=0.06) for p in human],
                    color=_color(_PATH_H),
                    pose=_pose(0, 0),
                )
            )
        ent = m.SceneEntity(timestamp=_ts(t), frame_id="odom", id="plan", lines=lines)
        out.append(Out("/scene/plan", m.SceneUpdate(entities=[ent]), t))
        th = [float(v) for v in msg.theta_hat]
        out.append(
            Out(
                "/plot/planner",
                {
                    "theta_hat": th,
                    "lambda": float(msg.lam),
                    "solve_ms": float(msg.solve_ms),
                    "iterations": int(msg.iterations),
                    "max_slack": float(msg.max_slack),
                    "min_barrier_m": float(msg.min_barrier),
                    "failed_solves": int(msg.failed_solves),
                    "adapting": bool(msg.adapting),
                    "idle": bool(msg.idle),
                    "mode": msg.mode,
                    "solver_status": msg.solver_status,
                },
                t,
            )
        )
        return out

    def _human_path(self, u_h: Any, n: int) -> Any:
        """The predicted human action u^H_{t|t} held over ``n`` steps of T_s from the current pose."""
        if self.pose is None:
            return None
        x, y, yaw = self.pose
        v, om = float(u_h[0]), float(u_h[1])
        pts = [(x, y, yaw)]
        for _ in range(n):
            x, y, yaw = x + HUMAN_TS * v * math.cos(yaw), y + HUMAN_TS * v * math.sin(yaw), yaw + HUMAN_TS * om
            pts.append((x, y, yaw))
        return np.array(pts)

    def _teleop(self, msg: Any, t: int) -> list[Out]:
        _finite("command", msg.v, msg.omega)
        self.operator = (float(msg.v), float(msg.omega), bool(msg.deadman))
        return self._commands(t)

    def _cmd_vel(self, msg: Any, t: int) -> list[Out]:
        _finite("command", msg.v, msg.omega)
        self.blended = (float(msg.v), float(msg.omega), msg.mode)
        return self._commands(t)

    def _safe_cmd(self, msg: Any, t: int) -> list[Out]:
        _finite("command", msg.v, msg.omega)
        self.safe = (float(msg.v), float(msg.omega))
        return self._commands(t)

    def _commands(self, t: int) -> list[Out]:
        if not self._cmds.due(t):
            return []
        m = _m()
        arrows = []
        plot: dict[str, Any] = {}
        for cmd, colour, z, name in (
            (self.operator, _OPERATOR, 0.40, "operator"),
            (self.blended, _BLENDED, 0.45, "blended"),
            (self.safe, _SAFE, 0.50, "safe"),
        ):
            if cmd is None:
                continue
            v, om = cmd[0], cmd[1]
            plot[f"{name}_v"], plot[f"{name}_omega"] = v, om
            yaw = om * ARROW_LOOKAHEAD_S + (math.pi if v < 0 else 0.0)
            arrows.append(
                m.ArrowPrimitive(
                    pose=_pose(0.0, 0.0, z, yaw),
                    shaft_length=max(abs(v), 0.02),
                    shaft_diameter=0.03,
                    head_length=0.08,
                    head_diameter=0.07,
                    color=_color(colour),
                )
            )
        words = []
        if self.operator is not None:
            plot["deadman"] = self.operator[2]
            words.append(
                f"operator {self.operator[0]:+.2f} m/s {self.operator[1]:+.2f} rad/s"
                + ("" if self.operator[2] else " (no deadman)")
            )
        if self.blended is not None:
            plot["mode"] = self.blended[2]
            words.append(f"blended {self.blended[0]:+.2f} m/s {self.blended[1]:+.2f} rad/s, mode {self.blended[2]}")
        if self.lam is not None:
            plot["lambda"] = self.lam
            words.append(f"lambda {self.lam:.2f}")
        text = m.TextPrimitive(
            pose=_pose(0.0, 0.0, 0.8),
            billboard=True,
            font_size=13.0,
            scale_invariant=True,
            text="\n".join(words),
            color=_color((1.0, 1.0, 1.0, 1.0)),
        )
        ent = m.SceneEntity(
            timestamp=_ts(t), frame_id="base", id="commands", frame_locked=True, arrows=arrows, texts=[text]
        )
        return [Out("/scene/commands", m.SceneUpdate(entities=[ent]), t), Out("/plot/commands", plot, t)]

    def _goal(self, msg: Any, t: int) -> list[Out]:
        _finite("goal", msg.x, msg.y, msg.yaw, msg.tolerance)
        self.goal = (float(msg.x), float(msg.y), float(msg.yaw), float(msg.tolerance))
        return [o for o in self.room(t) if o.channel == "/scene/room"]

    def _health(self, msg: Any, t: int) -> list[Out]:
        if self.misses.get(msg.service) == msg.deadline_misses:
            return []
        self.misses[msg.service] = int(msg.deadline_misses)
        return [Out("/plot/misses", {"total": sum(self.misses.values()), **dict(sorted(self.misses.items()))}, t)]
