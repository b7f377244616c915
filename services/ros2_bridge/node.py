"""ROS 2 bridge node: the stack's state out as ROS 2 topics, ROS 2 operator inputs and goals in.

Out (DDS, ROS 2 names and types): ``/odom``, ``/tf``, ``/tf_static``, ``/scan``,
``/planner/path``, ``/planner/status``, ``/obstacles``, ``/clock``. In: ``/goal_pose`` ->
``mission/goal``; with ``--operator-input true`` (``tandem up --ros2 --operator ros2``)
``/cmd_vel`` and ``/joy`` -> ``teleop/command`` at 50 Hz, under teleop's deadman and
staleness rules (:mod:`.core.operator`). Every ROS input is checked (:mod:`.core.convert`);
a refused one is logged with its reason, counted in health (bad messages, and per topic in
the detail) and, for an operator input, releases the deadman at once.

DDS I/O happens inside the release (``step``): samples are taken without waiting and written
to keep-last histories, so the bridge never blocks on a ROS 2 peer.
"""

from __future__ import annotations

import ipaddress
import math
import re
import time
from dataclasses import dataclass
from typing import Any

from services.runtime import Node, RuntimeConfig
from shared_msgs import Header, MissionGoal, TeleopCommand, topics

from .core import (
    Frames,
    RosInputError,
    RosOperator,
    cloud_payload,
    goal_from_pose,
    joy_to_state,
    lidar_static_tf,
    lidar_to_cloud,
    obstacles_to_markers,
    odometry_tf,
    odometry_to_ros,
    path_to_ros,
    status_to_ros,
    twist_to_command,
)
from .core.convert import clock_to_ros
from .dds import IN_TOPICS, OUT_TOPICS, DdsConfig, RosLink

__all__ = ["Ros2BridgeConfig", "Ros2BridgeNode", "RosInputError"]


