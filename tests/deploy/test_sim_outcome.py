"""The run summary takes how the run ended from the sim bridge's own outcome, not from the first
mission stop the recorder happened to record (a forged or stale one the clock master ignored)."""

from __future__ import annotations

import json

from deploy.supervise import SIM_OUTCOME_FILE, apply_sim_outcome


def _write(tmp_path, ended_by=None, complete=True):
    doc = {"complete": complete, "outcome": {"reached": False, "fell": False, "contacts": 0, "stack_time_s": 12.0}}
    if ended_by is not None:
        doc["ended_by"] = ended_by
    (tmp_path / SIM_OUTCOME_FILE).write_text(json.dumps(doc))


RECORDED = {"ended_by": {"reason": "forged stop", "by": "teleop", "t_s": 0.0}, "reached": False}


def test_a_recorded_stop_the_master_ignored_is_not_how_the_run_ended(tmp_path):
    _write(tmp_path)  # the master ended at its duration: no mission stop acted on
    out, note = apply_sim_outcome(RECORDED, tmp_path)
    assert note == ""
    assert out["ended_by"] == {"reason": "time limit or stop"}


def test_the_stop_the_master_acted_on_is_how_the_run_ended(tmp_path):
    acted = {"reason": "goal reached", "by": "teleop", "t_s": 16.6}
    _write(tmp_path, ended_by=acted)
    out, _ = apply_sim_outcome(RECORDED, tmp_path)
    assert out["ended_by"] == acted


def test_a_cut_outcome_keeps_the_recorders_word_and_says_so(tmp_path):
    _write(tmp_path, complete=False)  # the sim bridge died: its last periodic write cannot say how it ended
    out, note = apply_sim_outcome(RECORDED, tmp_path)
    assert out["ended_by"] == RECORDED["ended_by"]
    assert "did not finish its run" in note and out["truth_source"].startswith("sim_bridge (cut")
