"""Scenario files: one task for the stack (lab, obstacles, start, goal, operator, planner).

A scenario is a TOML file (see ``services/common/scenarios/``). Every key but ``world.obstacles``,
``robot.start`` and ``goal.pose`` is optional; defaults are the paper's values (Sec. V-A of
Sambhus et al.). Unknown keys and impossible values raise :class:`ScenarioError` whose
message names the offending key.
"""

from __future__ import annotations

import math
import random
import sys
from collections.abc import Collection
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from shared_msgs.errors import TandemError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

__all__ = [
    "Obstacle",
    "WorldCfg",
    "RobotCfg",
    "GoalCfg",
    "OperatorCfg",
    "PlannerScenarioCfg",
    "RunCfg",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
    "scenario_to_toml",
    "random_lab",
    "SCENARIO_DIR",
    "OPERATOR_MODELS",
    "HUMAN_KEYS",
    "PLANNER_MODES",
    "RANGES",
    "Range",
]

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
OPERATOR_MODELS = ("boltzmann", "human", "straight", "car_like", "adversarial", "none")
PLANNER_MODES = ("shared", "baseline", "autonomy")
PLANNER_PROFILES = ("tandem", "paper")  # the planner's additions on | the paper's formulation alone


class ScenarioError(TandemError, ValueError):
    """A scenario file is malformed; the message names the key."""


