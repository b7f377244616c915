"""The root of Tandem's errors.

Every error the project raises on purpose derives from :class:`TandemError`, so a caller
(a CLI, the launcher, a test) can catch "any Tandem error" in one place and show its
message instead of a traceback. Each package keeps its own subclass next to the code that
raises it (``ScenarioError``, ``DecodeError``, ``PlannerConfigError``, ...); most also derive
from ``ValueError`` because they report a bad value.

Messages name the bad value and, where there is a closed set, the valid choices; the
helpers below write them the same way everywhere::

    raise PlannerConfigError.choice("solver", cfg.solver, SOLVERS)
    -> solver: 'ipopt2' is not one of rti, ipopt

    raise ScenarioError.out_of_range("planner.horizon", 100000, 1, 400)
    -> planner.horizon: 100000 is outside [1, 400]
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeVar

__all__ = ["TandemError"]

E = TypeVar("E", bound="TandemError")


class TandemError(Exception):
    """Root of every error Tandem raises on purpose; the message says what is wrong."""

    @classmethod
    def choice(cls: type[E], key: str, value: object, choices: Iterable[object]) -> E:
        """``key: value is not one of a, b, c``."""
        return cls(f"{key}: {value!r} is not one of {', '.join(map(str, choices))}")

    @classmethod
    def out_of_range(cls: type[E], key: str, value: object, lo: object, hi: object, unit: str = "") -> E:
        """``key: value is outside [lo, hi] unit``."""
        u = f" {unit}" if unit else ""
        return cls(f"{key}: {value!r} is outside [{lo}, {hi}]{u}")
