"""The stalemate breaker: layouts where the CBF-filtered blend stalls are resolved in shared mode
with no footprint contact (the kinematic closed loop, lockstep), and the paper profile keeps the
paper's behaviour (no detour)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.eval_planner import config_from_scenario, run_closed_loop
from services.common.scenario import GoalCfg, Obstacle, OperatorCfg, RobotCfg, RunCfg, Scenario, WorldCfg
from services.planner.core.config import PlannerConfig, resolve_profile
from services.planner.core.detour import detour_path, path_reference


def goal_behind_cylinder() -> Scenario:
    """An operator who drives straight at a goal hidden behind a cylinder: the barrier holds it in front."""
    return Scenario(
        name="goal-behind-cylinder",
        world=WorldCfg(size=(6.0, 4.0), obstacles=(Obstacle(3.0, 2.0, 0.3),)),
        robot=RobotCfg(start=(1.0, 2.0, 0.0)),
        goal=GoalCfg(pose=(4.6, 2.0, 0.0)),
        operator=OperatorCfg(model="straight", seed=1),
        run=RunCfg(time_limit=40.0),
    )


def goal_yaw_into_wall() -> Scenario:
    """The paper's Boltzmann operator along the top wall toward a goal whose yaw (+pi/2) faces that wall:
    its goal-yaw term turns it into the wall and the wall's barrier holds it."""
    obstacles = tuple(
        Obstacle(x, y, 0.125)
        for x, y in ((2.0, 1.3), (2.1, 3.9), (3.0, 2.6), (3.3, 0.6), (3.6, 4.6), (4.3, 1.6), (4.4, 3.5))
        + ((5.4, 2.6), (5.7, 0.9), (5.9, 4.2))
    )
    return Scenario(
        name="goal-yaw-into-wall",
        world=WorldCfg(size=(8.1, 5.4), obstacles=obstacles),
        robot=RobotCfg(start=(5.0, 4.9, 0.0)),
        goal=GoalCfg(pose=(7.4, 4.0, 1.5708)),
        operator=OperatorCfg(model="boltzmann", seed=1),
        run=RunCfg(time_limit=40.0),
    )


@pytest.mark.parametrize("layout", [goal_behind_cylinder, goal_yaw_into_wall])
def test_stalemate_layout_is_resolved_in_shared_mode_without_contact(layout) -> None:
    sc = layout()
    stuck = run_closed_loop(sc, config_from_scenario(sc, mode="shared", detour=False))
    assert not stuck["reached"], "the layout must be a stalemate without the detour"
    out = run_closed_loop(sc, config_from_scenario(sc, mode="shared"))
    assert out["reached"], out["final_goal_distance_m"]
    assert out["contacts"] == 0, out["min_clearance_m"]


def test_paper_profile_has_no_detour() -> None:
    assert resolve_profile(PlannerConfig(profile="paper")).detour is False
    assert PlannerConfig().detour is True


def test_detour_path_keeps_the_inner_barrier_clearance_and_the_reference_follows_it() -> None:
    cfg = PlannerConfig()
    obs = np.array([[3.0, 2.0, 0.3]])
    path = detour_path((1.0, 2.0, 0.0), (4.6, 2.0, 0.0), obs, cfg)
    assert path is not None
    clear = np.hypot(path[:, 0] - 3.0, path[:, 1] - 2.0) - 0.3
    assert clear.min() >= cfg.robot_radius + cfg.hard_margin + cfg.plan_margin - 1e-9
    ref = path_reference((1.0, 2.0, 0.0), path, (4.6, 2.0, 0.0), replace(cfg, horizon=200))
    step = np.hypot(*np.diff(ref[:, :2], axis=0).T)
    assert step.max() <= cfg.v_ref * cfg.ts + 1e-9  # walked at v_ref
    assert np.allclose(ref[-1, :2], (4.6, 2.0), atol=1e-6)  # reaches the goal within 20 s of horizon


