"""The run's figures mark its events: adaptation pauses, guard takeovers, guard interventions and
deadline misses, read from a real recording (McapRecorder) and drawn on real matplotlib axes."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

import shared_msgs as m
from services.recorder.core import McapRecorder
from services.recorder.core.summary import collect
from services.recorder.plot import events, mark_events, plot_run

PRE = "tandem/go2/"


def _record(path):
    rec = McapRecorder(path)
    for k in range(200):  # 20 s at 10 Hz
        t_ns = k * 100_000_000
        truth = m.SimTruth(
            header=m.Header(stamp_ns=t_ns, seq=k, source="sim"),
            position=np.array([0.5 + 0.02 * k, 1.0, 0.3]),
            quat=np.array([1.0, 0, 0, 0]),
            min_obstacle_distance=1.0,
            footprint_clearance=0.5,
            footprint_wall_clearance=0.5,
        )
        rec.add(PRE + "sim/truth", m.encode(truth))
        st = m.PlannerStatus(
            header=m.Header(stamp_ns=t_ns, seq=k, source="planner"),
            theta_hat=np.ones(4),
            lam=1.0 if 20 <= k < 40 or 100 <= k < 110 else 0.35,
            idle=20 <= k < 40,  # a pause 2..4 s
            guarded=k in (99, 150),  # the guard fired at 9.9 s and 15.0 s
            takeover=100 <= k < 110,  # a takeover 10..11 s
            mode="autonomy" if 100 <= k < 110 else "shared",
        )
        rec.add(PRE + "planner/status", m.encode(st))
        if k % 10 == 0:
            misses = 0 if k < 120 else 2 if k < 160 else 5  # +2 at 12 s, +3 at 16 s
            h = m.Health(
                header=m.Header(stamp_ns=t_ns, source="planner"),
                service="planner",
                deadline_misses=misses,
                stack_time_ns=t_ns,
            )
            rec.add(PRE + "health/planner", m.encode(h))
    rec.close()


def test_events_from_a_recording(tmp_path):
    _record(tmp_path / "run.mcap")
    ev = events(collect(tmp_path / "run.mcap"))
    assert ev["pauses"] == [pytest.approx((2.0, 4.0))]
    assert ev["takeovers"] == [pytest.approx((10.0, 11.0))]
    assert list(ev["guard_t"]) == pytest.approx([9.9, 15.0])
    assert ev["misses"] == [(pytest.approx(12.0), "planner", 2), (pytest.approx(16.0), "planner", 3)]


def test_every_event_in_the_legend_with_its_count(tmp_path):
    _record(tmp_path / "run.mcap")
    ev = events(collect(tmp_path / "run.mcap"))
    fig, ax = plt.subplots()
    mark_events(ax, ev)
    labels = ax.get_legend_handles_labels()[1]
    plt.close(fig)
    assert labels == [
        "no command: lambda = 1, adaptation paused (1)",
        "guard takeover: planner drives alone (1)",
        "guard fired: v cut at the inner barrier (2 ticks)",
        "deadline misses (5: planner)",
    ]


def test_an_eventless_run_marks_nothing(tmp_path):
    fig, ax = plt.subplots()
    mark_events(ax, {"pauses": [], "takeovers": [], "guard_t": np.zeros(0), "misses": []})
    assert ax.get_legend_handles_labels()[1] == []
    plt.close(fig)


def test_the_figures_of_a_run_with_every_event_are_written(tmp_path):
    _record(tmp_path / "run.mcap")
    made = plot_run(tmp_path)
    assert [p.name for p in made] == [
        "trajectory.png",
        "fig3_human_velocity.png",
        "fig5_theta_hat.png",
        "fig4_min_distance.png",
    ]
    assert all(p.stat().st_size > 10_000 for p in made)


def test_the_summary_counts_the_planners_interventions(tmp_path):
    from deploy.cli import planner_events_line
    from services.recorder.core.summary import planner_events

    _record(tmp_path / "run.mcap")
    ev = planner_events(collect(tmp_path / "run.mcap"))
    assert ev["guard_ticks"] == 2 and ev["takeovers"] == 1 and ev["first_takeover_s"] == pytest.approx(10.0)
    assert ev["takeover_s"] == pytest.approx(1.0) and ev["idle_spans"] == 1 and ev["idle_s"] == pytest.approx(2.0)
    assert ev["autonomy_s"] == pytest.approx(1.0) and ev["first_autonomy_s"] == pytest.approx(10.0)
    line = planner_events_line(ev)
    assert line.startswith("planner: guard fired 2 ticks, 1 takeovers (1 s, first at 10.0 s)")
    assert "in autonomy 1 s in 1 spans (first at 10.0 s)" in line and "operator idle 2 s" in line
