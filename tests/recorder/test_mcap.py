"""Recorder core: messages round-trip through MCAP with schemas; bad bytes never recorded."""

from __future__ import annotations

import numpy as np
import pytest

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


def _truth(k, x, y, contacts=0, walls=0):
    return m.SimTruth(
        header=m.Header(stamp_ns=k * 2_000_000, seq=k, source="sim"),
        position=np.array([x, y, 0.3]),
        quat=np.array([1.0, 0, 0, 0]),
        obstacle_contacts=contacts,
        wall_contacts=walls,
    )


def test_summary_walls_close_calls_health_and_stop(tmp_path):
    rec = McapRecorder(tmp_path / "run.mcap")
    path = [(0.5, 1.0), (1.0, 1.0), (1.5, 0.2), (2.0, 0.2), (2.5, 1.0)]  # dips to 0.2 m from the wall y = 0
    for k, (x, y) in enumerate(path):
        rec.add("tandem/go2/sim/truth", m.encode(_truth(k, x, y, walls=int(k in (2, 3)))))
    h = m.Health(header=m.Header(stamp_ns=0, source="wbc"), service="wbc", deadline_misses=3, compute_ms_p99=0.9)
    rec.add("tandem/go2/health/wbc", m.encode(h))
    rec.add("tandem/go2/mission/stop", m.encode(m.MissionStop(header=m.Header(stamp_ns=6_000_000, source="teleop"))))
    rec.close()
    s = summarize(tmp_path / "run.mcap", goal=(9.0, 9.0, 0.0), obstacles=np.array([[1.0, 1.25, 0.1]]), room=(5.0, 3.0))
    assert not s["reached"] and s["time_to_goal_s"] is None
    assert s["min_wall_distance_m"] == 0.2 and s["wall_collisions"] == 1
    assert s["close_calls"] == 1  # (1.0, 1.0): 0.15 m from the obstacle surface, within 0.2 m
    assert s["path_length_m"] > 2.0
    assert s["deadline_misses"] == {"wbc": 3} and s["compute_ms_p99"] == {"wbc": 0.9}
    assert s["ended_by"]["by"] == "teleop" and s["ended_by"]["t_s"] == 0.006
    assert "planner_solve_ms" not in s


def test_empty_recording_summarises_to_nothing_reached(tmp_path):
    McapRecorder(tmp_path / "run.mcap").close()
    s = summarize(tmp_path / "run.mcap", goal=(1.0, 1.0, 0.0))
    assert s["reached"] is False and s["collisions"] is None and s["recorded_truth_samples"] == 0


def test_schema_and_topic_filter(tmp_path):
    import json

    from services.recorder.core.mcap_io import schema_of

    sch = json.loads(schema_of(m.SimTruth))
    pos = next(f for f in sch["fields"] if f["name"] == "position")
    assert sch["type"] == "SimTruth" and pos == {
        "name": "position",
        "kind": "array",
        "unit": "m",
        "doc": "",
        "dtype": "<f8",
        "shape": [3],
    }
    rec = McapRecorder(tmp_path / "run.mcap")
    rec.add("tandem/go2/sim/truth", m.encode(_truth(0, 0.0, 0.0)))
    rec.add("tandem/go2/health/wbc", m.encode(m.Health(header=m.Header(source="wbc"), service="wbc")))
    rec.close()
    assert [n for n, _ in read_run(tmp_path / "run.mcap", {"health"})] == ["health/wbc"]
    assert rec.per_topic == {"tandem/go2/sim/truth": 1, "tandem/go2/health/wbc": 1}


def test_plot_run_writes_the_figures_and_names_a_missing_recording(tmp_path):
    from services.recorder.plot import NoRecording, main, plot_run

    rec = McapRecorder(tmp_path / "run" / "run.mcap")
    for k in range(20):
        rec.add("tandem/go2/sim/truth", m.encode(_truth(k, 0.1 * k, 1.0)))
        st = m.PlannerStatus(header=m.Header(stamp_ns=k * 2_000_000, source="planner"), theta_hat=np.ones(4))
        rec.add("tandem/go2/planner/status", m.encode(st))
    rec.close()
    files = plot_run(tmp_path / "run")
    assert files and all(f.exists() and f.suffix == ".png" for f in files)
    with pytest.raises(NoRecording, match="no recording"):
        plot_run(tmp_path / "empty")
    assert main([str(tmp_path / "empty")]) == 2


def test_the_senders_seq_gaps_are_counted_per_topic_and_source(tmp_path):
    """What never reached the recorder (the router's drops in real time) is counted from each
    sender's seq; a sender that comes back from a lower seq (a restart) is no gap, nor is another
    source on the same key."""
    rec = McapRecorder(tmp_path / "run.mcap")
    key = "tandem/go2/sim/truth"
    for seq in (0, 1, 2, 5, 6, 10):  # 3, 4 and 7, 8, 9 lost: 5 messages
        rec.add(key, m.encode(_truth(seq, 0.0, 0.0)))
    restarted = _truth(11, 0.0, 0.0)
    restarted.header = m.Header(stamp_ns=restarted.header.stamp_ns, seq=0, source="sim")
    rec.add(key, m.encode(restarted))
    other = _truth(12, 0.0, 0.0)
    other.header = m.Header(stamp_ns=other.header.stamp_ns, seq=40, source="other")
    rec.add(key, m.encode(other))
    rec.add(key, b"\x00junk")  # rejected: no seq to judge
    st = m.PlannerStatus(header=m.Header(stamp_ns=1_000_000, seq=3, source="planner"), solve_ms=1.5)
    rec.add("tandem/go2/planner/status", m.encode(st))
    rec.close()
    assert rec.gaps == 5
    assert rec.gaps_per_topic == {key: 5}
    assert rec.count == 9 and rec.bad == 1