@dataclass(frozen=True)
class Range:
    """The values a scenario key may take: ``lo`` to ``hi`` (``lo`` excluded when ``lo_open``)."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False

    def __contains__(self, v: float) -> bool:
        return (self.lo < v if self.lo_open else self.lo <= v) and v <= self.hi

    def __str__(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]{u}"


# Every number a scenario holds, and the range it must lie in (``key[i]``: each element).
# Wide enough for any lab the stack can run, narrow enough that a typo cannot ask for a
# day-long run, a planner that never finishes a solve or a number that overflows a solver.
RANGES: dict[str, Range] = {
    "world.size": Range(1.0, 1000.0, "m"),  # the locomotion eval drives a 200 m open floor
    "world.obstacles": Range(0, 200, "obstacles"),
    "world.obstacles.r": Range(0.01, 5.0, "m"),
    "world.obstacle_height": Range(0.05, 10.0, "m"),
    "world.wall_height": Range(0.05, 10.0, "m"),
    "pose.yaw": Range(-2 * math.pi, 2 * math.pi, "rad"),  # robot.start[2], goal.pose[2]
    "goal.tolerance": Range(0.01, 5.0, "m"),
    "theta": Range(0.0, 1.0e4, "", lo_open=True),  # operator.theta[i], planner.theta0[i]
    "operator.beta": Range(0.0, 1.0e6, "", lo_open=True),
    "operator.seed": Range(0, 2**32 - 1),
    "planner.lambda": Range(0.0, 1.0),
    "planner.w": Range(0.0, 1.0e9, "", lo_open=True),
    "planner.d_th": Range(0.0, 5.0, "m", lo_open=True),
    "planner.gamma": Range(0.0, 1.0, "", lo_open=True),
    "planner.horizon": Range(1, 500, "stages"),
    "run.time_limit": Range(0.0, 3600.0, "s", lo_open=True),
    # the human-like operator (model "human", services/teleop/core/human.py): [operator] keys
    "operator.reaction_delay": Range(0.0, 1.0, "s"),  # people: 0.2 - 0.4 s
    "operator.preferred_speed": Range(0.0, 1.0, "m/s", lo_open=True),
    "operator.stick_noise": Range(0.0, 0.5, "of full stick (std)"),
    "operator.stick_steps": Range(2, 1024, "positions per half stick"),
    "operator.inattention_rate": Range(0.0, 1.0, "per s"),
    "operator.inattention_s": Range(0.0, 5.0, "s"),
    "operator.deadman_rate": Range(0.0, 1.0, "per s"),
    "operator.deadman_s": Range(0.0, 5.0, "s"),
    "operator.route_clearance": Range(0.0, 1.0, "m"),
    "operator.lookahead": Range(0.1, 3.0, "m"),
    "operator.turn_gain": Range(0.0, 10.0, "1/s", lo_open=True),
}
HUMAN_KEYS = (
    "reaction_delay",
    "preferred_speed",
    "stick_noise",
    "stick_steps",
    "inattention_rate",
    "inattention_s",
    "deadman_rate",
    "deadman_s",
    "route_clearance",
    "lookahead",
    "turn_gain",
)


def _check_range(v: float, key: str, rng: str) -> None:
    r = RANGES[rng]
    if v not in r:
        raise ScenarioError(f"{key}: {v!r} is out of range {r}")


@dataclass(frozen=True)
class Obstacle:
    """A vertical cylinder on the floor."""

    x: float  # centre [m]
    y: float  # centre [m]
    r: float  # radius [m]


@dataclass(frozen=True)
class WorldCfg:
    size: tuple[float, float] = (8.1, 5.4)  # lab floor [m], origin at a corner
    walls: bool = True  # the room's walls (sim, LiDAR); not planner obstacles
    obstacles: tuple[Obstacle, ...] = ()
    obstacle_height: float = 1.0  # [m]
    wall_height: float = 2.0  # [m]


@dataclass(frozen=True)
class RobotCfg:
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x [m], y [m], yaw [rad]


@dataclass(frozen=True)
class GoalCfg:
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x [m], y [m], yaw [rad]
    tolerance: float = 0.25  # reached when within this distance [m]


@dataclass(frozen=True)
class OperatorCfg:
    model: Literal["boltzmann", "human", "straight", "car_like", "adversarial", "none"] = "boltzmann"
    # The operator's true value-function parameters (theta1_xy, theta1_yaw, theta2, theta3)
    # of eq. (5). Goal-directed defaults: see docs/planner.md.
    theta: tuple[float, float, float, float] = (4.0, 1.0, 0.5, 0.05)
    beta: float = 100.0  # rationality coefficient of eq. (4)
    seed: int = 0
    # the human-like operator (model "human"): a typical person; ranges in RANGES["operator.<key>"]
    reaction_delay: float = 0.3  # [s] it acts on what it saw this long ago
    preferred_speed: float = 0.3  # [m/s] cruising speed on a clear stretch
    stick_noise: float = 0.05  # std of the stick's jitter, fraction of full stick
    stick_steps: int = 32  # stick positions per half stick (quantisation)
    inattention_rate: float = 0.05  # [1/s] lapses of attention (the stick held where it was)
    inattention_s: float = 0.8  # [s] length of a lapse
    deadman_rate: float = 0.02  # [1/s] deadman releases (stick let go)
    deadman_s: float = 1.0  # [s] length of a release
    route_clearance: float = 0.25  # [m] its route keeps this from a cylinder's surface or a wall
    lookahead: float = 0.8  # [m] pursuit lookahead on the route (longer: cuts corners more)
    turn_gain: float = 1.5  # [1/s] yaw rate per rad of heading error


@dataclass(frozen=True)
class PlannerScenarioCfg:
    mode: Literal["shared", "baseline", "autonomy"] = "shared"
    lambda_: float = 0.35  # blend weight of eq. (2); TOML key "lambda"
    theta0: tuple[float, float, float, float] = (0.4, 5.0, 2.0, 2.0)
    w: float = 1.0e3  # slack weight of (13)
    d_th: float = 0.5  # CBF keep-out distance [m], eq. (7)
    gamma: float = 0.1  # discrete-time CBF gain, eq. (10)
    horizon: int = 100  # N
    profile: Literal["tandem", "paper"] = "tandem"  # docs/planner.md, "Profiles"


@dataclass(frozen=True)
class RunCfg:
    time_limit: float = 60.0  # [s] of stack time


@dataclass(frozen=True)
class Scenario:
    name: str
    world: WorldCfg
    robot: RobotCfg
    goal: GoalCfg
    operator: OperatorCfg = field(default_factory=OperatorCfg)
    planner: PlannerScenarioCfg = field(default_factory=PlannerScenarioCfg)
    run: RunCfg = field(default_factory=RunCfg)
    source: str = ""  # path it was read from, if any

    def obstacles_array(self) -> NDArray[np.float64]:
        """Obstacles as an (n, 3) float array of (x, y, r)."""
        import numpy as np

        return np.array([[o.x, o.y, o.r] for o in self.world.obstacles], dtype=float).reshape(-1, 3)


# ---------------------------------------------------------------------------------------
# parsing


def _num(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{key}: expected a number, got {value!r}")
    f = float(value)
    if not math.isfinite(f):
        raise ScenarioError(f"{key}: must be finite, got {value!r}")
    return f


def _ranged(value: Any, key: str, rng: str | None = None) -> float:
    """A finite number within ``RANGES[rng or key]``."""
    f = _num(value, key)
    _check_range(f, key, rng or key)
    return f


def _int(value: Any, key: str) -> int:
    """An integer within ``RANGES[key]``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{key}: expected an integer, got {value!r}")
    _check_range(value, key, key)
    return value


