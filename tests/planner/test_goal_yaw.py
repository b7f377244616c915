"""x_ref near the goal: the goal yaw is taken only where a unicycle can take it while moving.

A reference whose yaw turns to the goal's within 0.3 m of it while its points still move toward
the goal asks the unicycle to move one way and face another when the goal yaw is opposite the
approach. Beside a wall (the random labs' goals are 0.6 m from one) that has a standstill for an
optimum: the planner alone stood 0.45 m from the goal. ``approach_yaw`` keeps the heading of
travel there until the reference arrives, and turns in place at the goal.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from bench.eval_planner import config_from_scenario, run_closed_loop
from services.common.scenario import GoalCfg, OperatorCfg, RobotCfg, RunCfg, Scenario, WorldCfg
from services.planner.core.config import PlannerConfig, PlannerConfigError
from services.planner.core.detour import path_reference
from services.planner.core.nmpc import approach_yaw, reference_trajectory


def _yaw_off(a: np.ndarray, b: float) -> np.ndarray:
    return np.abs(np.arctan2(np.sin(a - b), np.cos(a - b)))


def test_a_goal_yaw_opposite_the_approach_is_taken_only_at_the_goal() -> None:
    cfg = PlannerConfig()
    ref = reference_trajectory([3.0, 2.0, 0.0], [4.0, 2.0, math.pi], cfg)
    moving = np.r_[np.hypot(*np.diff(ref[:, :2], axis=0).T) > 1e-12, False]
    assert moving.sum() > 0
    assert np.all(_yaw_off(ref[moving, 2], 0.0) < 1e-12)  # every moving point faces where it moves
    assert np.all(_yaw_off(ref[~moving, 2], math.pi) < 1e-12)  # arrived: the goal yaw
    # the switch back to the zone alone (the earlier reference): the last 0.3 m faces backward
    old = reference_trajectory([3.0, 2.0, 0.0], [4.0, 2.0, math.pi], replace(cfg, goal_yaw_max_turn=math.pi))
    rem = np.hypot(old[:, 0] - 4.0, old[:, 1] - 2.0)
    assert np.all(_yaw_off(old[(rem < 0.3), 2], math.pi) < 1e-12)


def test_a_goal_yaw_within_the_turn_bound_is_still_taken_within_the_zone() -> None:
    cfg = PlannerConfig()
    ref = reference_trajectory([3.0, 2.0, 0.0], [4.0, 2.0, 1.0], cfg)
    rem = np.hypot(ref[:, 0] - 4.0, ref[:, 1] - 2.0)
    zone = rem < cfg.goal_yaw_zone
    assert np.all(_yaw_off(ref[zone, 2], 1.0) < 1e-12)
    assert np.all(_yaw_off(ref[~zone, 2], 0.0) < 1e-12)
    heading = np.array([0.0, 0.0, 0.0, 0.0])
    remaining = np.array([1.0, 0.2, 0.1, 0.0])
    assert np.allclose(approach_yaw(heading, remaining, 1.5, cfg), [0.0, 1.5, 1.5, 1.5])
    assert np.allclose(approach_yaw(heading, remaining, 2.0, cfg), [0.0, 0.0, 0.0, 2.0])


def test_the_detour_reference_turns_to_the_goal_yaw_only_once_arrived() -> None:
    cfg = PlannerConfig()
    path = np.column_stack([np.full(11, 7.5), np.linspace(4.0, 3.0, 11)])  # straight down to the goal
    ref = path_reference((7.5, 4.0, -math.pi / 2), path, (7.5, 3.0, math.pi / 2), cfg)
    arrived = np.hypot(ref[:, 0] - 7.5, ref[:, 1] - 3.0) < 1e-9
    assert arrived.any() and not arrived.all()
    assert np.all(_yaw_off(ref[~arrived, 2], -math.pi / 2) < 1e-9)
    assert np.all(_yaw_off(ref[arrived, 2], math.pi / 2) < 1e-9)


def test_bad_goal_yaw_fields_are_rejected_by_name() -> None:
    with pytest.raises(PlannerConfigError, match="goal_yaw_max_turn"):
        PlannerConfig(goal_yaw_max_turn=4.0)
    with pytest.raises(PlannerConfigError, match="goal_yaw_zone"):
        PlannerConfig(goal_yaw_zone=-0.1)


def _alone(start: tuple[float, float, float], goal: tuple[float, float, float]) -> Scenario:
    return Scenario(
        name="goal-yaw-opposite",
        world=WorldCfg(size=(8.1, 5.4)),
        robot=RobotCfg(start=start),
        goal=GoalCfg(pose=goal),
        operator=OperatorCfg(model="none", seed=1),
        run=RunCfg(time_limit=20.0),
    )


@pytest.mark.parametrize(
    "start, goal",
    [
        ((7.1, 3.93, -0.56), (7.5, 2.9, math.pi / 2)),  # beside the room's right wall, goal yaw up, approach down
        ((6.5, 4.5, 0.0), (7.5, 4.8, math.pi)),  # into the top-right corner, goal yaw back out
    ],
)
def test_the_planner_alone_reaches_a_goal_whose_yaw_is_opposite_its_approach(start, goal) -> None:
    sc = _alone(start, goal)
    old = run_closed_loop(sc, config_from_scenario(sc, mode="autonomy", goal_yaw_max_turn=math.pi))
    assert not old["reached"], "with the zone alone this layout must be a standstill"
    out = run_closed_loop(sc, config_from_scenario(sc, mode="autonomy"))
    assert out["reached"], out["final_goal_distance_m"]
    assert out["contacts"] == 0 and out["min_wall_clearance_m"] > 0.0


def test_a_stall_just_outside_the_goal_starts_a_detour_but_not_at_the_goal() -> None:
    """An operator can hold the robot 0.26 m from a goal of tolerance 0.25 m as well as in front of a
    cylinder (random lab 21: 20 s there): near the goal the stall needs half the distance left."""
    from services.planner.core.planner import SharedAutonomyPlanner

    cfg = PlannerConfig(horizon=20)
    pl = SharedAutonomyPlanner(cfg)
    goal = np.array([7.5, 3.345, -math.pi / 2])
    obs = np.array([[6.45, 2.59, 0.125]])
    n = round(cfg.stall_s / cfg.ts) + 1

    def ticks(x: np.ndarray, moved: float = 0.0) -> list[bool]:
        pl.reset()
        out = []
        for k in range(n):
            y = x + np.array([0.0, moved * k / (n - 1), 0.0])
            out.append(pl._update_detour(y, goal, obs, True))
        return out

    held = ticks(np.array([7.5, 3.085, -0.2]))  # 0.26 m out, not moving
    assert held[-1] and not any(held[:-1]) and pl.detour_path is not None
    assert np.allclose(pl.detour_path[-1], goal[:2], atol=cfg.detour_resolution)
    assert not any(ticks(np.array([7.5, 3.085, -0.2]), moved=0.14))  # more than half of 0.26 m: progress
    assert not any(ticks(np.array([7.5, 3.265, -0.2])))  # 0.08 m out: at the goal, not watched


def test_the_detour_reference_walks_on_from_the_robots_projection_not_from_a_vertex_behind_it() -> None:
    """The robot stands beside a detour path, past its nearest vertex (the path was planned from where
    the detour began): every point of x_ref after x0 lies ahead on the path and faces along it."""
    cfg = PlannerConfig()
    path = np.array([[6.69, 1.83], [6.89, 2.03], [7.09, 2.18], [7.29, 2.38], [7.5, 2.54]])
    x0 = np.array([6.646, 1.912, 0.033])  # 9 cm from the first vertex, which lies behind-right of it
    ref = path_reference(x0, path, (7.5, 2.54, -math.pi / 2), cfg)
    assert np.allclose(ref[0, :2], x0[:2])
    moving = np.r_[False, np.hypot(*np.diff(ref[:, :2], axis=0).T) > 1e-12][1:]
    first = ref[1 : 1 + moving.sum()]
    ahead = np.hypot(first[:, 0] - 7.5, first[:, 1] - 2.54)
    assert np.all(np.diff(ahead) < 0)  # walking toward the goal from the first step on
    on_way = first[ahead > 1e-9]  # not yet arrived (there the goal yaw, as above)
    assert len(on_way) > 10
    assert np.all(_yaw_off(on_way[:, 2], math.atan2(0.2, 0.2)) < 0.75)  # along the path's segments, never backward
