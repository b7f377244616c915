"""`tandem experiment faults`: rows run a real stack, and their verdicts come from what was observed."""

from __future__ import annotations

import numpy as np

import shared_msgs as m
from bench.experiment_faults import ROWS, Ctx, Row, mcap_complete_messages, run_rows, select, table
from services.recorder.core import McapRecorder


def _recording(path, n):
    rec = McapRecorder(path)
    for k in range(n):
        t = m.SimTruth(
            header=m.Header(stamp_ns=k * 2_000_000, seq=k, source="sim"),
            position=np.array([0.01 * k, 1.0, 0.3]),
            quat=np.array([1.0, 0, 0, 0]),
        )
        rec.add("tandem/go2/sim/truth", m.encode(t))
    return rec


def test_complete_records_are_counted_from_the_framing_of_a_cut_file(tmp_path):
    n = 12_000  # several of the recorder's 1 MB chunks
    rec = _recording(tmp_path / "whole.mcap", n)
    rec.close()
    whole = mcap_complete_messages(tmp_path / "whole.mcap")
    assert whole["messages"] == n and whole["chunks"] >= 2 and whole["tail_bytes"] == 0
    data = (tmp_path / "whole.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])  # a kill -9 half-way through
    c = mcap_complete_messages(tmp_path / "cut.mcap")
    assert 0 < c["messages"] < n and 1 <= c["chunks"] < whole["chunks"] and c["tail_bytes"] > 0
    assert c["bad_chunks"] == 0
    assert mcap_complete_messages(tmp_path / "missing.mcap")["messages"] == 0


def test_row_selection_and_verdicts():
    assert select("kill9-lockstep-kinematic-planner") == ["kill9-lockstep-kinematic-planner"]
    assert set(select("forge-badstamp")) == {n for n in ROWS if n.startswith("forge-badstamp")}
    assert len(select("")) == len(ROWS) >= 20
    r = Row("x", "did")
    r.judge([(True, "a"), (False, "b: 3 contact ticks")])
    assert r.verdict == "FAIL" and r.missed == ["b: 3 contact ticks"]
    r.judge([(True, "a")])
    assert r.verdict == "pass" and not r.missed


def test_kill_and_forge_rows_report_what_the_stack_did(tmp_path):
    kill, forge = run_rows(["kill9-lockstep-kinematic-planner", "forge-badstamp-mission_stop"], Ctx(tmp_path))
    # kill -9 of the planner: the launcher notices, names it and exits non-zero; the robot's truth was heard
    assert kill.verdict != "error", kill.missed
    robot = kill.figures["robot"]
    assert robot["stack_time_s"] >= 2.5  # killed at 2.5 s of stack time, not before
    assert kill.exit_code == 1 and kill.noticed_s is not None and 0 < kill.noticed_s < 20
    assert "planner" in kill.up_said and "died" in kill.up_said
    assert (kill.verdict == "pass") == (not kill.missed)
    assert (robot["contact_ticks"] == 0) == (not any("contact" in x for x in kill.missed))
    # forged mission stops with bad stamps: the verdict follows what ended the run and what was counted
    assert forge.verdict != "error", forge.missed
    assert forge.figures["sent"] == 6  # 3 future, 3 zero stamps: no real mission/stop was sent to replay
    assert "no real message on the key to replay" in forge.did
    ended = (forge.figures["ended_by"] or {}).get("reason")
    assert (ended == "forged stop") == any("forged mission stop ended the run" in x for x in forge.missed)
    counted = forge.figures["counted_bad_by_sim_bridge"]
    assert (counted >= 6) == (not any("counted" in x for x in forge.missed))
    assert (forge.verdict == "pass") == (not forge.missed)
    md = table([kill, forge])
    assert md.count("\n") == 3 and "kill9-lockstep-kinematic-planner" in md


def test_unauthorised_row_drives_a_tls_stack(tmp_path):
    """A monitor's certificate (subscribe only) forging the command keys on `tandem up --listen tls/...`."""
    (r,) = run_rows(["forge-unauthorised-monitor"], Ctx(tmp_path))
    assert r.verdict != "error", r.missed
    f = r.figures
    assert f["session_opened"], f  # a valid certificate: its session opens, its puts go nowhere
    assert set(f["sent"]) == {"cmd_vel", "clock", "mission_stop", "low_cmd"} and min(f["sent"].values()) > 100, f
    assert (tmp_path / "forge-unauthorised-monitor" / "zenoh" / "router.json5").exists()  # the stack ran on TLS
    assert f["heard"]["cmd_vel"]["legit"] > 0  # the listener hears the planner meanwhile
    delivered = sum(v["forged"] for v in f["heard"].values())
    assert (delivered == 0) == (not any("delivered on the bus" in x for x in r.missed))
    assert (r.verdict == "pass") == (not r.missed)