def _vec(value: Any, key: str, n: int) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ScenarioError(f"{key}: expected a list of {n} numbers, got {value!r}")
    return tuple(_num(v, f"{key}[{i}]") for i, v in enumerate(value))


def _vec2(value: Any, key: str) -> tuple[float, float]:
    a, b = _vec(value, key, 2)
    return a, b


def _vec3(value: Any, key: str) -> tuple[float, float, float]:
    a, b, c = _vec(value, key, 3)
    return a, b, c


def _vec4(value: Any, key: str) -> tuple[float, float, float, float]:
    a, b, c, d = _vec(value, key, 4)
    return a, b, c, d


def _table(
    raw: dict[str, Any], key: str, allowed: AbstractSet[str], required: Collection[str] = frozenset()
) -> dict[str, Any]:
    sub = raw.get(key, {})
    if not isinstance(sub, dict):
        raise ScenarioError(f"{key}: expected a table, got {sub!r}")
    unknown = set(sub) - allowed
    if unknown:
        raise ScenarioError(f"{key}.{sorted(unknown)[0]}: unknown key (valid keys: {', '.join(sorted(allowed))})")
    for r in sorted(required):
        if r not in sub:
            raise ScenarioError(f"{key}.{r}: required key is missing")
    return sub


def parse_scenario(raw: dict[str, Any], source: str = "") -> Scenario:
    """Build a validated :class:`Scenario` from a parsed TOML mapping."""
    top = {"name", "world", "robot", "goal", "operator", "planner", "run"}
    unknown = set(raw) - top
    if unknown:
        raise ScenarioError(f"{sorted(unknown)[0]}: unknown key (valid keys: {', '.join(sorted(top))})")
    for k in ("world", "robot", "goal"):
        if k not in raw:
            raise ScenarioError(f"{k}: required table is missing")
    name = raw.get("name", Path(source).stem if source else "scenario")
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"name: expected a non-empty string, got {name!r}")

    w = _table(raw, "world", {"size", "walls", "obstacles", "obstacle_height", "wall_height"}, {"obstacles"})
    size = _vec2(w.get("size", list(WorldCfg.size)), "world.size")
    for i, side in enumerate(size):
        _check_range(side, f"world.size[{i}]", "world.size")
    walls = w.get("walls", True)
    if not isinstance(walls, bool):
        raise ScenarioError(f"world.walls: expected true or false, got {walls!r}")
    obs_raw = w["obstacles"]
    if not isinstance(obs_raw, list):
        raise ScenarioError(f"world.obstacles: expected a list of [x, y, r], got {obs_raw!r}")
    if len(obs_raw) not in RANGES["world.obstacles"]:
        raise ScenarioError(f"world.obstacles: {len(obs_raw)} obstacles, out of range {RANGES['world.obstacles']}")
    obstacles = []
    for i, o in enumerate(obs_raw):
        x, y, r = _vec(o, f"world.obstacles[{i}]", 3)
        if r not in RANGES["world.obstacles.r"]:
            raise ScenarioError(f"world.obstacles[{i}]: radius {r!r} is out of range {RANGES['world.obstacles.r']}")
        if not (0.0 <= x <= size[0] and 0.0 <= y <= size[1]):
            raise ScenarioError(f"world.obstacles[{i}]: centre ({x}, {y}) lies outside world.size {list(size)}")
        obstacles.append(Obstacle(x, y, r))
    oh = _ranged(w.get("obstacle_height", 1.0), "world.obstacle_height")
    wh = _ranged(w.get("wall_height", 2.0), "world.wall_height")
    world = WorldCfg(size=size, walls=walls, obstacles=tuple(obstacles), obstacle_height=oh, wall_height=wh)

    rb = _table(raw, "robot", {"start"}, {"start"})
    start = _vec3(rb["start"], "robot.start")
    _check_range(start[2], "robot.start[2] (yaw)", "pose.yaw")
    _check_free(start, world, "robot.start")

    gl = _table(raw, "goal", {"pose", "tolerance"}, {"pose"})
    pose = _vec3(gl["pose"], "goal.pose")
    _check_range(pose[2], "goal.pose[2] (yaw)", "pose.yaw")
    _check_free(pose, world, "goal.pose")
    tol = _ranged(gl.get("tolerance", 0.25), "goal.tolerance")

    op = _table(raw, "operator", {"model", "theta", "beta", "seed", *HUMAN_KEYS})
    model = op.get("model", "boltzmann")
    if model not in OPERATOR_MODELS:
        raise ScenarioError(f"operator.model: {model!r} is not one of {', '.join(OPERATOR_MODELS)}")
    theta = _vec4(op.get("theta", list(OperatorCfg.theta)), "operator.theta")
    _check_theta(theta, "operator.theta")
    beta = _ranged(op.get("beta", 100.0), "operator.beta")
    seed = _int(op.get("seed", 0), "operator.seed")
    human: dict[str, Any] = {}
    for k in HUMAN_KEYS:
        if k in op:
            human[k] = _int(op[k], f"operator.{k}") if k == "stick_steps" else _ranged(op[k], f"operator.{k}")
    operator = OperatorCfg(model=model, theta=theta, beta=beta, seed=seed, **human)

    pl = _table(raw, "planner", {"mode", "lambda", "theta0", "w", "d_th", "gamma", "horizon", "profile"})
    mode = pl.get("mode", "shared")
    if mode not in PLANNER_MODES:
        raise ScenarioError(f"planner.mode: {mode!r} is not one of {', '.join(PLANNER_MODES)}")
    lam = _ranged(pl.get("lambda", 0.35), "planner.lambda")
    theta0 = _vec4(pl.get("theta0", list(PlannerScenarioCfg.theta0)), "planner.theta0")
    _check_theta(theta0, "planner.theta0")
    wgt = _ranged(pl.get("w", 1e3), "planner.w")
    d_th = _ranged(pl.get("d_th", 0.5), "planner.d_th")
    gamma = _ranged(pl.get("gamma", 0.1), "planner.gamma")
    horizon = _int(pl.get("horizon", 100), "planner.horizon")
    profile = pl.get("profile", "tandem")
    if profile not in PLANNER_PROFILES:
        raise ScenarioError(f"planner.profile: {profile!r} is not one of {', '.join(PLANNER_PROFILES)}")
    planner = PlannerScenarioCfg(
        mode=mode, lambda_=lam, theta0=theta0, w=wgt, d_th=d_th, gamma=gamma, horizon=horizon, profile=profile
    )

    rn = _table(raw, "run", {"time_limit"})
    tl = _ranged(rn.get("time_limit", 60.0), "run.time_limit")

    return Scenario(
        name=name,
        world=world,
        robot=RobotCfg(start=start),
        goal=GoalCfg(pose=pose, tolerance=tol),
        operator=operator,
        planner=planner,
        run=RunCfg(time_limit=tl),
        source=source,
    )


