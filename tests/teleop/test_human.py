"""The human-like simulated operator: seeded, delayed, quantised, with deadman releases; and alone it
reaches the lab's goals (the kinematic loop, baseline)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from services.common.scenario import HUMAN_KEYS, OperatorCfg, load_scenario, parse_scenario, scenario_to_toml
from services.teleop.core import HumanLikeDriver, HumanParams, TeleopError, make_driver

GOAL = (5.0, 2.0, 0.0)
OBS = np.array([[2.5, 2.0, 0.125]])
ROOM = (6.0, 4.0)


def drive(drv: HumanLikeDriver, steps: int, x0=(0.6, 2.0, 0.0), dt: float = 0.1) -> list:
    """Run the driver on a unicycle for ``steps`` decisions; the commands it gave."""
    x = np.array(x0, float)
    out = []
    for _ in range(steps):
        c = drv.act(tuple(x), GOAL, OBS)
        out.append(c)
        x = x + dt * np.array([c.v * math.cos(x[2]), c.v * math.sin(x[2]), c.omega])
    return out


def test_same_seed_same_commands_other_seed_other() -> None:
    a = drive(HumanLikeDriver(HumanParams(), seed=3, room=ROOM), 200)
    b = drive(HumanLikeDriver(HumanParams(), seed=3, room=ROOM), 200)
    c = drive(HumanLikeDriver(HumanParams(), seed=4, room=ROOM), 200)
    assert a == b
    assert a != c


def test_reaction_delay_acts_on_the_pose_seen_that_long_ago() -> None:
    quiet: dict[str, Any] = dict(stick_noise=0.0, inattention_rate=0.0, deadman_rate=0.0, stick_steps=1024)
    none = np.zeros((0, 3))
    # the robot faces +y with the goal along +x (heading error -pi/2: the operator turns, omega < 0);
    # then it faces the goal. A 0.3 s delay keeps the operator turning for 3 more decisions
    for delay, turning in ((0.3, 4), (0.0, 1)):
        drv = HumanLikeDriver(HumanParams(reaction_delay=delay, **quiet), seed=0, room=ROOM)
        assert drv.delay_steps == round(delay / 0.1)
        seq = [drv.act((0.6, 2.0, math.pi / 2), GOAL, none)]
        seq += [drv.act((0.6, 2.0, 0.0), GOAL, none) for _ in range(5)]
        omegas = [c.omega for c in seq]
        assert all(w < -0.5 for w in omegas[:turning]), (delay, omegas)
        assert all(abs(w) < 0.1 for w in omegas[turning:]), (delay, omegas)  # on course (grid route)


def test_quantisation_rounds_to_stick_steps() -> None:
    drv = HumanLikeDriver(HumanParams(stick_steps=4), seed=0)
    assert drv.quantise(0.13, 0.4) == pytest.approx(0.1)
    assert drv.quantise(0.16, 0.4) == pytest.approx(0.2)
    assert drv.quantise(-0.9, 0.4) == pytest.approx(-0.4)
    cmds = drive(HumanLikeDriver(HumanParams(stick_steps=4), seed=1, room=ROOM), 100)
    for c in cmds:
        assert c.v / 0.1 == pytest.approx(round(c.v / 0.1), abs=1e-9)
        assert c.omega / 0.2 == pytest.approx(round(c.omega / 0.2), abs=1e-9)


def test_deadman_releases_last_their_length_and_zero_the_stick() -> None:
    drv = HumanLikeDriver(HumanParams(deadman_rate=1.0, deadman_s=1.0, inattention_rate=0.0), seed=2, room=ROOM)
    cmds = drive(drv, 300)
    released = [not c.deadman for c in cmds]
    assert any(released) and not all(released)
    for c in cmds:
        if not c.deadman:
            assert c.v == 0.0 and c.omega == 0.0
    runs, n = [], 0
    for r in released + [False]:
        if r:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    assert min(runs[:-1] or runs) >= 10  # 1.0 s at 10 decisions per second (the last one may be cut)
    quiet = drive(HumanLikeDriver(HumanParams(deadman_rate=0.0), seed=2, room=ROOM), 300)
    assert all(c.deadman for c in quiet[:150])  # no releases before the goal


def test_inattention_holds_the_stick() -> None:
    drv = HumanLikeDriver(HumanParams(inattention_rate=1.0, inattention_s=0.5, deadman_rate=0.0), seed=5, room=ROOM)
    cmds = drive(drv, 200)
    repeats = sum(a == b for a, b in zip(cmds, cmds[1:], strict=False))
    assert repeats >= 20


def test_route_goes_round_the_cylinder_with_its_clearance() -> None:
    drv = HumanLikeDriver(HumanParams(route_clearance=0.3), seed=0, room=ROOM)
    drv.act((0.6, 2.0, 0.0), GOAL, OBS)
    assert drv.route is not None
    d = np.hypot(drv.route[:, 0] - 2.5, drv.route[:, 1] - 2.0) - 0.125
    assert d.min() >= 0.3 - 1e-9


@pytest.mark.parametrize(
    ("key", "value"),
    [("reaction_delay", 1.5), ("preferred_speed", 0.0), ("stick_steps", 1), ("lookahead", 0.05), ("stick_noise", -1)],
)
def test_bad_parameters_rejected_with_the_range(key: str, value: float) -> None:
    with pytest.raises(TeleopError, match=rf"operator\.{key}: .*(out of range [\[(])"):
        HumanParams(**{key: value})  # type: ignore[arg-type]
    raw = {
        "world": {"obstacles": []},
        "robot": {"start": [1.0, 1.0, 0.0]},
        "goal": {"pose": [5.0, 2.0, 0.0]},
        "operator": {"model": "human", key: value},
    }
    with pytest.raises(ValueError, match=rf"operator\.{key}: .*out of range"):
        parse_scenario(raw)


def test_scenario_round_trip_and_make_driver() -> None:
    sc = load_scenario("lab_gA")
    sc = replace(sc, operator=OperatorCfg(model="human", seed=7, reaction_delay=0.25, lookahead=1.1))
    back = parse_scenario(__import__("tomllib").loads(scenario_to_toml(sc)))
    assert back.operator == sc.operator
    drv = make_driver("human", human=back.operator, seed=back.operator.seed, room=back.world.size)
    assert isinstance(drv, HumanLikeDriver)
    assert {k: getattr(drv.p, k) for k in HUMAN_KEYS} == {k: getattr(back.operator, k) for k in HUMAN_KEYS}


def test_alone_it_reaches_the_lab_goals() -> None:
    """Baseline (lambda = 0) in the kinematic loop: the typical person reaches both targets."""
    from bench.eval_planner import config_from_scenario, run_closed_loop

    for name in ("lab_gA", "lab_gB"):
        sc = load_scenario(name)
        sc = replace(sc, operator=OperatorCfg(model="human", seed=11))
        out = run_closed_loop(sc, config_from_scenario(sc, mode="baseline"))
        assert out["reached"], (name, out["final_goal_distance_m"])
        assert out["min_clearance_m"] < 0.25  # no wide berth: a person's margin
