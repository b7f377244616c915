"""The one shape of an optimiser's answer: the planner's NLP, the SRB NMPC and the WBC QP.

Each solver returns a subclass of :class:`Solution` that adds its own fields (the plan,
the forces, the joint command); the four fields here mean the same everywhere, so a node,
a bench or a test reads any solver's answer the same way::

    sol = solver.solve(problem)
    if not sol.found:
        log.warning("%s after %d iterations (%.2f ms)", sol.status, sol.iterations, sol.solve_ms)
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Solution"]


@dataclass(kw_only=True)
class Solution:
    """Outcome of one solve."""

    found: bool  # a usable answer: finite and accepted by the solver's own test
    status: str  # the solver's word for how it ended ("ok", "max_iter", "qp_failed", ...)
    iterations: int  # iterations actually run (SQP, interior-point or active-set, as the solver counts)
    solve_ms: float  # wall time of the solve [ms]
