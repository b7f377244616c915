import json

from bench import eval_planner
from bench import planner as bench_planner


def test_eval_json_has_the_documented_keys(capsys):
    rc = eval_planner.main(["--scenario", "short_corridor", "--json"])
    out = json.loads(capsys.readouterr().out)
    for k in (
        "reached",
        "time_to_goal_s",
        "final_goal_distance_m",
        "min_obstacle_distance_m",
        "collisions",
        "contacts",
        "min_clearance_m",
        "solve_ms",
        "failed_solves",
        "theta_hat_final",
        "n_decision_variables",
    ):
        assert k in out
    assert set(out["solve_ms"]) == {"median", "p95", "p99", "max"}
    assert rc == 0 and out["reached"] and out["contacts"] == 0 and out["min_clearance_m"] > 0


def test_bench_json_smoke(capsys):
    assert bench_planner.main(["--steps", "4", "--no-converged", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in (
        "median_ms",
        "p99_ms",
        "reference_median_ms",
        "baseline_median_ms",
        "ratio",
        "max_constraint_violation",
        "n_decision_variables",
    ):
        assert k in out
    assert out["n_decision_variables"] == 803
