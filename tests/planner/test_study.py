"""The study's operators, tables and the random labs' feasibility check (no stack runs)."""

from __future__ import annotations

import numpy as np

from bench.experiment_planner import feasible
from bench.experiment_study import aggregate, operator_cfg, simulated_operators, tables
from services.common.gridpath import grid_path


def test_twelve_operators_mix_human_like_and_boltzmann_reproducibly() -> None:
    ops = simulated_operators(12)
    assert ops == simulated_operators(12)
    kinds = [o["model"] for o in ops]
    assert kinds.count("human") == 10 and kinds.count("boltzmann") == 2
    for o in ops:
        cfg = operator_cfg(o)  # validated by the scenario's ranges
        assert cfg.model == o["model"] and cfg.seed == o["seed"]
        if o["model"] == "human":
            assert 0.2 <= cfg.reaction_delay <= 0.4


def test_tables_count_per_mode_and_per_operator() -> None:
    ops = simulated_operators(1)
    rows = [
        {"operator": "S01", "model": "human", "scenario": s, "mode": m, "reached": r, "contacts": c,
         "time_to_goal_s": 20.0 if r else None, "min_obstacle_distance_m": 0.4, "min_clearance_m": cl,
         "collisions": 0, "fell": False, "wall_collisions": 0, "min_wall_distance_m": 0.5}
        for s, m, r, c, cl in (
            ("lab_gA", "shared", True, 0, 0.2), ("lab_gB", "shared", True, 0, 0.1),
            ("lab_gA", "baseline", True, 3, -0.01), ("lab_gB", "baseline", False, 0, 0.05),
        )
    ]  # fmt: skip
    agg = aggregate(rows)
    assert agg["shared"]["reached"] == 2 and agg["shared"]["contacts"] == 0
    assert agg["baseline"]["reached"] == 1 and agg["baseline"]["trials_with_contact"] == 1
    assert agg["baseline"]["min_clearance_m"] == -0.01
    md = tables({"operators": ops, "trials": rows, "aggregate": agg})
    assert "| S01 | human | baseline | 1/2 | 3 | -0.010 |" in md
    assert "| shared | 2 | 2/2 | 0 (0) |" in md


def test_grid_path_feasibility_needs_the_clearance() -> None:
    wall = np.array([[2.0, y, 0.125] for y in np.arange(0.0, 4.01, 0.3)])  # a fence across the room
    assert grid_path((0.5, 2.0), (3.5, 2.0), wall, (4.0, 4.0), 0.155) is None
    gap = wall[np.abs(wall[:, 1] - 2.1) > 0.4]  # centres 1.5 and 2.7 remain: 0.95 m between surfaces
    path = grid_path((0.5, 2.0), (3.5, 2.0), gap, (4.0, 4.0), 0.155)
    assert path is not None
    d = np.min(np.hypot(path[:, None, 0] - gap[None, :, 0], path[:, None, 1] - gap[None, :, 1]) - 0.125, axis=1)
    assert d[1:-1].min() >= 0.155
    assert grid_path((0.5, 2.0), (3.5, 2.0), gap, (4.0, 4.0), 0.5) is None  # 2 x 0.5 m does not fit in 0.95 m
    assert feasible(0)
