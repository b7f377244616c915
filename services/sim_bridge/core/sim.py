"""SimCore: the Go2 in the lab, one 2 ms tick at a time (pure: no Zenoh, no clocks, no sleeping).

``SimCore(scenario, cfg).step(low_cmd=None, cmd_vel=None) -> TickOutputs`` advances the
stack clock by one tick (``cfg.substeps`` physics steps, the Go2 law applied at each) and
returns the messages the bridge publishes at the new time: ``go2/low_state``,
``go2/base_state``, ``sim/truth`` and, at each frame boundary, ``go2/lidar``.
``outputs()`` gives the current tick's messages (at tick 0: the initial state). An
``observer(core, outputs)`` is called after every tick (an evaluation reading the physics).
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from services.common.geometry import quats_to_matrices, roll_pitch_of_quat, yaw_of_quat
from services.go2_model import (
    HOME_JOINT_ANGLES,
    LIDAR_SITE,
    OBSTACLE_PREFIX,
    WALL_PREFIX,
    PhysicsOptions,
    home_contact_height,
    lab_mjcf,
    load_params,
    robot_mjcf,
)
from services.go2_model.footprint import FOOTPRINT
from shared_msgs.codec import Header
from shared_msgs.go2 import BaseState, LidarScan, LowCmd, LowState
from shared_msgs.planner import CmdVel
from shared_msgs.sim import SimTruth

from .config import SimBridgeError, SimCfg, parse_cmd_schedule, parse_push_schedule, schedule_at
from .estimator import EstimatorNoise
from .kinematic import Unicycle
from .lidar import L1Lidar, LidarFrame, PoseTrack
from .lowlevel import LowLevelController

__all__ = ["SimCore", "TickOutputs", "TickObserver", "SOURCE"]

SOURCE = "sim_bridge"
_G = 9.81


@dataclass
class TickOutputs:
    """What the bridge publishes after one tick, all stamped ``t_ns``."""

    tick: int  # tick index k after the step; stack time = k * tick_ns
    t_ns: int  # [ns]
    low_state: LowState
    base_state: BaseState
    truth: SimTruth
    lidar: LidarScan | None = (
        None  # at frame ends (header.stamp_ns = frame end = t_ns; the frame started frame_period earlier)
    )
    lidar_frame: LidarFrame | None = None  # the same frame with evaluation extras
    lidar_ms: float = (
        0.0  # LiDAR casting done in this tick [ms] (a chunk, or the last chunk + assembly; bookkeeping only)
    )


TickObserver = Callable[["SimCore", TickOutputs], None]
"""Called after every tick with the core and the tick's outputs; reads, never steps the physics."""


def _mat2quat(r: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).reshape(-1))
    return q


