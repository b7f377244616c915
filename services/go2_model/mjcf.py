"""MJCF (MuJoCo XML) of the Go2, written from the parameter table, alone or in a scenario's lab.

The tree is ``base`` (free joint) -> per leg FR FL RR RL: ``<leg>_hip`` (abduction, x axis)
-> ``<leg>_thigh`` (hip pitch, y) -> ``<leg>_calf`` (knee, y) with a foot sphere. Joint and
actuator order is the wire order (Unitree FR FL RR RL x (hip, thigh, calf)); ``qpos[7:]``,
``qvel[6:]`` and ``ctrl`` are therefore in wire order with no remapping.

Geom groups: 0 = the lab (floor, obstacles, walls), 1 = robot collision, 2 = robot visual
extras. The LiDAR casts against group 0 only, so the robot never sees itself. Robot geoms
have ``contype=1 conaffinity=0`` (no self-collision) and collide with the lab (1/1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.common.geometry import yaw_quat

from .params import LEGS, Go2ModelError, Go2Params, load_params

__all__ = [
    "LidarMount",
    "PhysicsOptions",
    "robot_mjcf",
    "lab_mjcf",
    "GEOM_GROUP_LAB",
    "GEOM_GROUP_ROBOT",
    "LIDAR_SITE",
    "IMU_SITE",
    "FOOT_SITES",
    "OBSTACLE_PREFIX",
    "WALL_PREFIX",
]

GEOM_GROUP_LAB = 0
GEOM_GROUP_ROBOT = 1
LIDAR_SITE = "lidar"
IMU_SITE = "imu"
FOOT_SITES = tuple(f"{leg}_foot" for leg in LEGS)
OBSTACLE_PREFIX = "obstacle_"
WALL_PREFIX = "wall_"


@dataclass(frozen=True)
class LidarMount:
    """Pose of the L1 LiDAR in the base frame.

    Default: Unitree's Go2 description (the L1 under the chin of the head, mounted upside
    down and pitched 15 deg forward: its 360 x 90 deg dome looks down and ahead).
    """

    pos: tuple[float, float, float] = (0.28945, 0.0, -0.046825)  # [m]
    rpy: tuple[float, float, float] = (0.0, 2.8782, 0.0)  # roll, pitch, yaw [rad] (fixed axes)

    def quat(self) -> np.ndarray:
        """(w, x, y, z) of the mount rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
        r, p, y = self.rpy
        cr, sr, cp, sp, cy, sy = (
            math.cos(r / 2),
            math.sin(r / 2),
            math.cos(p / 2),
            math.sin(p / 2),
            math.cos(y / 2),
            math.sin(y / 2),
        )
        return np.array(
            [
                cr * cp * cy + sr * sp * sy,
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
            ]
        )


@dataclass(frozen=True)
class PhysicsOptions:
    """MuJoCo ``<option>``: dt <= 1 ms (the Go2's 1 kHz joint law) and elliptic cones."""

    timestep: float = 0.001  # [s]
    impratio: float = 100.0  # as the MuJoCo Menagerie Go2 (sticky elliptic friction)
    integrator: str = "implicitfast"

    def __post_init__(self) -> None:
        if not 0.0 < self.timestep <= 0.001:
            raise Go2ModelError(f"PhysicsOptions.timestep: must lie in (0, 0.001] s, got {self.timestep}")
        if self.integrator not in ("Euler", "implicit", "implicitfast", "RK4"):
            raise Go2ModelError(
                f"PhysicsOptions.integrator: {self.integrator!r} is not one of Euler, implicit, implicitfast, RK4"
            )


