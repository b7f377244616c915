"""The perception bench and eval run and print the keys their docs and tables read (tiny runs)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench import eval_perception
from bench import perception as bench_perception
from bench._perception_sim import plan_loop
from services.common.scenario import ScenarioError, random_lab


def test_bench_json_keys(capsys):
    assert bench_perception.main(["--frames", "7", "--lidar", "synthetic", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("median_ms", "p99_ms", "baseline_median_ms", "baseline_p99_ms", "ratio", "cpu_total", "cpu_baseline"):
        assert k in out
    for part in ("kiss_icp_step", "detection_step", "total", "baseline_kiss_register_frame"):
        assert set(out[part]) == {"median_ms", "p99_ms", "mean_ms"}
    assert out["frames_timed"] == 2 and out["lidar"] == "synthetic"  # 7 frames, the first 5 bootstrap the map


def test_eval_figures(capsys):
    assert eval_perception.main(["--distance", "1.0", "--lidar", "synthetic", "--route", "lab_loop", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["scenarios"]) == 1 and out["summary"]["labs"] == 1
    r = out["scenarios"][0]
    for k in (
        "drift_percent",
        "yaw_drift_deg",
        "centre_error_cm_max",
        "missed",
        "false_obstacles",
        "process_median_ms",
        "process_cpu_median_ms",
    ):
        assert k in r
    assert r["frames"] > 20 and r["bad_input"] == {} and r["drift_percent"] < 5.0


def test_parse_seeds():
    assert eval_perception.parse_seeds("0..3,7") == [0, 1, 2, 3, 7]
    for bad in ("", "3..1", "a..b", "1,x"):
        with pytest.raises(ScenarioError, match="--random"):
            eval_perception.parse_seeds(bad)


def test_planned_drive_keeps_clear_of_every_obstacle_and_wall():
    for seed in (300, 301, 302):
        sc = random_lab(seed)
        wps = np.array(plan_loop(sc))
        obs = sc.obstacles_array()
        d = np.hypot(wps[:, None, 0] - obs[None, :, 0], wps[:, None, 1] - obs[None, :, 1]) - obs[None, :, 2]
        assert d.min() >= 0.45 - 0.05  # the clearance, less the grid resolution
        sx, sy = sc.world.size
        assert wps[:, 0].min() >= 0.45 and wps[:, 1].min() >= 0.45
        assert wps[:, 0].max() <= sx - 0.45 and wps[:, 1].max() <= sy - 0.45
        assert np.hypot(*np.diff(wps, axis=0).T).sum() > 20.0  # long enough for the eval's drive


@pytest.fixture(scope="module")
def unseen_labs() -> dict:
    """Labs the detection was not developed on (seeds outside 0..19 and 100..109), sim L1, 8 m each."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert eval_perception.main(["--random", "200,201", "--distance", "8", "--jobs", "2", "--json"]) == 0
    out: dict = json.loads(buf.getvalue())
    assert [r["scenario"] for r in out["scenarios"]] == ["random-lab-200", "random-lab-201"]
    return out


@pytest.mark.slow
def test_eval_on_unseen_random_labs_misses_nothing(unseen_labs):
    for r in unseen_labs["scenarios"]:
        assert r["map_walls"], r["scenario"]  # the detection the node runs: the room's walls known
        assert r["obstacles_within_4m"] >= 3, r["scenario"]  # the check is not empty
        assert r["missed"] == 0, (r["scenario"], r["missed_ids"])


@pytest.mark.slow
def test_eval_on_unseen_random_labs_at_most_one_false(unseen_labs):
    for r in unseen_labs["scenarios"]:
        assert r["false_obstacles"] <= 1, (r["scenario"], r["false_positions"])
