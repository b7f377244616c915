"""Walls as barriers: tangent circles, and an operator driving at a wall never reaches it."""

import numpy as np

from services.planner.core.config import PlannerConfig
from services.planner.core.models import unicycle_step
from services.planner.core.supervisor import Inputs, PlannerSupervisor, SupervisorConfig
from services.planner.core.walls import room_walls, wall_circles


def test_tangent_circles_touch_the_nearest_walls_from_behind():
    w = room_walls(8.1, 5.4)
    c = wall_circles([6.0, 5.2], w, radius=50.0, max_range=2.5, max_n=2)
    assert c.shape == (2, 3)
    # the top wall first (0.2 m), its circle tangent at (6, 5.4) and lying above it
    np.testing.assert_allclose(c[0], [6.0, 55.4, 50.0])
    np.testing.assert_allclose(c[1], [58.1, 5.2, 50.0])
    # the robot's distance to each circle's surface is its distance to that wall
    surf = np.hypot(6.0 - c[:, 0], 5.2 - c[:, 1]) - c[:, 2]
    np.testing.assert_allclose(surf, [0.2, 2.1], atol=1e-9)
    assert len(wall_circles([4.0, 2.7], w, max_range=2.5)) == 0  # nothing near the middle of the room
    assert len(wall_circles([0.3, 0.2], w, max_n=1)) == 1


def test_operator_driving_at_a_wall_is_stopped_short_of_it(lab):
    """Shared mode, the operator pushing full speed at the top wall for 15 s: the robot stays inside."""
    cfg = PlannerConfig(horizon=30)
    sup = PlannerSupervisor(cfg, SupervisorConfig())
    walls = room_walls(*lab.world.size)
    x = np.array([1.0, 4.6, np.pi / 2])  # facing the top wall (y = 5.4), no cylinder near
    ys = []
    for _ in range(150):
        d = sup.release(
            Inputs(
                pose=tuple(x),
                pose_age_ms=50.0,
                obstacles=lab.obstacles_array(),
                obstacles_age_ms=50.0,
                goal=(1.0, 5.3, np.pi / 2),
                teleop=(0.4, 0.0, True, False),
                teleop_age_ms=10.0,
                walls=walls,
            )
        )
        x = unicycle_step(x, np.array([d.v, d.omega]), cfg.ts)
        ys.append(x[1])
    gap = lab.world.size[1] - max(ys)
    # the guard's inner barrier for a wall: robot radius + margin from the wall's surface
    assert gap >= cfg.robot_radius + cfg.hard_margin - 1e-6, gap
    # and without walls the same operator leaves the room (the check above is not vacuous)
    sup2 = PlannerSupervisor(cfg, SupervisorConfig())
    x = np.array([1.0, 4.6, np.pi / 2])
    for _ in range(150):
        d = sup2.release(
            Inputs(
                pose=tuple(x),
                pose_age_ms=50.0,
                obstacles=lab.obstacles_array(),
                obstacles_age_ms=50.0,
                goal=(1.0, 5.3, np.pi / 2),
                teleop=(0.4, 0.0, True, False),
                teleop_age_ms=10.0,
            )
        )
        x = unicycle_step(x, np.array([d.v, d.omega]), cfg.ts)
    assert x[1] > lab.world.size[1] - cfg.robot_radius
