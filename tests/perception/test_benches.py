"""The perception bench and eval run and print the keys their docs and tables read (tiny runs)."""

from __future__ import annotations

import json

from bench import eval_perception
from bench import perception as bench_perception


def test_bench_json_keys(capsys):
    assert bench_perception.main(["--frames", "7", "--lidar", "synthetic", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("median_ms", "p99_ms", "baseline_median_ms", "baseline_p99_ms", "ratio", "cpu_total", "cpu_baseline"):
        assert k in out
    for part in ("kiss_icp_step", "detection_step", "total", "baseline_kiss_register_frame"):
        assert set(out[part]) == {"median_ms", "p99_ms", "mean_ms"}
    assert out["frames_timed"] == 2 and out["lidar"] == "synthetic"  # 7 frames, the first 5 bootstrap the map


def test_eval_figures(capsys):
    assert eval_perception.main(["--distance", "1.0", "--lidar", "synthetic", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    for k in ("drift_percent", "yaw_drift_deg", "centre_error_cm_max", "missed", "false_obstacles"):
        assert k in r
    assert r["frames"] > 20 and r["bad_input"] == {} and r["drift_percent"] < 5.0
