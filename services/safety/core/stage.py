"""One release of the safety stage (pure): supervise the inputs, place the robot, filter.

Per release at stack time t (the output becomes visible at t + T and holds for one period T):

1. e-stop, a missing or stale command (older than ``cmd_timeout_ms``), or a command with
   ``stop`` -> stop;
2. the pose: perception's odometry (x, y, yaw at its ``valid_ns``) carried forward to the
   newest base_state by the base_state motion since ``valid_ns``, then to t + T by the
   stage's own last output (the command in force until then). Missing or stale odometry,
   obstacles or base_state -> the ``stale`` policy (stop, or filter slowed);
3. degraded odometry -> the ``degraded`` policy (filter slowed, or stop), and a stop once it
   has lasted ``degraded_stop_after_ms``;
4. the CBF filter (:mod:`.cbf`) on the command against perception's obstacles and walls (and
   the map's walls when given). ``enabled = False`` skips it (the paper's behaviour).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .cbf import Circles, FilterParams, FilterResult, arc_step, cover_circles, filter_command
from .config import SafetyConfig, step_gamma
from .errors import SafetyInputError
from .footprint import Footprint

__all__ = ["StageInputs", "StageOutput", "SafetyStage", "compose"]

FloatArray = NDArray[np.float64]


def compose(a: FloatArray, b: FloatArray) -> FloatArray:
    """Planar pose a (+) b (b expressed in a's frame)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    th = a[2] + b[2]
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.atan2(math.sin(th), math.cos(th))])


