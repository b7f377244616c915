"""Recorder core: messages round-trip through MCAP with schemas; bad bytes never recorded."""

from __future__ import annotations

import numpy as np

import shared_msgs as m
from services.recorder.core import McapRecorder, read_run, summarize


def test_mcap_round_trip_and_summary(tmp_path):
    rec = McapRecorder(tmp_path / "run.mcap")
    for k in range(50):
        t = m.SimTruth(
            header=m.Header(stamp_ns=k * 2_000_000, seq=k, source="sim"),
            position=np.array([0.1 * k, 1.0, 0.3]),
            quat=np.array([1.0, 0, 0, 0]),
            min_obstacle_distance=2.0 - 0.01 * k,
            obstacle_contacts=1 if 20 <= k < 23 else 0,
        )
        rec.add("tandem/go2/sim/truth", m.encode(t))
    rec.add("tandem/go2/sim/truth", b"\x00junk")
    st = m.PlannerStatus(header=m.Header(stamp_ns=1_000_000, source="planner"), solve_ms=1.5, theta_hat=np.ones(4))
    rec.add("tandem/go2/planner/status", m.encode(st))
    rec.close()
    assert rec.count == 51 and rec.bad == 1
    got = list(read_run(tmp_path / "run.mcap"))
    assert [n for n, _ in got].count("sim/truth") == 50
    assert [n for n, _ in got[:3]] == ["sim/truth", "planner/status", "sim/truth"]  # log-time order
    s = summarize(tmp_path / "run.mcap", goal=(4.5, 1.0, 0.0), tolerance=0.25)
    assert s["reached"] and abs(s["time_to_goal_s"] - 43 * 0.002) < 1e-9
    assert s["collisions"] == 1 and s["contact_ticks"] == 3
    assert abs(s["min_obstacle_distance_m"] - 1.51) < 1e-9
    assert s["planner_solve_ms"]["median"] == 1.5
    from mcap.reader import make_reader

    with open(tmp_path / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert {s.name for s in summary.schemas.values()} == {"SimTruth", "PlannerStatus"}
    assert all(s.encoding == "tandem-msgpack/1" for s in summary.schemas.values())
