"""Input supervision around the planner (docs/design.md, "Safety layers"), pure: no clocks, no I/O.

Per release: stale or missing odometry, goal or obstacles -> stop; odometry flagged degraded by
perception -> the command slowed, then a stop once it lasts; odometry that jumps away
from the pose the unicycle (3) predicts from the last command -> stop for that release;
e-stop -> stop; teleop
missing or stale -> ``no_teleop`` fallback (``autonomy``: lambda = 1 with u^H = 0 and no
adaptation, as the paper does when nobody commands; or ``stop``); otherwise the planner's
blended command (20). A failed solve is handled inside the planner (shifted last good plan,
then a stop), never garbage.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from services.common.geometry import wrap_angle

from .config import PlannerConfig
from .models import unicycle_step
from .planner import PlanStep, SharedAutonomyPlanner
from .walls import with_walls

__all__ = ["SupervisorConfig", "Inputs", "Decision", "PlannerSupervisor"]


@dataclass(frozen=True)
class SupervisorConfig:
    odom_max_age_ms: float = 300.0  # odometry older than this: stop
    obstacles_max_age_ms: float = 1000.0  # older: keep the last list (static world) but report degraded
    teleop_max_age_ms: float = 200.0  # older: the no_teleop fallback
    no_teleop: Literal["autonomy", "stop"] = "autonomy"
    max_pose_jump_m: float = 0.3  # odometry farther than this from the pose predicted by (3): stop this tick
    max_yaw_jump: float = 0.6  # [rad], likewise
    # odometry flagged degraded by perception (Odometry.degraded): the command is scaled by
    # degraded_scale, and after degraded_stop_after releases in a row it stops (1.0 / 0: ignore it)
    degraded_scale: float = 0.5
    degraded_stop_after: int = 20  # releases (2 s at 10 Hz)


@dataclass
class Inputs:
    """What the node read at one release (None: never received). Ages in [ms]."""

    pose: tuple[float, float, float] | None
    pose_age_ms: float
    obstacles: np.ndarray | None  # (n, 3) x, y, r
    obstacles_age_ms: float
    goal: tuple[float, float, float] | None
    teleop: tuple[float, float, bool, bool] | None  # v, omega, deadman, estop
    teleop_age_ms: float
    walls: np.ndarray | None = None  # (m, 4) wall segments x1, y1, x2, y2 [m], in the odometry frame
    pose_degraded: bool = False  # perception flagged the odometry untrustworthy


@dataclass
class Decision:
    v: float
    omega: float
    stop: bool
    mode: str  # shared | baseline | autonomy | fallback
    reason: str  # "" or why it stopped / fell back
    plan: PlanStep | None = None


@dataclass
class PlannerSupervisor:
    planner_cfg: PlannerConfig = field(default_factory=PlannerConfig)
    cfg: SupervisorConfig = field(default_factory=SupervisorConfig)

    def __post_init__(self) -> None:
        self.planner = SharedAutonomyPlanner(self.planner_cfg)
        self.counts = {
            "stale_odometry": 0,
            "no_goal": 0,
            "estop": 0,
            "teleop_fallback": 0,
            "stale_obstacles": 0,
            "odometry_jump": 0,
            "degraded_odometry": 0,
            "degraded_odometry_slowed": 0,
        }
        self._degraded_run = 0
        self._last_obstacles: np.ndarray | None = None
        self._pred: np.ndarray | None = None  # pose predicted for the next release

    def _stop(self, why: str) -> Decision:
        if why != "odometry_jump":
            self._pred = None
        self.counts[why] = self.counts.get(why, 0) + 1
        return Decision(0.0, 0.0, True, "fallback", why)

    def release(self, inp: Inputs) -> Decision:
        c = self.cfg
        if inp.teleop is not None and inp.teleop[3] and 0 <= inp.teleop_age_ms <= c.teleop_max_age_ms:
            return self._stop("estop")
        if inp.pose is None or inp.pose_age_ms < 0 or inp.pose_age_ms > c.odom_max_age_ms:
            return self._stop("stale_odometry")
        if inp.goal is None:
            return self._stop("no_goal")
        self._degraded_run = self._degraded_run + 1 if inp.pose_degraded else 0
        if c.degraded_stop_after > 0 and self._degraded_run >= c.degraded_stop_after:
            return self._stop("degraded_odometry")
        pose = np.array(inp.pose, float)
        pred, self._pred = self._pred, None
        if pred is not None:
            jump = float(np.hypot(*(pose[:2] - pred[:2])))
            if jump > c.max_pose_jump_m or abs(float(wrap_angle(pose[2] - pred[2]))) > c.max_yaw_jump:
                self._pred = pose  # compare the next pose with this one
                return self._stop("odometry_jump")
        if inp.obstacles is not None and 0 <= inp.obstacles_age_ms <= c.obstacles_max_age_ms:
            self._last_obstacles = np.asarray(inp.obstacles, float).reshape(-1, 3)
        elif inp.obstacles is not None:
            self.counts["stale_obstacles"] += 1
            if self._last_obstacles is None:
                self._last_obstacles = np.asarray(inp.obstacles, float).reshape(-1, 3)
        if self._last_obstacles is None:
            return self._stop("no_obstacles")
        obs = self._last_obstacles
        pc = self.planner_cfg
        obs = with_walls(obs, pose, inp.walls, pc)  # walls as tangent circles at this pose, same barrier slots
        if len(obs) > pc.max_obstacles:  # keep the nearest surfaces (documented limitation)
            d = np.hypot(obs[:, 0] - inp.pose[0], obs[:, 1] - inp.pose[1]) - obs[:, 2]
            obs = obs[np.argsort(d)[: pc.max_obstacles]]
        tel = inp.teleop
        teleop_ok = tel is not None and 0 <= inp.teleop_age_ms <= c.teleop_max_age_ms
        mode = None
        if tel is not None and teleop_ok:
            u_h, deadman = (tel[0], tel[1]), bool(tel[2])
        else:
            self.counts["teleop_fallback"] += 1
            if c.no_teleop == "stop":
                return self._stop("teleop_fallback")
            u_h, deadman, mode = (0.0, 0.0), False, "autonomy"
        st = self.planner.step(pose, np.array(inp.goal, float), obs, u_h, deadman, mode=mode)
        u = np.asarray(st.u, float)
        if inp.pose_degraded and c.degraded_scale < 1.0:
            self.counts["degraded_odometry_slowed"] += 1
            u = u * c.degraded_scale
        self._pred = unicycle_step(pose, u, self.planner_cfg.ts)
        return Decision(
            float(u[0]),
            float(u[1]),
            bool(st.stop),
            "fallback" if st.stop else st.mode,
            "failed_solves" if st.stop else ("" if teleop_ok else "teleop_fallback"),
            st,
        )
