"""CPU pinning of the 500 Hz loops from the stack file (``cpu = N`` on a service).

Two plans, chosen by :func:`plan_pinning` (``mode`` is ``tandem up --pinning auto|exclusive|off``):

* **exclusive**: on a machine with enough cores, each service with a ``cpu`` gets that core to
  itself and every other process of the stack (the router, the other services) runs on the
  cores nobody pinned: the 500 Hz loops never wait behind a 10 Hz solve. "Enough" is one core
  per pinned service plus at least one for the rest. A named core this process may not use is
  replaced by the next allowed core no loop names, and the plan says so.
* **shared** (``auto`` when exclusive does not fit, e.g. two cores and two loops): each pinned
  loop still runs on one core of its own (the loops take the allowed cores in the order of the
  cores they name: the stack file's 1 and 2 become 0 and 1), but the router and the other
  services may run on every core, the loops' included. A loop then never migrates and never
  shares its core with the other loop; the priorities decide who runs when. Measured on the 2-core
  development VM (docs/realtime.md, "Each 500 Hz loop on a core of its own"): the sim bridge's CPU
  a tick fell by a quarter to a half and the services' needs with it, and in six alternated pairs
  of 60 s real-time legged runs the robot got further in five (the goal reached in 3 of 6, against
  1 of 6 unpinned) with fewer misses a second in five; the price is the 500 Hz hop, about 1 ms
  longer at the median (the loop's two halves always on different cores).

``exclusive`` pins only when exclusive fits (the behaviour before shared plans); ``off`` never
pins. Otherwise nothing is pinned and the plan says why. Pinning applies to wall-clock runs only
(``--realtime``, the robot), like the priorities: in lockstep nothing depends on who runs where.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field

from .stack import ServiceSpec

__all__ = ["MODES", "PinPlan", "plan_pinning", "allowed_cpus"]

MODES = ("auto", "exclusive", "off")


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


def plan_pinning(specs: Sequence[ServiceSpec], cpus: Sequence[int], mode: str = "auto") -> PinPlan:
    """The pinning of ``specs`` (the services this run starts) on the allowed ``cpus``; ``mode``
    one of :data:`MODES` (the module docstring). Exclusive: a loop whose named core is not allowed
    here gets the next allowed core no loop names; shared: the loops take the allowed cores in the
    order of the cores they name. The plan says where each loop went."""
    if mode not in MODES:
        raise ValueError(f"CPU pinning: mode {mode!r} is not one of {', '.join(MODES)}")
    want = {s.name: s.cpu for s in specs if s.cpu >= 0}
    if not want:
        return PinPlan()
    listed = ", ".join(f"{n} on core {c}" for n, c in want.items())
    if mode == "off":
        return PinPlan(message=f"CPU pinning: off ({listed} in the stack file); every process shares all cores")
    have = sorted(cpus)

    def refused(why: str) -> PinPlan:
        return PinPlan(message=f"CPU pinning: not applied ({listed} wanted): {why}; every process shares all cores")

    if len(set(want.values())) < len(want):
        return refused("two services name the same core")
    if len(want) > len(have):
        return refused(f"{_cores(len(have))} allowed for {len(want)} pinned loops")
    if len(have) >= len(want) + 1:  # exclusive fits
        by = _place(want, have)
        rest = frozenset(have) - frozenset().union(*by.values())
        where = _where(want, by)
        return PinPlan(by, rest, f"CPU pinning: {where}; the router and the other services on cores {sorted(rest)}")
    short = f"{_cores(len(have))} allowed, {len(want) + 1} needed for the router and the rest to have one of their own"
    if mode == "exclusive":
        return refused(short)
    # shared: the loops take the allowed cores in the order of the cores they name (on two cores,
    # the stack file's 1 and 2 become 0 and 1)
    rank = {n: i for i, n in enumerate(sorted(want, key=lambda n: want[n]))}
    by = {n: frozenset({have[rank[n]]}) for n in want}
    return PinPlan(
        by,
        frozenset(have),
        f"CPU pinning: shared ({short}): {_where(want, by)}; the router and the other services on every core {have}",
    )


def _place(want: dict[str, int], have: list[int]) -> dict[str, frozenset[int]]:
    """Each loop on its named core if allowed, else on the next allowed core no loop names."""
    free = [c for c in have if c not in want.values()]
    return {n: frozenset({c if c in have else free.pop(0)}) for n, c in want.items()}


def _where(want: dict[str, int], by: dict[str, frozenset[int]]) -> str:
    """``sim_bridge on core 0 (core 1 in the stack file), ...``"""
    parts = []
    for n, cs in by.items():
        c = next(iter(cs))
        parts.append(f"{n} on core {c}" + ("" if c == want[n] else f" (core {want[n]} in the stack file)"))
    return ", ".join(parts)


def _cores(n: int) -> str:
    return "1 core" if n == 1 else f"{n} cores"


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