def test_a_detour_with_escape_starts_from_inside_the_clearance_and_climbs_out_first():
    """The legged study's stalemate (lab gA, operator S04): the base tracked its command loosely and
    stood 0.34 m from a cylinder's centre, inside the detour's clearance, where no grid path can
    start. With ``detour_escape`` the detour climbs out, never nearer to the surface than the start,
    then keeps the clearance to the goal."""
    cfg = resolve_profile(PlannerConfig(detour_escape=True))
    assert (
        detour_path(
            np.array([4.081, 1.858, 0.433]),
            np.array([7.4, 1.4, 0.0]),
            np.array([[4.286, 1.573, 0.135]]),
            resolve_profile(PlannerConfig()),
        )
        is None
    )  # the default: no detour from inside
    cyl = np.array([[4.286, 1.573, 0.135], [5.396, 2.586, 0.125], [2.988, 2.595, 0.125], [3.284, 0.598, 0.123]])
    x = np.array([4.081, 1.858, 0.433])
    goal = np.array([7.4, 1.4, 0.0])
    clearance = cfg.robot_radius + cfg.hard_margin + cfg.plan_margin
    surface = np.hypot(*(x[:2] - cyl[0, :2])) - cyl[0, 2]
    assert surface < clearance  # the start is inside
    path = detour_path(x, goal, cyl, cfg)
    assert path is not None
    assert np.allclose(path[0], x[:2]) and np.allclose(path[-1], goal[:2])
    d = np.min(
        np.hypot(path[:, None, 0] - cyl[None, :, 0], path[:, None, 1] - cyl[None, :, 1]) - cyl[None, :, 2], axis=1
    )
    out = int(np.argmax(d >= clearance - cfg.detour_resolution))
    assert out > 0 and np.all(d[out:-1] >= clearance - cfg.detour_resolution)  # out, then clear (to the grid)
    # on the way out the path never gets nearer to the surface than the start (grid cells: half a cell)
    assert np.all(d[1 : out + 1] >= surface - cfg.detour_resolution / 2)
    assert np.all(np.diff(d[1 : out + 1]) >= -1e-9)
    # without the escape no path starts there (what the planner met)
    from services.common.gridpath import grid_path

    lo = np.array([0.0, 0.0]) - 2.0
    shifted = cyl.copy()
    shifted[:, :2] -= lo
    assert grid_path(x[:2] - lo, goal[:2] - lo, shifted, (12.0, 8.0), clearance, 0.05, walls=False) is None
    assert (
        grid_path(x[:2] - lo, goal[:2] - lo, shifted, (12.0, 8.0), clearance, 0.05, walls=False, escape=True)
        is not None
    )


def test_a_detour_starts_between_the_inner_barrier_and_its_clearance_and_never_enters_the_barrier():
    """Random lab 143: the guard held the robot on a cylinder's inner barrier 0.445 m from the top
    wall, inside the detour's 0.45 m clearance, so no grid path started and it stood for 48 s. Such a
    shallow start climbs out by default; the path never comes nearer to any surface than the start,
    so never inside the inner barrier."""
    cfg = resolve_profile(PlannerConfig())
    assert cfg.detour_escape is False
    o = np.array([[4.17, 4.72, 0.125], [2.99, 3.94, 0.125], [4.4, 3.26, 0.125], [3.673, 55.4, 50.0]])
    x = np.array([3.673, 4.955, 0.046])
    goal = np.array([7.5, 3.895, 0.0])
    surface = np.hypot(o[:, 0] - x[0], o[:, 1] - x[1]) - o[:, 2]
    inner = cfg.robot_radius + cfg.hard_margin
    clearance = inner + cfg.plan_margin
    assert inner <= surface.min() < clearance
    path = detour_path(x, goal, o, cfg)
    assert path is not None and np.allclose(path[-1], goal[:2])
    d = np.min(np.hypot(path[:, None, 0] - o[None, :, 0], path[:, None, 1] - o[None, :, 1]) - o[None, :, 2], axis=1)
    assert np.all(d[1:] >= inner - cfg.detour_resolution / 2)  # never into the inner barrier (to the grid)
    assert np.all(d[1:] >= surface.min() - cfg.detour_resolution / 2)
