"""The progress display: plain lines with counts and an ETA when the stream is not a terminal."""

import io

import pytest

from deploy.progress import Progress, _clock


def test_plain_lines_count_and_eta_when_piped() -> None:
    out = io.StringIO()
    with Progress(total=4, label="study", stream=out) as p:
        assert p.eta_s() is None
        p.advance(note="P01 shared: reached")
        p.advance()
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("[study] 1/4 (25 %)") and lines[0].endswith("- P01 shared: reached")
    assert lines[1].startswith("[study] 2/4 (50 %)") and "ETA " in lines[1] and "ETA --" not in lines[1]


def test_never_counts_past_the_total_and_rejects_negative_total() -> None:
    out = io.StringIO()
    p = Progress(total=1, label="x", stream=out)
    p.advance(3)
    assert p.done == 1 and p.eta_s() == 0.0
    with pytest.raises(ValueError, match="total"):
        Progress(total=-1, label="x")


def test_clock_format() -> None:
    assert _clock(0) == "0:00"
    assert _clock(75) == "1:15"
    assert _clock(3725) == "1:02:05"
