"""CPU pinning of the 500 Hz loops from the stack file (``cpu = N`` on a service).

On a machine with enough cores, each service with a ``cpu`` gets that core to itself and every
other process of the stack (the router, the other services) runs on the cores nobody pinned:
the 500 Hz loops never wait behind a 10 Hz solve. "Enough" is one core per pinned service
plus at least one for the rest, and every named core present. Otherwise nothing is pinned
and :func:`plan_pinning` says why (on two cores the bridge and the wbc would leave no core
for the router they talk through). Pinning applies to wall-clock runs only (``--realtime``,
the robot), like the priorities: in lockstep nothing depends on who runs where.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field

from .stack import ServiceSpec

__all__ = ["PinPlan", "plan_pinning", "allowed_cpus"]


def allowed_cpus() -> list[int]:
    """The cores this process may run on."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return list(range(os.cpu_count() or 1))


@dataclass
class PinPlan:
    """Which cores each process gets (empty: no pinning), and what to say about it."""

    by_service: dict[str, frozenset[int]] = field(default_factory=dict)
    rest: frozenset[int] = frozenset()  # the router and the unpinned services
    message: str = ""

    @property
    def active(self) -> bool:
        return bool(self.by_service)

    def cpus_for(self, name: str) -> frozenset[int] | None:
        """The cores of service ``name`` ("router" for the router); None: leave its affinity alone."""
        if not self.active:
            return None
        return self.by_service.get(name, self.rest)


def plan_pinning(specs: Sequence[ServiceSpec], cpus: Sequence[int]) -> PinPlan:
    """The pinning of ``specs`` (the services this run starts) on the allowed ``cpus``."""
    want = {s.name: s.cpu for s in specs if s.cpu >= 0}
    if not want:
        return PinPlan()
    listed = ", ".join(f"{n} on core {c}" for n, c in want.items())
    have = sorted(cpus)
    need = len(set(want.values())) + 1
    clash = len(set(want.values())) < len(want)
    missing = sorted(set(want.values()) - set(have))
    if clash or missing or len(have) < need:
        if clash:
            why = "two services name the same core"
        elif len(have) < need:
            why = f"{len(have)} cores allowed, {need} needed (one per pinned loop and one for the router and the rest)"
        else:
            why = f"core {missing[0]} is not available (allowed: {have})"
        return PinPlan(message=f"CPU pinning: not applied ({listed} wanted): {why}; every process shares all cores")
    rest = frozenset(c for c in have if c not in want.values())
    by = {n: frozenset({c}) for n, c in want.items()}
    return PinPlan(by, rest, f"CPU pinning: {listed}; the router and the other services on cores {sorted(rest)}")


def set_affinity(cpus: frozenset[int] | None) -> None:
    """In a child between fork and exec: restrict it to ``cpus`` (None: unchanged); errors are the parent's to see."""
    if cpus is None:
        return
    try:
        os.sched_setaffinity(0, cpus)
    except (AttributeError, OSError):
        pass


def applied(pid: int) -> list[int] | None:
    """The cores process ``pid`` may run on now, or None if it is gone."""
    try:
        return sorted(os.sched_getaffinity(pid))
    except (AttributeError, OSError):
        return None