def between(a: FloatArray, b: FloatArray) -> FloatArray:
    """The planar motion from pose a to pose b, in a's frame (a^-1 (+) b)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    th = b[2] - a[2]
    return np.array([c * dx + s * dy, -s * dx + c * dy, math.atan2(math.sin(th), math.cos(th))])


@dataclass
class StageInputs:
    """What the node read at one release. Times are stack time [ns]; None: never received."""

    t_ns: int
    command: tuple[float, float, bool] | None  # v [m/s], omega [rad/s], stop
    command_age_ms: float  # -1: none
    estop: bool = False
    pose: tuple[float, float, float] | None = None  # odometry x, y [m], yaw [rad]
    pose_valid_ns: int = 0  # the time the pose refers to (the LiDAR frame end)
    pose_degraded: bool = False
    obstacles: FloatArray | None = None  # (n, 3) x, y, r [m], odometry frame
    obstacles_age_ms: float = -1.0
    walls: FloatArray | None = None  # (m, 4) x1 y1 x2 y2 [m], odometry frame (perception's)


@dataclass
class StageOutput:
    v: float
    omega: float
    stop: bool
    action: str  # "pass" | "modified" | "slowed" | "stop"
    reason: str  # "" or why (cbf, box, stale_cmd, cmd_stop, estop, stale_odometry, ...)
    result: FilterResult | None = None
    pose: FloatArray | None = None  # the pose the filter used (at t + T)


def _stamp(sample: tuple[int, FloatArray]) -> int:
    return sample[0]


@dataclass
class SafetyStage:
    cfg: SafetyConfig
    footprint: Footprint
    map_walls: FloatArray | None = None  # (k, 4) walls known from the map [m], odometry frame
    counts: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        fp = self.footprint
        self.circles: Circles = cover_circles(fp.rear, fp.front, fp.half_width, self.cfg.circles)
        self._base: deque[tuple[int, FloatArray]] = deque(maxlen=2048)  # (stamp_ns, planar pose)
        self._last_u = (0.0, 0.0)
        self._degraded_since: int | None = None
        self.releases = 0
        self.last: StageOutput | None = None
        self.min_h = math.inf  # smallest barrier value seen at a release [m^2]

    # -- inputs ---------------------------------------------------------------------------
    def add_base_state(self, stamp_ns: int, x: float, y: float, yaw: float) -> None:
        """One go2/base_state sample (world frame of the robot's own estimator)."""
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise SafetyInputError(f"base_state at {stamp_ns} ns: pose ({x!r}, {y!r}, {yaw!r}) is not finite")
        if self._base and stamp_ns < self._base[-1][0]:
            raise SafetyInputError(
                f"base_state at {stamp_ns} ns: older than the last one ({self._base[-1][0]} ns); not used"
            )
        self._base.append((int(stamp_ns), np.array([x, y, yaw], float)))

    def _base_at(self, t_ns: int) -> FloatArray | None:
        """The sample nearest in time to ``t_ns`` (on a tie, or among equal stamps, the earliest)."""
        b = self._base  # stamps non-decreasing (add_base_state refuses older ones)
        if not b:
            return None
        hi = bisect_left(b, t_ns, key=_stamp)  # the first sample stamped >= t_ns (len: none)
        k = hi
        if hi == len(b) or (hi > 0 and t_ns - b[hi - 1][0] <= b[hi][0] - t_ns):
            k = bisect_left(b, b[hi - 1][0], key=_stamp)  # the earliest sample of the nearest earlier stamp
        if abs(b[k][0] - t_ns) > self.cfg.max_pose_gap_ms * 1e6:
            return None
        return b[k][1]

    # -- one release ----------------------------------------------------------------------
    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def _out(self, o: StageOutput) -> StageOutput:
        self.last = o
        self._last_u = (o.v, o.omega)
        self._count(o.action if not o.reason else f"{o.action}:{o.reason}")
        return o

    def _stop(self, why: str) -> StageOutput:
        return self._out(StageOutput(0.0, 0.0, True, "stop", why))

    def pose_now(self, inp: StageInputs) -> tuple[FloatArray | None, str]:
        """The pose at t + T (module docstring, step 2), or (None, why not)."""
        c = self.cfg
        if inp.pose is None:
            return None, "no_odometry"
        if (inp.t_ns - inp.pose_valid_ns) > c.odometry_max_age_ms * 1e6:
            return None, "stale_odometry"
        if not self._base:
            return None, "no_base_state"
        t_b, b_now = self._base[-1]
        if (inp.t_ns - t_b) > c.base_state_max_age_ms * 1e6:
            return None, "stale_base_state"
        b_then = self._base_at(inp.pose_valid_ns)
        if b_then is None:
            return None, "no_base_state_at_pose"
        pose = compose(np.array(inp.pose, float), between(b_then, b_now))
        ahead = (inp.t_ns + c.period * 1e9 - t_b) * 1e-9
        return arc_step(pose, self._last_u[0], self._last_u[1], max(0.0, ahead)), ""

    def release(self, inp: StageInputs) -> StageOutput:
        c = self.cfg
        self.releases += 1
        if inp.estop:
            return self._stop("estop")
        if inp.command is None or inp.command_age_ms < 0 or inp.command_age_ms > c.cmd_timeout_ms:
            return self._stop("stale_cmd")
        v_c, w_c, stop = inp.command
        if stop:
            return self._stop("cmd_stop")
        if not c.enabled:  # the paper's behaviour: no filter
            return self._out(StageOutput(v_c, w_c, False, "pass", "filter_off"))
        scale = 1.0
        slow_reason = ""
        pose, why = self.pose_now(inp)
        if pose is not None and (inp.obstacles is None or not 0 <= inp.obstacles_age_ms <= c.obstacles_max_age_ms):
            why = "no_obstacles" if inp.obstacles is None else "stale_obstacles"
        if why:
            if c.stale == "stop" or pose is None:
                return self._stop(why)
            scale, slow_reason = c.slow_scale, why
        if inp.pose_degraded:
            if self._degraded_since is None:
                self._degraded_since = inp.t_ns
            if c.degraded == "stop" or inp.t_ns - self._degraded_since >= c.degraded_stop_after_ms * 1e6:
                return self._stop("degraded_odometry")
            scale, slow_reason = min(scale, c.slow_scale), "degraded_odometry"
        else:
            self._degraded_since = None
        assert pose is not None
        obs = inp.obstacles if inp.obstacles is not None else np.zeros((0, 3))
        walls = [w for w in (inp.walls if c.walls else None, self.map_walls) if w is not None and np.size(w)]
        seg = np.vstack([np.asarray(w, float).reshape(-1, 4) for w in walls]) if walls else np.zeros((0, 4))
        p = FilterParams(
            period=c.period,
            gamma=step_gamma(c.gamma, c.ts, c.period),
            margin=c.margin,
            v_max=c.v_max * scale,
            omega_max=c.omega_max * scale,
            w_omega=c.w_omega,
            refine=c.refine,
        )
        r = filter_command(pose, (v_c, w_c), obs, seg, self.circles, p)
        self.min_h = min(self.min_h, r.min_h)
        if r.inside:
            self._count("inside_barrier")
        if r.reason == "infeasible":
            return self._out(StageOutput(0.0, 0.0, True, "stop", "infeasible", r, pose))
        if r.reason == "cbf":
            return self._out(StageOutput(r.v, r.omega, False, "modified", "cbf", r, pose))
        if slow_reason:
            return self._out(StageOutput(r.v, r.omega, False, "slowed" if r.modified else "pass", slow_reason, r, pose))
        if r.modified:
            return self._out(StageOutput(r.v, r.omega, False, "modified", r.reason, r, pose))
        return self._out(StageOutput(r.v, r.omega, False, "pass", "", r, pose))