def _f(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _unit_quat(q) -> tuple[float, ...]:
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return tuple(q)


def _body_xml(p: Go2Params, leg_i: int, indent: str) -> str:
    leg = p.legs[leg_i]
    sy = -1.0 if leg.name[1] == "R" else 1.0
    hip, thigh, calf = leg.bodies
    r = p.foot_radius
    out = []
    i = indent
    for depth, b in enumerate(leg.bodies):
        pad = i + "  " * depth
        out.append(f'{pad}<body name="{b.name}" pos="{_f(b.pos)}">')
        out.append(
            f'{pad}  <inertial pos="{_f(b.com)}" quat="{_f(_unit_quat(b.inertia_quat))}" mass="{b.mass!r}" diaginertia="{_f(b.inertia_diag)}"/>'
        )
        out.append(
            f'{pad}  <joint name="{b.joint}" type="hinge" axis="{_f(b.axis)}" range="{_f(b.range)}"'
            f' actuatorfrcrange="{-b.torque_limit!r} {b.torque_limit!r}"/>'
        )
        if b is hip:
            out.append(
                f'{pad}  <geom name="{b.name}_col" class="robot" type="cylinder" size="0.046 0.02" pos="0 {0.08 * sy!r} 0" quat="0.70710678 0.70710678 0 0"/>'
            )
        elif b is thigh:
            out.append(
                f'{pad}  <geom name="{b.name}_col" class="robot" type="capsule" size="0.02" fromto="0 0 -0.03 0 0 -0.17"/>'
            )
        else:
            fp = leg.foot_pos
            out.append(
                f'{pad}  <geom name="{b.name}_col" class="robot" type="capsule" size="0.012" fromto="0.008 0 -0.03 {fp[0]!r} 0 {fp[2] + 0.035!r}"/>'
            )
            out.append(f'{pad}  <geom name="{leg.name}_foot" class="foot" type="sphere" size="{r!r}" pos="{_f(fp)}"/>')
            out.append(f'{pad}  <site name="{leg.name}_foot" pos="{_f(fp)}" size="{r + 0.003!r}" group="3"/>')
    for depth in reversed(range(3)):
        out.append(i + "  " * depth + "</body>")
    return "\n".join(out)


def _robot_body(p: Go2Params, base_pos, base_quat, lidar: LidarMount) -> str:
    hx, hy, hz = p.base_box_half_extents
    lines = [
        f'    <body name="base" pos="{_f(base_pos)}" quat="{_f(base_quat)}">',
        '      <freejoint name="root"/>',
        f'      <inertial pos="{_f(p.base_com)}" quat="{_f(_unit_quat(p.base_inertia_quat))}" mass="{p.base_mass!r}" diaginertia="{_f(p.base_inertia_diag)}"/>',
        f'      <geom name="base_col" class="robot" type="box" size="{hx!r} {hy!r} {hz!r}"/>',
        f'      <geom name="head_col" class="robot" type="box" size="0.04 0.06 0.04" pos="{hx + 0.03!r} 0 0.02"/>',
        f'      <site name="{IMU_SITE}" pos="{_f(p.imu_site)}" size="0.01" group="3"/>',
        f'      <site name="{LIDAR_SITE}" pos="{_f(lidar.pos)}" quat="{_f(lidar.quat())}" size="0.02" group="3"/>',
    ]
    for k in range(4):
        lines.append(_body_xml(p, k, "      "))
    lines.append("    </body>")
    return "\n".join(lines)


def _home_qpos(p: Go2Params, base_pos, base_quat) -> np.ndarray:
    return np.concatenate([base_pos, base_quat, np.tile(p.home_leg_angles, 4)])


def _document(p: Go2Params, world: str, base_pos, base_quat, lidar: LidarMount, phys: PhysicsOptions, name: str) -> str:
    acts = "\n".join(
        f'    <motor name="{b.name}" joint="{b.joint}" ctrlrange="{-b.torque_limit!r} {b.torque_limit!r}"/>'
        for leg in p.legs
        for b in leg.bodies
    )
    touch = "\n".join(f'    <touch name="{s}_touch" site="{s}"/>' for s in FOOT_SITES)
    home = _home_qpos(p, base_pos, base_quat)
    return f"""<mujoco model="{name}">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="{phys.timestep!r}" cone="elliptic" impratio="{phys.impratio!r}" integrator="{phys.integrator}"/>
  <default>
    <joint damping="{p.joint_damping!r}" armature="{p.joint_armature!r}" frictionloss="{p.joint_frictionloss!r}"/>
    <default class="robot">
      <geom group="{GEOM_GROUP_ROBOT}" contype="1" conaffinity="0" condim="3" rgba="0.3 0.3 0.35 1"/>
      <default class="foot">
        <geom friction="{p.foot_friction!r} 0.02 0.01" condim="3" priority="1" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
    <default class="lab">
      <geom group="{GEOM_GROUP_LAB}" contype="1" conaffinity="1" condim="3"/>
    </default>
  </default>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.55 0.55" rgb2="0.45 0.45 0.45" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
{world}
{_robot_body(p, base_pos, base_quat, lidar)}
  </worldbody>
  <actuator>
{acts}
  </actuator>
  <sensor>
    <framequat name="imu_quat" objtype="site" objname="{IMU_SITE}"/>
    <gyro name="imu_gyro" site="{IMU_SITE}"/>
    <accelerometer name="imu_acc" site="{IMU_SITE}"/>
{touch}
  </sensor>
  <keyframe>
    <key name="home" qpos="{_f(home)}" ctrl="{_f(np.zeros(12))}"/>
  </keyframe>
</mujoco>
"""


def robot_mjcf(
    floor: bool = True,
    base_height: float | None = None,
    lidar: LidarMount = LidarMount(),
    physics: PhysicsOptions = PhysicsOptions(),
    params: Go2Params | None = None,
) -> str:
    """The Go2 alone (optionally on an infinite floor), base at the origin, home keyframe.

    ``base_height`` [m] defaults to the table's home height (0.27 m). With ``floor=False``
    the document is exactly the robot tree (this is what Pinocchio reads).
    """
    p = params or load_params()
    h = p.home_base_height if base_height is None else float(base_height)
    world = '    <geom name="floor" class="lab" type="plane" size="0 0 0.05" material="grid"/>' if floor else ""
    return _document(p, world, np.array([0.0, 0.0, h]), yaw_quat(0.0), lidar, physics, "go2")


def lab_mjcf(
    scenario,
    base_height: float | None = None,
    lidar: LidarMount = LidarMount(),
    physics: PhysicsOptions = PhysicsOptions(),
    params: Go2Params | None = None,
    wall_thickness: float = 0.1,
) -> str:
    """The Go2 in a scenario's lab (``services.common.scenario.Scenario``).

    Floor; each obstacle a cylinder ``obstacle_<i>`` of ``world.obstacle_height``; unless
    ``world.walls`` is false, four walls ``wall_<i>`` of ``world.wall_height`` whose inner faces
    lie on the boundary of ``world.size`` (origin at a corner). The robot starts at
    ``robot.start`` (x, y, yaw) in the home pose.
    """
    p = params or load_params()
    w = scenario.world
    sx, sy = w.size
    h = p.home_base_height if base_height is None else float(base_height)
    g = [
        f'    <geom name="floor" class="lab" type="plane" pos="{sx / 2!r} {sy / 2!r} 0" size="{sx / 2 + 5!r} {sy / 2 + 5!r} 0.05" material="grid"/>'
    ]
    for i, o in enumerate(w.obstacles):
        g.append(
            f'    <geom name="{OBSTACLE_PREFIX}{i}" class="lab" type="cylinder" size="{o.r!r} {w.obstacle_height / 2!r}"'
            f' pos="{o.x!r} {o.y!r} {w.obstacle_height / 2!r}" rgba="0.8 0.4 0.1 1"/>'
        )
    if w.walls:
        t = wall_thickness / 2
        zh = w.wall_height / 2
        walls = [
            (sx / 2, -t, sx / 2 + 2 * t, t),
            (sx / 2, sy + t, sx / 2 + 2 * t, t),
            (-t, sy / 2, t, sy / 2 + 2 * t),
            (sx + t, sy / 2, t, sy / 2 + 2 * t),
        ]
        for i, (cx, cy, hx, hy) in enumerate(walls):
            g.append(
                f'    <geom name="{WALL_PREFIX}{i}" class="lab" type="box" size="{hx!r} {hy!r} {zh!r}" pos="{cx!r} {cy!r} {zh!r}" rgba="0.7 0.7 0.75 1"/>'
            )
    x, y, yaw = scenario.robot.start
    return _document(p, "\n".join(g), np.array([x, y, h]), yaw_quat(yaw), lidar, physics, f"go2-{scenario.name}")
