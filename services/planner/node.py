"""Planner node: odometry, obstacles, teleop command, goal in; planner/cmd_vel and
planner/status out at 10 Hz on the stack clock. The logic lives in core.supervisor
(topics and rates: services/planner/README.md)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from services.runtime import Node, RuntimeConfig
from shared_msgs import topics
from shared_msgs.codec import Header
from shared_msgs.perception import Obstacles
from shared_msgs.planner import CmdVel, PlannerStatus

from .core.config import PlannerConfig
from .core.models import FloatArray
from .core.supervisor import Decision, Inputs, PlannerSupervisor, SupervisorConfig
from .core.walls import room_walls

__all__ = ["PlannerNodeConfig", "PlannerNode"]


@dataclass
class PlannerNodeConfig:
    rate_hz: float = 10.0  # the paper's 10 Hz
    deadline_ms: float = 30.0  # outputs visible 30 ms after release (about the paper's solve time)
    scenario: str = ""  # optional scenario: its goal (until mission/goal arrives), its obstacles (until
    # perception publishes), and its [planner] lambda, theta0, w, d_th, gamma, horizon (mode: --planner-mode)
    # planner obstacles: perception's list | the scenario's map (the paper assumes known obstacle
    # positions) | both (map + detections farther than 0.3 m from every map cylinder)
    obstacle_source: Literal["perception", "scenario", "both"] = "both"
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)


class PlannerNode(Node):
    SERVICE = "planner"

    def __init__(self, cfg: PlannerNodeConfig, rt: RuntimeConfig) -> None:
        self.last_decision: Decision | None = None
        super().__init__(rt, name="planner", rate_hz=cfg.rate_hz, deadline_ms=cfg.deadline_ms)
        self.default_goal: tuple[float, float, float] | None = None
        self.default_obstacles: FloatArray | None = None
        self.default_walls: FloatArray | None = None  # the scenario room's walls (x1, y1, x2, y2) [m]
        if cfg.scenario:
            from services.common.scenario import load_scenario

            sc = load_scenario(cfg.scenario)
            self.default_goal = sc.goal.pose
            self.default_obstacles = sc.obstacles_array()
            if sc.world.walls:
                self.default_walls = room_walls(*sc.world.size[:2])
            pl = sc.planner
            cfg = replace(
                cfg,
                planner=replace(
                    cfg.planner,
                    lambda_=pl.lambda_,
                    theta0=pl.theta0,
                    w=pl.w,
                    d_th=pl.d_th,
                    gamma=pl.gamma,
                    horizon=pl.horizon,
                    profile=cfg.planner.profile if cfg.planner.profile != "tandem" else pl.profile,
                ),
            )
        self.cfg = cfg
        self.log.info("planner config: %s", cfg)
        self.core = PlannerSupervisor(cfg.planner, cfg.supervisor)
        self.odom = self.latest(topics.ODOMETRY, max_age_ms=cfg.supervisor.odom_max_age_ms)
        self.obstacles = self.latest(topics.OBSTACLES, max_age_ms=cfg.supervisor.obstacles_max_age_ms)
        self.teleop = self.latest(topics.TELEOP_COMMAND, max_age_ms=cfg.supervisor.teleop_max_age_ms)
        self.goal_in = self.latest(topics.MISSION_GOAL)
        self.out = self.publisher(topics.CMD_VEL)
        self.status = self.publisher(topics.PLANNER_STATUS)

    def step(self, t_ns: int) -> None:
        # read
        o, ob, tc, g = self.odom.get(), self.obstacles.get(), self.teleop.get(), self.goal_in.get()
        obs, obs_age = self._obstacles(ob)
        inp = Inputs(
            pose=None if o is None else (o.x, o.y, o.yaw),
            pose_age_ms=self.odom.age_ms(),
            obstacles=obs,
            obstacles_age_ms=obs_age,
            goal=(g.x, g.y, g.yaw) if g is not None else self.default_goal,
            teleop=None if tc is None else (tc.v, tc.omega, tc.deadman, tc.estop),
            teleop_age_ms=self.teleop.age_ms(),
            walls=self._walls(ob),
            pose_degraded=bool(o is not None and o.degraded),
        )
        # compute + arbitrate
        d = self.core.release(inp)
        self.last_decision = d
        # write
        self.out.put(CmdVel(header=Header(), v=d.v, omega=d.omega, stop=d.stop, mode=d.mode, reason=d.reason))
        st = d.plan
        if st is not None:
            self.status.put(
                PlannerStatus(
                    header=Header(),
                    theta_hat=np.asarray(st.theta_hat, float),
                    u_h_pred=np.asarray(st.u_h_pred, float),
                    u_h_meas=np.asarray(st.u_h_meas, float),
                    u_r=np.asarray(st.u_r, float),
                    u=np.array([d.v, d.omega]),
                    solve_ms=float(st.solve_ms),
                    iterations=int(st.iterations),
                    solver_status=st.status,
                    max_slack=float(st.max_slack),
                    min_barrier=float(st.min_barrier) if np.isfinite(st.min_barrier) else 1e9,
                    predicted_path=np.asarray(st.predicted_path, float),
                    failed_solves=int(st.failed_solves),
                    adapting=bool(st.adapting),
                    mode=d.mode,
                    lam=float(st.lam),
                    idle=bool(st.idle),
                    guarded=bool(st.guarded),
                    takeover=bool(st.takeover),
                    reason=d.reason,
                )
            )

    def _obstacles(self, ob: Obstacles | None) -> tuple[FloatArray | None, float]:
        """(obstacles (n, 3) x, y, r [m] per obstacle_source, their age [ms])."""
        seen = (
            None
            if ob is None
            else np.column_stack(
                [np.asarray(ob.centres, float).reshape(-1, 2), np.asarray(ob.radii, float).reshape(-1)]
            )
        )
        src, prior = self.cfg.obstacle_source, self.default_obstacles
        if src == "perception" or prior is None:
            return seen, self.obstacles.age_ms()
        if src == "scenario" or seen is None or not self.obstacles.fresh():
            return prior, 0.0
        keep = [r for r in seen if np.min(np.hypot(prior[:, 0] - r[0], prior[:, 1] - r[1])) > 0.3]
        return (np.vstack([prior, np.array(keep)]) if keep else prior), 0.0

    def _walls(self, ob: Obstacles | None) -> FloatArray | None:
        """Wall segments for the barriers: the scenario's room (map), else perception's detected walls."""
        if self.cfg.obstacle_source != "perception" and self.default_walls is not None:
            return self.default_walls
        if ob is not None and self.obstacles.fresh():
            walls = np.asarray(ob.walls, float)
            if walls.size:
                return walls.reshape(-1, 4)
        return None

    def health_detail(self) -> dict[str, int]:
        return {"failed_solves": self.core.planner.failed_solves, **self.core.counts}

    def health_state(self) -> str:
        d = self.last_decision
        if d is None:
            return "ok"
        if d.stop or d.mode == "fallback":
            return "fallback"
        return "degraded" if d.reason or self.core.planner.fails_in_row > 0 else "ok"
