"""services/common/scenario.py: the shipped files, the TOML round trip, random labs, error messages.

(Rejection of single bad keys is tested in tests/planner/test_scenarios.py.)
"""

import dataclasses
import math
import re

import numpy as np
import pytest

from services.common.scenario import (
    OPERATOR_MODELS,
    SCENARIO_DIR,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario,
    random_lab,
    scenario_to_toml,
)
from shared_msgs.errors import TandemError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def _round_trip(sc: Scenario) -> Scenario:
    return parse_scenario(tomllib.loads(scenario_to_toml(sc)), source=sc.source)


def test_the_shipped_scenarios_are_there():
    assert {"lab_gA", "lab_gB", "short_corridor"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads_by_name_and_path_and_round_trips(name):
    by_name = load_scenario(name)
    by_path = load_scenario(SCENARIO_DIR / f"{name}.toml")
    assert by_name == by_path and by_name.source == str(SCENARIO_DIR / f"{name}.toml")
    assert by_name.world.obstacles, "every shipped task has obstacles"
    assert _round_trip(by_name) == by_name


def test_obstacles_array():
    sc = load_scenario("short_corridor")
    arr = sc.obstacles_array()
    assert arr.shape == (len(sc.world.obstacles), 3) and arr.dtype == np.float64
    assert tuple(arr[0]) == (sc.world.obstacles[0].x, sc.world.obstacles[0].y, sc.world.obstacles[0].r)
    empty = dataclasses.replace(sc, world=dataclasses.replace(sc.world, obstacles=()))
    assert empty.obstacles_array().shape == (0, 3)


def test_unknown_scenario_names_the_shipped_ones():
    with pytest.raises(ScenarioError, match="not found") as e:
        load_scenario("no_such_lab")
    for name in SHIPPED:
        assert name in str(e.value)


def test_invalid_toml_is_a_scenario_error(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("[world\nobstacles = 1\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)


def test_name_defaults_to_the_file_stem(tmp_path):
    sc = load_scenario("short_corridor")
    text = scenario_to_toml(sc).replace(f'name = "{sc.name}"\n', "")
    f = tmp_path / "my_task.toml"
    f.write_text(text)
    assert load_scenario(f).name == "my_task"


def test_errors_name_the_key_and_the_valid_choices():
    base = tomllib.loads(scenario_to_toml(load_scenario("short_corridor")))
    with pytest.raises(ScenarioError, match="goal: required table is missing"):
        parse_scenario({k: v for k, v in base.items() if k != "goal"})
    with pytest.raises(ScenarioError, match=r"robots: unknown key \(valid keys: .*world"):
        parse_scenario({**base, "robots": {}})
    with pytest.raises(ScenarioError, match="operator.model: 'drunk' is not one of " + ", ".join(OPERATOR_MODELS)):
        parse_scenario({**base, "operator": {"model": "drunk"}})
    with pytest.raises(ScenarioError, match=r"goal.pose: \(9.0, 1.5\) lies outside the lab floor"):
        parse_scenario({**base, "goal": {"pose": [9.0, 1.5, 0.0]}})
    with pytest.raises(ScenarioError, match="world.size: expected a list of 2 numbers"):
        parse_scenario({**base, "world": {**base["world"], "size": [5.0]}})
    assert issubclass(ScenarioError, TandemError) and issubclass(ScenarioError, ValueError)


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_random_lab_is_a_valid_reproducible_task(seed):
    sc = random_lab(seed)
    assert sc == random_lab(seed) and sc != random_lab(seed + 100)
    assert len(sc.world.obstacles) == 10 and sc.operator.seed == seed
    obs = sc.world.obstacles
    for i, a in enumerate(obs):
        assert 0.0 < a.x < sc.world.size[0] and 0.0 < a.y < sc.world.size[1]
        for pose in (sc.robot.start, sc.goal.pose):
            assert math.hypot(a.x - pose[0], a.y - pose[1]) >= 0.9
        for b in obs[i + 1 :]:
            assert math.hypot(a.x - b.x, a.y - b.y) >= 1.2 - 1e-3  # centres rounded to 1 mm
    assert _round_trip(sc) == sc  # so it is also a valid scenario file


def test_random_lab_that_cannot_be_placed_says_so():
    with pytest.raises(ScenarioError, match="could not place 60 obstacles"):
        random_lab(0, n_obstacles=60)


# ---- ranges: every number of a scenario, a value just inside and just outside its range --------

_BASE = {  # a large empty-ish lab every range test starts from
    "world": {"size": [100.0, 100.0], "obstacles": [[0.5, 0.9, 0.05]]},
    "robot": {"start": [0.4, 0.4, 0.0]},
    "goal": {"pose": [0.6, 0.6, 0.0]},
}


def _set(path: str, index: int | None = None):
    def put(raw, v):
        table, key = path.split(".")
        if index is None:
            raw[table][key] = v
        else:
            raw[table][key][index] = v

    return put


def _obstacle_count(raw, n):
    raw["world"]["obstacles"] = [[10.0 + (i % 20) * 4.0, 10.0 + (i // 20) * 4.0, 0.01] for i in range(int(n))]


def _radius(raw, r):
    raw["world"]["obstacles"] = [[50.0, 50.0, r]]


def _theta(table, key):
    def put(raw, v):
        raw.setdefault(table, {})[key] = [v, 1.0, 1.0, 1.0]

    return put


def _in(table, key):
    def put(raw, v):
        raw.setdefault(table, {})[key] = v

    return put


# range key -> (what to set, the key the message must name)
_SETTERS = {
    "world.size": [(_set("world.size", 0), "world.size[0]"), (_set("world.size", 1), "world.size[1]")],
    "world.obstacles": [(_obstacle_count, "world.obstacles")],
    "world.obstacles.r": [(_radius, "world.obstacles[0]")],
    "world.obstacle_height": [(_set("world.obstacle_height"), "world.obstacle_height")],
    "world.wall_height": [(_set("world.wall_height"), "world.wall_height")],
    "pose.yaw": [(_set("robot.start", 2), "robot.start[2]"), (_set("goal.pose", 2), "goal.pose[2]")],
    "goal.tolerance": [(_set("goal.tolerance"), "goal.tolerance")],
    "theta": [
        (_theta("operator", "theta"), "operator.theta[0]"),
        (_theta("planner", "theta0"), "planner.theta0[0]"),
    ],
    "operator.beta": [(_in("operator", "beta"), "operator.beta")],
    "operator.seed": [(_in("operator", "seed"), "operator.seed")],
    "planner.lambda": [(_in("planner", "lambda"), "planner.lambda")],
    "planner.w": [(_in("planner", "w"), "planner.w")],
    "planner.d_th": [(_in("planner", "d_th"), "planner.d_th")],
    "planner.gamma": [(_in("planner", "gamma"), "planner.gamma")],
    "planner.horizon": [(_in("planner", "horizon"), "planner.horizon")],
    "run.time_limit": [(_in("run", "time_limit"), "run.time_limit")],
    **{
        f"operator.{k}": [(_in("operator", k), f"operator.{k}")]
        for k in (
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
    },
}
_INTS = {"world.obstacles", "operator.seed", "planner.horizon", "operator.stick_steps"}


def test_every_range_has_a_test():
    from services.common.scenario import RANGES

    assert set(_SETTERS) == set(RANGES)


def _edges(name):
    """(values just inside, values just outside) the range of ``name``."""
    from services.common.scenario import RANGES

    r = RANGES[name]
    if name in _INTS:
        return [int(r.lo), int(r.hi)], [int(r.lo) - 1, int(r.hi) + 1]
    lo_in = math.nextafter(r.lo, math.inf) if r.lo_open else r.lo
    lo_out = r.lo if r.lo_open else math.nextafter(r.lo, -math.inf)
    return [lo_in, r.hi], [lo_out, math.nextafter(r.hi, math.inf)]


@pytest.mark.parametrize("name", sorted(_SETTERS))
def test_values_just_inside_the_range_pass_and_just_outside_are_rejected_with_the_range(name):
    import copy

    from services.common.scenario import RANGES

    inside, outside = _edges(name)
    for put, key in _SETTERS[name]:
        for v in inside:
            raw = copy.deepcopy(_BASE)
            put(raw, v)
            parse_scenario(raw)  # accepted
        for v in outside + ([] if name in _INTS else [math.inf, -math.inf, math.nan]):
            if name == "world.obstacles" and v < 0:
                continue  # a list cannot have -1 entries
            raw = copy.deepcopy(_BASE)
            put(raw, v)
            with pytest.raises(ScenarioError, match=re.escape(key)) as e:
                parse_scenario(raw)
            if math.isfinite(v):
                assert str(RANGES[name]) in str(e.value), e.value
            else:
                assert "finite" in str(e.value)


def test_the_far_out_values_of_the_field_report_are_rejected():
    import copy

    for put, key, v in [
        (_in("planner", "horizon"), "planner.horizon", 100000),
        (_in("run", "time_limit"), "run.time_limit", 1e12),
        (_obstacle_count, "world.obstacles", 3000),
        (_in("operator", "beta"), "operator.beta", 1e308),
    ]:
        raw = copy.deepcopy(_BASE)
        put(raw, v)
        with pytest.raises(ScenarioError, match=key + ".*out of range"):
            parse_scenario(raw)
