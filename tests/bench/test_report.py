"""Result tables with units; a sentence for every non-zero failure count and none for a zero one."""

from __future__ import annotations

import subprocess
import sys

from bench.report import failure_sentences, fmt, quantity_table
from tests.conftest import REPO, env


def test_table_has_meaning_value_and_unit_rows():
    t = quantity_table(
        {"time_to_goal_s": 9.53, "reached": True, "extra": [1.0, 2.0]},
        {"reached": ("goal reached", ""), "time_to_goal_s": ("time to the goal", "s")},
    ).splitlines()
    assert t[0].startswith("| quantity") and t[0].endswith("| unit |")
    assert t[2].startswith("| goal reached") and "yes" in t[2] and t[2].endswith("| - |")
    assert "time to the goal" in t[3] and "9.53" in t[3] and t[3].endswith("| s |")
    assert "extra" in t[4] and "(1, 2)" in t[4]


def test_sentences_only_for_nonzero_counts():
    s = failure_sentences(
        {"contacts": 0, "failed_solves": 3, "fell": True, "missing": None},
        {"contacts": "{n} contacts.", "failed_solves": "{n} solves failed.", "fell": "the robot fell ({n})."},
    )
    assert s == ["3 solves failed.", "the robot fell (1)."]


def test_fmt():
    assert fmt(float("inf")) == "inf" and fmt(None) == "-" and fmt({"a": 1.23456}) == "a 1.235"


def test_eval_planner_prints_a_table_with_units():
    r = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "eval", "planner", "--scenario", "short_corridor"],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert "Traceback" not in r.stderr
    assert "| time to the goal" in r.stdout and "| s |" in r.stdout
    assert "| min footprint clearance to an obstacle" in r.stdout and "| m |" in r.stdout
    assert "[eval planner] " in r.stderr and "ETA" in r.stderr  # piped: plain progress lines