def _check_theta(theta: tuple[float, ...], key: str) -> None:
    for i, t in enumerate(theta):
        _check_range(t, f"{key}[{i}]", "theta")


def _check_free(pose: tuple[float, ...], world: WorldCfg, key: str) -> None:
    x, y = pose[0], pose[1]
    if not (0.0 < x < world.size[0] and 0.0 < y < world.size[1]):
        raise ScenarioError(f"{key}: ({x}, {y}) lies outside the lab floor {list(world.size)}")
    for i, o in enumerate(world.obstacles):
        if math.hypot(x - o.x, y - o.y) <= o.r:
            raise ScenarioError(f"{key}: ({x}, {y}) lies inside world.obstacles[{i}]")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file. A bare name is looked up in services/common/scenarios."""
    p = Path(path)
    if not p.exists() and not p.suffix:
        p = SCENARIO_DIR / f"{p.name}.toml"
    if not p.exists():
        shipped = ", ".join(sorted(q.stem for q in SCENARIO_DIR.glob("*.toml")))
        raise ScenarioError(f"scenario file {str(path)!r} not found (shipped scenarios: {shipped})")
    try:
        raw = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from exc
    return parse_scenario(raw, source=str(p))


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return repr(v)


def scenario_to_toml(s: Scenario) -> str:
    """Serialise a scenario back to the TOML format :func:`load_scenario` reads."""
    lines = [f"name = {_fmt(s.name)}", "", "[world]"]
    lines.append(f"size = {_fmt(list(s.world.size))}")
    lines.append(f"walls = {_fmt(s.world.walls)}")
    lines.append("obstacles = [")
    for o in s.world.obstacles:
        lines.append(f"  [{o.x!r}, {o.y!r}, {o.r!r}],")
    lines.append("]")
    lines += ["", "[robot]", f"start = {_fmt(list(s.robot.start))}"]
    lines += ["", "[goal]", f"pose = {_fmt(list(s.goal.pose))}", f"tolerance = {s.goal.tolerance!r}"]
    op = s.operator
    lines += [
        "",
        "[operator]",
        f"model = {_fmt(op.model)}",
        f"theta = {_fmt(list(op.theta))}",
        f"beta = {op.beta!r}",
        f"seed = {op.seed}",
    ]
    if op.model == "human":
        lines += [f"{k} = {getattr(op, k)!r}" for k in HUMAN_KEYS]
    pl = s.planner
    lines += [
        "",
        "[planner]",
        f"mode = {_fmt(pl.mode)}",
        f"lambda = {pl.lambda_!r}",
        f"theta0 = {_fmt(list(pl.theta0))}",
        f"w = {pl.w!r}",
        f"d_th = {pl.d_th!r}",
        f"gamma = {pl.gamma!r}",
        f"horizon = {pl.horizon}",
        f"profile = {_fmt(pl.profile)}",
    ]
    lines += ["", "[run]", f"time_limit = {s.run.time_limit!r}", ""]
    return "\n".join(lines)


def random_lab(
    seed: int,
    n_obstacles: int = 10,
    size: tuple[float, float] = (8.1, 5.4),
    radius: float = 0.125,
    min_gap: float = 1.2,
    clear_radius: float = 0.9,
    operator: OperatorCfg | None = None,
    planner: PlannerScenarioCfg | None = None,
    time_limit: float = 60.0,
) -> Scenario:
    """A random cluttered lab like the paper's: start at the near end, goal at the far end.

    Obstacle centres keep ``min_gap`` [m] between each other (so a passage is always wider
    than 2 d_th minus the radii) and ``clear_radius`` [m] from start and goal.
    """
    rng = random.Random(seed)
    sx, sy = size
    start = (0.6, rng.uniform(1.0, sy - 1.0), 0.0)
    goal = (sx - 0.6, rng.uniform(1.0, sy - 1.0), rng.choice([0.0, math.pi / 2, -math.pi / 2]))
    obs: list[Obstacle] = []
    tries = 0
    while len(obs) < n_obstacles and tries < 20000:
        tries += 1
        x = rng.uniform(1.6, sx - 1.6)
        y = rng.uniform(0.5, sy - 0.5)
        if math.hypot(x - start[0], y - start[1]) < clear_radius or math.hypot(x - goal[0], y - goal[1]) < clear_radius:
            continue
        if any(math.hypot(x - o.x, y - o.y) < min_gap for o in obs):
            continue
        obs.append(Obstacle(round(x, 3), round(y, 3), radius))
    if len(obs) < n_obstacles:
        raise ScenarioError(f"random_lab: could not place {n_obstacles} obstacles with min_gap {min_gap}")
    return Scenario(
        name=f"random-lab-{seed}",
        world=WorldCfg(size=size, walls=True, obstacles=tuple(obs)),
        robot=RobotCfg(start=(round(start[0], 3), round(start[1], 3), start[2])),
        goal=GoalCfg(pose=(round(goal[0], 3), round(goal[1], 3), goal[2])),
        operator=operator or OperatorCfg(seed=seed),
        planner=planner or PlannerScenarioCfg(),
        run=RunCfg(time_limit=time_limit),
    )
