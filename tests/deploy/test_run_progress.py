"""The progress of a tandem up run: whole seconds of stack time of the run's limit, from the sim's truth."""

from __future__ import annotations

import io

import numpy as np

from deploy.launcher import HealthBoard
from deploy.run_progress import RunProgress, stack_seconds
from shared_msgs import Header, SimTruth


def _truth(t_s: float) -> SimTruth:
    return SimTruth(header=Header(stamp_ns=int(t_s * 1e9)), position=np.array([1.0, 2.0, 0.3]))


def test_stack_time_steps_with_eta_when_piped() -> None:
    out = io.StringIO()
    board = HealthBoard()
    rp = RunProgress(60.0, stream=out)
    assert stack_seconds(board) == 0.0
    rp.show(board, "", ["[tandem] planner   RUNNING"])  # nothing reached yet: only the table
    board.truth = _truth(12.4)
    line = board.progress((5.0, 2.0, 0.0), 60.0)
    rp.show(board, line, [])
    board.truth = _truth(12.9)
    rp.show(board, board.progress(None, 60.0), [])  # the same whole second: no new line
    board.truth = _truth(75.0)
    rp.show(board, board.progress(None, 60.0), [])
    rp.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "[tandem] planner   RUNNING"
    assert lines[1].startswith("[run] 12/60 (20 %)") and "ETA " in lines[1]
    assert "to goal  4.00 m" in lines[1] and "t = " not in lines[1]
    assert lines[2].startswith("[run] 60/60 (100 %)")
    assert len(lines) == 3


def test_without_a_time_limit_the_plain_status_line() -> None:
    out = io.StringIO()
    board = HealthBoard()
    board.truth = _truth(3.0)
    rp = RunProgress(0.0, stream=out)
    rp.show(board, board.progress(None, 0.0), ["[tandem] row"])
    assert out.getvalue().splitlines()[0].startswith("[tandem] t =    3.0 s")
    assert out.getvalue().splitlines()[1] == "[tandem] row"


def test_disabled_shows_only_the_table() -> None:
    out = io.StringIO()
    board = HealthBoard()
    board.truth = _truth(3.0)
    rp = RunProgress(10.0, enabled=False, stream=out)
    rp.show(board, board.progress(None, 10.0), ["[tandem] row"])
    assert out.getvalue().splitlines() == ["[tandem] row"]