@dataclass
class Ros2BridgeConfig:
    rate_hz: float = 50.0  # releases: inputs taken, teleop/command, /clock [Hz]
    scenario: str = ""  # scenario file: the floor a /goal_pose must lie on, the goal tolerance
    domain_id: int = 0  # ROS_DOMAIN_ID of the ROS 2 machines
    interface: str = ""  # network interface for DDS ("" = Cyclone's choice)
    peers: str = ""  # extra unicast discovery peers, comma separated IP addresses
    loopback: bool = False  # DDS on 127.0.0.1 only (tests, one machine)
    operator_input: bool = False  # /cmd_vel and /joy drive teleop/command (the stack's teleop is then not run)
    goal_input: bool = True  # /goal_pose sets mission/goal
    v_max: float = 0.4  # [m/s] the planner's box: a Twist beyond it is refused
    omega_max: float = 0.8  # [rad/s]
    hold_s: float = 0.5  # an operator input older than this is none: deadman released [s]
    joy_axis_v: int = 1  # /joy axes index: forward velocity (+1 forward)
    joy_axis_omega: int = 3  # /joy axes index: yaw rate (+1 counter-clockwise)
    joy_button_deadman: int = 4  # /joy buttons index: held to command
    joy_button_estop: int = 1  # latches the e-stop
    joy_button_reset: int = 9  # releases a latched e-stop
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    lidar_frame: str = "lidar"
    obstacle_height: float = 0.5  # height of the obstacle markers [m]

    def validate(self) -> None:
        if not self.rate_hz > 0:
            raise RosInputError(f"rate_hz: must be positive, got {self.rate_hz!r}")
        if not 0 <= self.domain_id <= 232:
            raise RosInputError(f"domain_id: a ROS domain id is in 0..232, got {self.domain_id!r}")
        for k in ("v_max", "omega_max", "hold_s", "obstacle_height"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise RosInputError(f"{k}: must be a positive number, got {v!r}")
        if self.interface and not re.fullmatch(r"[A-Za-z0-9_.:@-]{1,64}", self.interface):
            raise RosInputError(f"interface: {self.interface!r} is not a network interface name (see ip link)")
        for p in (x.strip() for x in self.peers.split(",") if x.strip()):
            try:
                ipaddress.ip_address(p)
            except ValueError:
                raise RosInputError(f"peers: {p!r} is not an IP address (peers: comma-separated addresses)") from None
        for k in ("joy_axis_v", "joy_axis_omega", "joy_button_deadman", "joy_button_estop", "joy_button_reset"):
            if not 0 <= getattr(self, k) < 128:
                raise RosInputError(f"{k}: an index in 0..127, got {getattr(self, k)!r}")


def _open_link(dds: DdsConfig, inputs: dict[str, tuple[type, str]]) -> RosLink:
    try:
        return RosLink(dds, OUT_TOPICS, inputs)
    except Exception as exc:  # cyclonedds raises DDSException without saying which setting
        where = f"interface {dds.interface!r}" if dds.interface else "Cyclone's default interface"
        raise RosInputError(
            f"DDS did not start on ROS domain {dds.domain_id} ({where}, peers {list(dds.peers) or 'none'}, "
            f"loopback {dds.loopback}): {exc}. Check --interface (ip link) and --peers"
        ) from None


class Ros2BridgeNode(Node):
    SERVICE = "ros2_bridge"

    def __init__(self, cfg: Ros2BridgeConfig, rt: RuntimeConfig, link: RosLink | None = None):
        cfg.validate()
        super().__init__(rt, name="ros2_bridge", rate_hz=cfg.rate_hz)
        self.cfg = cfg
        self.frames = Frames(cfg.odom_frame, cfg.base_frame, cfg.lidar_frame)
        self.bounds: tuple[float, float] | None = None
        self.goal_tolerance = 0.25
        if cfg.scenario:
            from services.common.scenario import load_scenario

            sc = load_scenario(cfg.scenario)
            self.bounds = (float(sc.world.size[0]), float(sc.world.size[1]))
            self.goal_tolerance = float(sc.goal.tolerance)
        self.teleop_out = self.publisher(topics.TELEOP_COMMAND)
        self.goal_out = self.publisher(topics.MISSION_GOAL)
        self.odom_in = self.queue(topics.ODOMETRY)
        self.obstacles_in = self.queue(topics.OBSTACLES)
        self.lidar_in = self.queue(topics.LIDAR)
        self.status_in = self.queue(topics.PLANNER_STATUS)
        from services.teleop.core import JoystickMapping

        mapping = JoystickMapping(
            axis_v=cfg.joy_axis_v,
            axis_omega=cfg.joy_axis_omega,
            invert_v=False,
            invert_omega=False,
            button_deadman=cfg.joy_button_deadman,
            button_estop=cfg.joy_button_estop,
            button_reset=cfg.joy_button_reset,
        )
        self.operator = RosOperator(cfg.v_max, cfg.omega_max, cfg.hold_s, mapping)
        inputs = {}
        if cfg.operator_input:
            inputs.update({k: IN_TOPICS[k] for k in ("/cmd_vel", "/joy")})
        if cfg.goal_input:
            inputs["/goal_pose"] = IN_TOPICS["/goal_pose"]
        dds = DdsConfig(
            cfg.domain_id, cfg.interface, cfg.loopback, tuple(p.strip() for p in cfg.peers.split(",") if p.strip())
        )
        self.link = link if link is not None else _open_link(dds, inputs)
        self.accepted: dict[str, int] = {k: 0 for k in inputs}
        self.rejected: dict[str, int] = {k: 0 for k in inputs}
        self.last_rejection = ""
        self.stale_on_take: dict[str, int] = {}  # samples already older than hold_s when taken (late, or a clock ahead)
        self._prev_odom: Any = None
        self._odom_quality = ""
        self._static_tf: tuple[float, ...] | None = None
        self._cmd: tuple[float, float, bool, bool, str] = (0.0, 0.0, False, False, "ros2")
        self.goals_sent = 0

    # ---- in -------------------------------------------------------------------------------

    def _reject(self, topic: str, why: str) -> None:
        self.rejected[topic] += 1
        self.last_rejection = why
        self._count_bad(topic, why)

    def _take(self, topic: str, now_s: float) -> list[tuple[Any, float]]:
        """The samples of a ROS input decoded with its type, each with its time [s, wall clock]: the
        earlier of its source timestamp and now, so that a sample the bridge takes late (a starved
        release) is not younger than it is. A payload that does not decode is refused."""
        typ = self.link.types[topic]
        out = []
        for raw, src_ns in self.link.take_raw(topic):
            t = min(now_s, src_ns / 1e9) if src_ns > 0 else now_s
            if now_s - t > self.cfg.hold_s:
                self.stale_on_take[topic] = self.stale_on_take.get(topic, 0) + 1
            try:
                out.append((typ.deserialize(raw), t))  # type: ignore[attr-defined]
            except Exception as exc:  # the binding's decoder raises anything on a malformed payload
                self._reject(topic, f"{topic}: {len(raw)}-byte payload is not a {typ.__name__.rstrip('_')}: {exc}")
        return out

    def _ros_inputs(self, now_s: float) -> None:
        if "/cmd_vel" in self.link.readers:
            for tw, t in self._take("/cmd_vel", now_s):
                try:
                    v, w = twist_to_command(tw, self.cfg.v_max, self.cfg.omega_max)
                except RosInputError as exc:
                    self.operator.drop_twist()
                    self._reject("/cmd_vel", str(exc))
                    continue
                self.operator.on_twist(v, w, t)
                self.accepted["/cmd_vel"] += 1
        if "/joy" in self.link.readers:
            for j, t in self._take("/joy", now_s):
                try:
                    axes, buttons = joy_to_state(j)
                except RosInputError as exc:
                    self.operator.drop_joy()
                    self._reject("/joy", str(exc))
                    continue
                self.operator.on_joy(axes, buttons, t)
                self.accepted["/joy"] += 1
        if "/goal_pose" in self.link.readers:
            for p, _t in self._take("/goal_pose", now_s):
                try:
                    x, y, yaw = goal_from_pose(p, self.frames, self.bounds)
                except RosInputError as exc:
                    self._reject("/goal_pose", str(exc))
                    continue
                self.goal_out.put(MissionGoal(header=Header(), x=x, y=y, yaw=yaw, tolerance=self.goal_tolerance))
                self.accepted["/goal_pose"] += 1
                self.goals_sent += 1
                self.log.info("goal from /goal_pose: (%.3f, %.3f, %.3f)", x, y, yaw)

    # ---- out ------------------------------------------------------------------------------

    def _ros_outputs(self, t_ns: int) -> None:
        for o in self.odom_in.drain():
            self.link.write("/odom", odometry_to_ros(o, self._prev_odom, self.frames))
            self.link.write("/tf", odometry_tf(o, self.frames))
            self._prev_odom = o
            self._odom_quality = (o.quality or "degraded") if o.degraded else ""
        for sc in self.lidar_in.drain():
            pose = tuple(float(v) for v in sc.sensor_in_base)
            if pose != self._static_tf:
                self.link.write("/tf_static", lidar_static_tf(sc.sensor_in_base, int(sc.header.stamp_ns), self.frames))
                self._static_tf = pose
            self.link.write_raw("/scan", cloud_payload(lidar_to_cloud(sc, self.frames)))
        for st in self.status_in.drain():
            self.link.write("/planner/path", path_to_ros(st, self.frames))
            self.link.write("/planner/status", status_to_ros(st, self.rt.robot, self._odom_quality))
        for ob in self.obstacles_in.drain():
            self.link.write("/obstacles", obstacles_to_markers(ob, self.cfg.obstacle_height, self.frames))
        self.link.write("/clock", clock_to_ros(t_ns))

    def step(self, t_ns: int) -> None:
        now_s = time.time()  # wall clock: the DDS source timestamps are the writers' wall clocks
        self._ros_inputs(now_s)
        if self.cfg.operator_input:
            self._cmd = self.operator.command(now_s)
            v, w, deadman, estop, device = self._cmd
            self.teleop_out.put(
                TeleopCommand(header=Header(), v=v, omega=w, deadman=deadman, estop=estop, device=device)
            )
        self._ros_outputs(t_ns)

    def on_stop(self) -> None:
        self.link.close()

    def health_detail(self) -> dict[str, Any]:
        v, w, deadman, estop, device = self._cmd
        return {
            "domain_id": self.cfg.domain_id,
            "operator_input": self.cfg.operator_input,
            "command": {"v": v, "omega": w, "deadman": deadman, "estop": estop, "device": device},
            "accepted": dict(self.accepted),
            "rejected": dict(self.rejected),
            "last_rejection": self.last_rejection,
            "stale_on_take": dict(self.stale_on_take),
            "written": dict(self.link.written),
            "goals_sent": self.goals_sent,
        }