class SimCore:
    """The robot as the stack sees it, as a pure stepping object.

    ``scenario``: a ``services.common.scenario.Scenario``, a path or name for ``load_scenario``, or
    None (the robot alone on a floor at the origin). Dynamic mode by default;
    ``cfg.kinematic.enabled`` makes the base the unicycle of eq. (3) driven by ``cmd_vel``.
    ``observer``: see :data:`TickObserver` (also settable later as ``core.observer``).
    """

    def __init__(self, scenario: Any = None, cfg: SimCfg | None = None, observer: TickObserver | None = None):
        cfg = cfg or SimCfg()
        if isinstance(scenario, (str, os.PathLike)):
            from services.common.scenario import load_scenario

            scenario = load_scenario(os.fspath(scenario))
        self.scenario = scenario
        self.cfg = cfg
        p = load_params()
        self.params = p
        self.kinematic = cfg.kinematic.enabled
        h_contact = home_contact_height()
        if self.kinematic:
            h0 = cfg.kinematic.base_height if cfg.kinematic.base_height > 0 else h_contact
        else:
            h0 = cfg.init_base_height if cfg.init_base_height > 0 else h_contact
        phys = PhysicsOptions(timestep=cfg.physics_dt)
        if scenario is None:
            xml = robot_mjcf(floor=True, base_height=h0, lidar=cfg.lidar_mount, physics=phys)
        else:
            xml = lab_mjcf(scenario, base_height=h0, lidar=cfg.lidar_mount, physics=phys)
        self.xml = xml
        self.m = mujoco.MjModel.from_xml_string(xml)
        self.d = mujoco.MjData(self.m)
        mujoco.mj_resetDataKeyframe(self.m, self.d, 0)
        mujoco.mj_forward(self.m, self.d)
        # views onto MjData's memory (valid for the life of self.d; saves a wrapper per access)
        self._qpos, self._qvel, self._ctrl, self._sdata = self.d.qpos, self.d.qvel, self.d.ctrl, self.d.sensordata
        self._q_base, self._q_quat, self._q_joint = self._qpos[0:3], self._qpos[3:7], self._qpos[7:]
        self._v_lin, self._v_ang, self._v_joint = self._qvel[0:3], self._qvel[3:6], self._qvel[6:]
        self.base_z0 = h0
        m = self.m
        self.tick = 0
        self.tick_ns = cfg.tick_ns
        self.substeps = cfg.substeps
        self._sens = {n: (m.sensor(n).adr[0], m.sensor(n).dim[0]) for n in ("imu_acc",)}
        self._touch_adr = np.array([m.sensor(f"{leg}_foot_touch").adr[0] for leg in ("FR", "FL", "RR", "RL")])
        names = [m.geom(i).name for i in range(m.ngeom)]
        robot = m.geom_bodyid > 0
        self._obst_geom = np.array([n.startswith(OBSTACLE_PREFIX) for n in names])
        self._wall_geom = np.array([n.startswith(WALL_PREFIX) for n in names])
        self._robot_geom = robot
        self._robot_set = set(np.flatnonzero(robot).tolist())
        self._obst_set = set(np.flatnonzero(self._obst_geom).tolist())
        self._wall_set = set(np.flatnonzero(self._wall_geom).tolist())
        self.obstacles = scenario.obstacles_array() if scenario is not None else np.zeros((0, 3))
        self._obstacle_rows = self.obstacles.tolist()  # (x, y, r) per cylinder, for the footprint at every tick
        self._room = scenario.world.size if scenario is not None else (1e6, 1e6)
        self._walls = bool(scenario is not None and scenario.world.walls)
        # farthest any robot geom reaches from the base origin, planar, with margin [m]
        self._reach = 0.75
        self.ll = LowLevelController(cfg.lowlevel, p.torque_limits, HOME_JOINT_ANGLES)
        self.noise = EstimatorNoise(cfg.estimator, cfg.tick_s, cfg.seed)
        self.lidar = L1Lidar(m, cfg.lidar, cfg.seed)
        self._still_lidar: L1Lidar | None = None  # lidar_frame_at's own scanner (leaves the stream alone)
        sid = m.site(LIDAR_SITE).id
        self._mount_pos = m.site_pos[sid].copy()
        self._mount_quat = m.site_quat[sid].copy()
        self._mount_R = quats_to_matrices(self._mount_quat[None])[0]
        self.sensor_in_base = np.concatenate([self._mount_pos, self._mount_quat])
        self.frame_ticks = int(round(cfg.lidar.frame_period / cfg.tick_s))
        n = self.frame_ticks + 1
        self._tr_t = np.zeros(n)
        self._tr_p = np.zeros((n, 3))
        self._tr_q = np.zeros((n, 4))
        self._record_pose(0)
        self._chunk_ticks = self.frame_ticks // cfg.lidar.chunks_per_frame
        self.lidar.begin_frame(0.0)
        self.lidar_frames = 0
        self.obstacle_contact_ticks = 0
        self.fell_latched = False
        self._digest = hashlib.sha256()
        self.uni: Unicycle | None = None
        if self.kinematic:
            x, y, yaw = scenario.robot.start if scenario is not None else (0.0, 0.0, 0.0)
            self.uni = Unicycle(x, y, yaw, cfg.kinematic.v_max, cfg.kinematic.omega_max)
        self._cmd_vel = (0.0, 0.0, False)
        self._schedule = parse_cmd_schedule(cfg.kinematic.cmd_schedule)
        self._cmd_vel_t = -np.inf
        self._cmd_vel_key: tuple[int, int, str] | None = None
        self._tau = np.zeros(12)
        self._pushes = parse_push_schedule(cfg.push)
        self._base_body = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, "base")
        self.pushes_applied = 0
        self.observer = observer
        self._out: TickOutputs | None = None  # the current tick's outputs, once computed

    # -- bookkeeping -------------------------------------------------------------------
    def _base_R(self) -> np.ndarray:
        r = np.empty(9)
        mujoco.mju_quat2Mat(r, self._q_quat)
        return r.reshape(3, 3)

    def sensor_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """LiDAR position (3,) and quaternion (4,) in the world from the current qpos."""
        rb = self._base_R()
        q = np.empty(4)
        mujoco.mju_mulQuat(q, self._q_quat, self._mount_quat)
        return self._q_base + rb @ self._mount_pos, q

    def _record_pose(self, tick: int) -> None:
        i = tick % self.frame_ticks if tick > 0 else 0
        if tick > 0 and i == 0:
            i = self.frame_ticks
        p, q = self.sensor_pose()
        self._tr_t[i] = tick * self.cfg.tick_s
        self._tr_p[i] = p
        self._tr_q[i] = q

    @property
    def t(self) -> float:
        """Current stack time [s]."""
        return self.tick * self.cfg.tick_s

    @property
    def t_ns(self) -> int:
        return self.tick * self.tick_ns

    # -- stepping ----------------------------------------------------------------------
    def step(self, low_cmd: LowCmd | None = None, cmd_vel: CmdVel | tuple[float, float] | None = None) -> TickOutputs:
        """Advance one tick. ``low_cmd``: the latest ``LowCmd`` (or None: none new);
        ``cmd_vel``: the latest ``CmdVel`` or a (v, omega) pair (kinematic mode only)."""
        t = self.t
        if low_cmd is not None:
            self.ll.offer(low_cmd, t)
        if self.kinematic:
            self._step_kinematic(cmd_vel, t)
        else:
            tg = self.ll.active(t)
            d, m = self.d, self.m
            if self._pushes:
                f = np.zeros(2)
                for t0, fx, fy, dur in self._pushes:
                    if t0 - 1e-9 <= t < t0 + dur - 1e-9:
                        f += (fx, fy)
                d.xfrc_applied[self._base_body, :2] = f
                self.pushes_applied += int(bool(f.any()))
            qj, vj, ctrl = self._q_joint, self._v_joint, self._ctrl
            for _ in range(self.substeps):
                tau = self.ll.torque(tg, qj, vj)
                ctrl[:] = tau
                mujoco.mj_step(m, d)
            self._tau = tau
        self.tick += 1
        self._record_pose(self.tick)
        out = self._outputs()
        self._out = out
        if self.cfg.lidar.enabled:
            j = self.tick % self.frame_ticks
            if j == 0 or j % self._chunk_ticks == 0:
                t0 = time.perf_counter()
                m = (j if j else self.frame_ticks) + 1  # ring entries of this frame so far
                track = PoseTrack(self._tr_t[:m], self._tr_p[:m], self._tr_q[:m])
                if j:
                    self.lidar.cast_until(self.d, track, self.t)
                    out.lidar_ms = (time.perf_counter() - t0) * 1e3
                else:
                    fr = self.lidar.end_frame(self.d, track)
                    out.lidar_frame = fr
                    out.lidar = LidarScan(
                        header=Header(stamp_ns=self.t_ns, source=SOURCE),
                        points=fr.points,
                        time_offsets=fr.time_offsets,
                        intensity=fr.intensity,
                        frame_period=fr.period,
                        sensor_in_base=self.sensor_in_base.copy(),
                    )
                    self._digest.update(fr.points.tobytes())
                    self.lidar_frames += 1
                    self._tr_t[0], self._tr_p[0], self._tr_q[0] = self._tr_t[-1], self._tr_p[-1], self._tr_q[-1]
                    self.lidar.begin_frame(self.t)
                    out.lidar_ms = (time.perf_counter() - t0) * 1e3
        if self.observer is not None:
            self.observer(self, out)
        return out

    def outputs(self) -> TickOutputs:
        """The messages of the current tick: what the last :meth:`step` returned, or at tick 0 the
        initial state. Computed once per tick (a tick's estimator and IMU noise are drawn once)."""
        if self._out is None:
            self._out = self._outputs()
        return self._out

    def _step_kinematic(self, cmd_vel: CmdVel | tuple[float, float] | None, t: float) -> None:
        if cmd_vel is not None:
            if isinstance(cmd_vel, (tuple, list)):
                self._cmd_vel = (float(cmd_vel[0]), float(cmd_vel[1]), False)
                self._cmd_vel_t = t
            else:
                h = cmd_vel.header
                key = (h.stamp_ns, h.seq, h.source)
                if key != self._cmd_vel_key:
                    self._cmd_vel_key = key
                    if math.isfinite(cmd_vel.v) and math.isfinite(cmd_vel.omega):
                        self._cmd_vel = (cmd_vel.v, cmd_vel.omega, bool(cmd_vel.stop))
                        self._cmd_vel_t = t
                    else:
                        self.ll.rejected += 1
                        self.ll.last_reject_reason = "cmd_vel: not finite"
        v, w, stop = self._cmd_vel
        if self._schedule:
            v, w = schedule_at(self._schedule, t)
        elif stop or t - self._cmd_vel_t > self.cfg.kinematic.cmd_timeout_s:
            v, w = 0.0, 0.0
        u = self.uni
        assert u is not None  # made with the core in kinematic mode
        u.step(v, w, self.cfg.tick_s)
        self.set_base_pose(u.x, u.y, u.yaw, v=u.v, omega=u.omega)
        self.ll.mode = "kinematic"

    def set_base_pose(self, x: float, y: float, yaw: float, v: float = 0.0, omega: float = 0.0) -> None:
        """Kinematic mode: put the base at (x, y, yaw) (a scripted path), legs in the home pose."""
        if not self.kinematic:
            raise SimBridgeError("set_base_pose: only in kinematic mode (cfg.kinematic.enabled = true), not dynamic")
        self._out = None  # the state moved: the current outputs are computed anew
        if self.uni is not None:
            self.uni.x, self.uni.y, self.uni.yaw, self.uni.v, self.uni.omega = x, y, yaw, v, omega
        d = self.d
        d.qpos[0:3] = (x, y, self.base_z0)
        d.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        d.qpos[7:] = HOME_JOINT_ANGLES
        d.qvel[:] = 0.0
        d.qvel[0:2] = (v * math.cos(yaw), v * math.sin(yaw))
        d.qvel[5] = omega
        mujoco.mj_kinematics(self.m, d)
        mujoco.mj_collision(self.m, d)

    # -- outputs -----------------------------------------------------------------------
    def _contacts(self, clearance: float, pos: np.ndarray) -> tuple[int, int]:
        n = self.d.ncon
        if n == 0:
            return 0, 0
        sx, sy = self._room
        wall_gap = min(pos[0], pos[1], sx - pos[0], sy - pos[1]) if self._walls else 1e6
        if clearance > self._reach and wall_gap > self._reach:
            return 0, 0  # nothing of the robot can touch an obstacle or a wall
        n_obs = n_wall = 0
        robot, obst, wall = self._robot_set, self._obst_set, self._wall_set
        for g1, g2 in self.d.contact.geom[:n].tolist():
            if g1 in robot or g2 in robot:
                if g1 in obst or g2 in obst:
                    n_obs += 1
                elif g1 in wall or g2 in wall:
                    n_wall += 1
        return n_obs, n_wall

    def _outputs(self) -> TickOutputs:
        t_ns = self.t_ns
        pos = self._q_base.copy()
        quat = self._q_quat.copy()
        lin_vel = self._v_lin.copy()
        ang_vel = self._v_ang.copy()
        if self.uni is not None:  # kinematic mode
            yaw = self.uni.yaw
            v, w = self.uni.v, self.uni.omega
            a_world = np.array([-v * w * math.sin(yaw), v * w * math.cos(yaw), _G])
            rb = self._base_R()
            acc = rb.T @ a_world
            foot = np.full(4, self.params.total_mass * _G / 4)
            tau = np.zeros(12)
        else:
            a, n = self._sens["imu_acc"]
            acc = self._sdata[a : a + n].copy()
            foot = self._sdata[self._touch_adr]
            tau = self._tau.copy()
        gyro, acc = self.noise.imu(ang_vel, acc)
        hdr = Header(stamp_ns=t_ns, source=SOURCE)
        low = LowState(
            header=hdr,
            q=self._q_joint.copy(),
            dq=self._v_joint.copy(),
            tau_est=tau,
            imu_quat=quat.copy(),
            gyro=gyro,
            accel=acc,
            foot_force=foot,
            tick=self.tick,
        )
        bp, bq, bv, bw = self.noise.base(pos, quat, lin_vel, ang_vel)
        base = BaseState(
            header=Header(stamp_ns=t_ns, source=SOURCE), position=bp, quat=bq, lin_vel=bv, ang_vel=bw, source="sim"
        )
        roll, pitch = roll_pitch_of_quat(quat)
        fell = bool(
            pos[2] < self.cfg.fall_height or abs(roll) > self.cfg.fall_angle or abs(pitch) > self.cfg.fall_angle
        )
        self.fell_latched |= fell
        if len(self.obstacles):
            dc = np.hypot(self.obstacles[:, 0] - pos[0], self.obstacles[:, 1] - pos[1])
            dmin = float(dc.min())
            clr = float((dc - self.obstacles[:, 2]).min())
        else:
            dmin = clr = 1e6
        n_obs, n_wall = self._contacts(clr, pos)
        yaw = yaw_of_quat(quat)
        fp = FOOTPRINT.clearance(pos[0], pos[1], yaw, self._obstacle_rows, self._room if self._walls else None)
        if n_obs:
            self.obstacle_contact_ticks += 1
        truth = SimTruth(
            header=Header(stamp_ns=t_ns, source=SOURCE),
            position=pos,
            quat=quat,
            lin_vel=lin_vel,
            ang_vel=ang_vel,
            yaw=yaw,
            min_obstacle_distance=dmin,
            obstacle_contacts=n_obs,
            obstacle_contacts_total=self.obstacle_contact_ticks,
            fell=fell,
            tick=self.tick,
            min_obstacle_clearance=clr,
            wall_contacts=n_wall,
            fell_latched=self.fell_latched,
            kinematic=self.kinematic,
            footprint_clearance=min(fp.obstacle, 1e6),
            footprint_wall_clearance=min(fp.wall, 1e6),
        )
        dg = self._digest
        dg.update(self.tick.to_bytes(8, "little"))
        dg.update(self._qpos.tobytes())
        dg.update(self._qvel.tobytes())
        dg.update(bp.tobytes())
        return TickOutputs(self.tick, t_ns, low, base, truth)

    # -- conveniences ------------------------------------------------------------------
    def truth_digest(self) -> str:
        """sha256 over every tick's qpos, qvel, base-state estimate and LiDAR points so far."""
        return self._digest.hexdigest()

    def lidar_frame_at(self, x: float, y: float, yaw: float, z: float | None = None) -> LidarFrame:
        """One frame from a base held still at (x, y, z, yaw) in the home pose (perception tests).

        Uses its own scanner (pattern and noise stream), so the simulation's frames are unchanged.
        """
        rz = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        zb = self.base_z0 if z is None else z
        p = np.array([x, y, zb]) + rz @ self._mount_pos
        q = _mat2quat(rz @ self._mount_R)
        if self._still_lidar is None:
            self._still_lidar = L1Lidar(self.m, self.cfg.lidar, self.cfg.seed + 7919)
        return self._still_lidar.scan(self.d, PoseTrack.static(p, q), self.t)

    def counters(self) -> dict[str, Any]:
        """Health detail: low-level mode and counters, LiDAR frames, contacts, falls."""
        c = self.ll.counters()
        c.update(
            {
                "tick": self.tick,
                "lidar_frames": self.lidar_frames,
                "obstacle_contact_ticks": self.obstacle_contact_ticks,
                "fell": self.fell_latched,
                "kinematic": self.kinematic,
                "push_ticks": self.pushes_applied,
            }
        )
        return c
