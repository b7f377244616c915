"""tandem up's warning line when a service overruns: from the ``late`` count in its health."""

from __future__ import annotations

import json

import numpy as np

from deploy.launcher import HealthBoard
from shared_msgs import Header, Health


def _health(service: str, late: int, worst: float, misses: int = 0) -> Health:
    return Health(
        header=Header(),
        service=service,
        deadline_misses=misses,
        input_ages_ms=np.zeros(0),
        detail_json=json.dumps({"late": late, "late_max_ms": worst}),
    )


def test_a_warning_each_time_late_grows_and_only_then():
    board = HealthBoard()
    seen: dict[str, int] = {}
    board.latest = {"wbc": _health("wbc", 0, 0.0), "planner": _health("planner", 0, 0.0)}
    assert board.overruns(seen) == []
    board.latest["wbc"] = _health("wbc", 3, 1.25, misses=1)
    (w,) = board.overruns(seen)
    assert w.startswith("wbc overran its deadline: 3 late releases") and "worst 1.25 ms" in w and "1 misses" in w
    assert board.overruns(seen) == []  # nothing new
    board.latest["wbc"] = _health("wbc", 5, 2.0)
    assert "2 late releases since the last report (5 in all" in board.overruns(seen)[0]
    board.latest["planner"] = Health(header=Header(), service="planner", input_ages_ms=np.zeros(0), detail_json="{bad")
    assert board.overruns(seen) == []  # an unreadable detail is no warning (and no crash)
