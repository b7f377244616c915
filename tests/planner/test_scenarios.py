import pytest

from services.common.scenario import ScenarioError, parse_scenario

BASE = {
    "world": {"obstacles": [[2.0, 1.5, 0.125]]},
    "robot": {"start": [0.6, 2.7, 0.0]},
    "goal": {"pose": [7.5, 2.7, 0.0]},
}


def _with(**tables):
    raw = {k: dict(v) for k, v in BASE.items()}
    for k, v in tables.items():
        raw.setdefault(k, {}).update(v)
    return raw


@pytest.mark.parametrize(
    "raw, key",
    [
        (_with(world={"obstacles": [[2.0, 1.5, -0.1]]}), "world.obstacles[0]"),
        (_with(robot={"start": [2.0, 1.5, 0.0]}), "robot.start"),
        (_with(planner={"lambda": 2.0}), "planner.lambda"),
        (_with(planner={"speed": 1.0}), "planner.speed"),
        (_with(operator={"theta": [1.0, 1.0, -1.0, 1.0]}), "operator.theta[2]"),
    ],
)
def test_bad_scenarios_are_rejected_with_the_key(raw, key):
    with pytest.raises(ScenarioError, match=key.replace("[", r"\[").replace("]", r"\]")):
        parse_scenario(raw)


def test_good_scenario_parses():
    sc = parse_scenario(BASE)
    assert sc.planner.lambda_ == 0.35 and sc.operator.theta == (4.0, 1.0, 0.5, 0.05)
