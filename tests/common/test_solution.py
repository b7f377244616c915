"""services/common/solution.py: the shape every solver's answer shares."""

import dataclasses

import pytest

from services.common.solution import Solution


def test_solution_fields_are_keyword_only_and_subclassable():
    @dataclasses.dataclass(kw_only=True)
    class PlanSolution(Solution):
        plan: tuple[float, ...] = ()

    s = PlanSolution(found=True, status="ok", iterations=3, solve_ms=1.25, plan=(0.1, 0.2))
    assert isinstance(s, Solution) and s.found and s.iterations == 3 and s.plan == (0.1, 0.2)
    assert [f.name for f in dataclasses.fields(Solution)] == ["found", "status", "iterations", "solve_ms"]
    with pytest.raises(TypeError):
        Solution(True, "ok", 3, 1.25)  # type: ignore[misc]
