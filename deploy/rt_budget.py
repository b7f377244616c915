"""Which services get SCHED_FIFO in a wall-clock run: as many as the kernel's RT bandwidth carries.

Linux lets real-time (SCHED_FIFO) tasks use ``sched_rt_runtime_us`` of every
``sched_rt_period_us`` (950,000 of 1,000,000 by default) of a CPU. Past that the kernel *throttles*
them: every FIFO task waits until the period ends, up to 50 ms, and logs "sched: RT throttling
activated" once. A stack that wants more CPU than the machine has and runs every service at FIFO
therefore stalls its own 500 Hz loops for tens of milliseconds every second: measured on the 2-core
development VM, legged profile, ``tandem bench stack --duration 20`` (two runs each), every
service FIFO: 1,477-2,181 misses of the bridge and 2,435-2,943 of the wbc, the 500 Hz hop's p99
19-25 ms; the bridge, the wbc and the router FIFO and the rest at normal scheduling: 43-225 and
134-152 misses, p99 5.4-6.0 ms (the other services miss as much either way: the machine is full).

So the stack file states what each service needs in real time (``cores_needed``, measured with
``tandem bench stack``), and FIFO goes to the services in order of priority while their needs fit
in the cores this run may use x (the kernel's RT bandwidth - ``RT_HEADROOM``); the first that does
not fit, and every one below it, run at normal scheduling (a lower priority at FIFO would preempt a
higher one left at normal scheduling: the order of the stack file's priorities holds either way).
With enough cores everything gets its FIFO priority.

At normal scheduling the order is kept by ``nice``: the demoted services, highest priority first,
get ``DEMOTED_NICE`` (-8, -6, -4, -2, then 0), unless the stack file sets their ``nice``. Without it
every demoted service had nice 0 and the kernel shared what the FIFO ones left equally: on two cores,
legged, the 60 Hz SRB NMPC got as much as the 10 Hz perception and missed most of its releases, and
a walking robot whose plans come 0.05-0.5 s apart falls (``bench.loco_loop.ClosedLoop(srb_gap_s=...)``
at 0.5-0.6 m/s with turns: six of six seeds). Starved last, perception makes the planner stop the
robot on stale odometry instead: a stop, not a fall.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["DEMOTED_NICE", "RT_HEADROOM", "FifoPlan", "plan_fifo", "rt_bandwidth"]

RT_HEADROOM = 0.15  # of each core kept below the kernel's RT bandwidth for bursts (a fall, a slow solve)
DEMOTED_NICE = (-8, -6, -4, -2)  # nice of the services left at normal scheduling, highest priority first; then 0


def rt_bandwidth(proc: str = "/proc/sys/kernel") -> float:
    """The share of each CPU the kernel lets SCHED_FIFO tasks use (1.0: no limit)."""
    try:
        runtime = int(Path(proc, "sched_rt_runtime_us").read_text())
        period = int(Path(proc, "sched_rt_period_us").read_text())
    except (OSError, ValueError):
        return 0.95  # the kernel's default
    if runtime < 0 or period <= 0:  # -1: RT throttling disabled
        return 1.0
    return min(1.0, runtime / period)


@dataclass
class FifoPlan:
    """FIFO priority by process name (the others run at normal scheduling) and what to say."""

    fifo: dict[str, int] = field(default_factory=dict)
    demoted: list[str] = field(default_factory=list)
    nice: dict[str, int] = field(default_factory=dict)  # of the demoted: their order by nice
    budget_cores: float = 0.0
    used_cores: float = 0.0
    message: str = ""

    def priority(self, name: str, wanted: int) -> int:
        """The priority ``name`` runs at: ``wanted`` if it fits, else 0 (normal scheduling)."""
        return self.fifo.get(name, 0) if wanted > 0 else 0

    def nice_for(self, name: str, wanted: int) -> int:
        """The nice ``name`` runs at: the stack file's if it sets one, else its rank's if it was demoted."""
        return wanted if wanted != 0 else self.nice.get(name, 0)


def plan_fifo(wanted: Sequence[tuple[str, int, float]], n_cores: int, bandwidth: float) -> FifoPlan:
    """``wanted``: (name, FIFO priority, cores needed) of each process (priority 0: normal scheduling)."""
    budget = max(0.0, n_cores * (bandwidth - RT_HEADROOM))
    plan = FifoPlan(budget_cores=budget)
    rt = sorted((w for w in wanted if w[1] > 0), key=lambda w: -w[1])  # stable: the file's order on ties
    full = False
    for name, prio, need in rt:
        if not full and plan.used_cores + need <= budget + 1e-9:
            plan.fifo[name] = prio
            plan.used_cores += need
        else:
            full = True
            plan.demoted.append(name)
    for k, name in enumerate(plan.demoted):
        plan.nice[name] = DEMOTED_NICE[k] if k < len(DEMOTED_NICE) else 0
    if plan.demoted:
        plan.message = (
            f"SCHED_FIFO for {', '.join(plan.fifo) or 'nothing'} ({plan.used_cores:.2f} cores needed of "
            f"{budget:.2f}: {n_cores} cores x ({bandwidth:.2f} the kernel's RT bandwidth - "
            f"{RT_HEADROOM:.2f} headroom)); "
            f"normal scheduling for {', '.join(f'{n} (nice {plan.nice[n]})' for n in plan.demoted)}, their "
            "order kept by nice: with them at FIFO too the kernel would stall every FIFO task for up to 50 ms "
            "a second (RT throttling)"
        )
    return plan
