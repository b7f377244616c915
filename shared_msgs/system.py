"""Stack-level messages: the clock, lockstep bookkeeping, health, mission goal."""

from __future__ import annotations

import numpy as np

from .codec import Header, array, f64, flag, i64, message, text, texts

__all__ = ["Clock", "LockstepJoin", "LockstepDone", "Health", "MissionGoal", "MissionStop"]


@message("Clock")
class Clock:
    """One tick of the stack clock (sim bridge -> all).

    Published on ``clock`` every tick (with ``delivered`` = the services due at this tick),
    and on ``clock/hz/<rate>`` at the release ticks of each joined rate only, so that a 10 Hz
    service wakes 10 times a second, not 500 (``delivered`` then covers the ticks since that
    rate's previous release).
    """

    header: Header
    tick: int = i64(0, "", "tick index k; stack time = k * period_ns")
    period_ns: int = i64(2_000_000, "ns", "tick period")
    lockstep: bool = flag(True, "True: logical execution time with a barrier; False: paced to wall time")
    delivered: list[str] = texts(
        "services whose outputs became visible since the receiver's previous release (their done reached the master)"
    )
    delivered_ticks: np.ndarray = array(
        "int64", (-1,), "ticks", "for each of delivered: the deadline tick of its newest visible outputs"
    )
    stop: bool = flag(False, "the clock master is ending the run; services stop after this tick")


@message("LockstepJoin")
class LockstepJoin:
    """A service announces its schedule to the clock master (service -> master, until ticks flow)."""

    header: Header
    service: str = text()
    rate_hz: float = f64(0.0, "Hz", "release rate")
    deadline_ticks: int = i64(0, "ticks", "output visible this many ticks after release; 0 = next release")
    copies: list[str] = texts("the master's streams it reads as copies at its rate (<topic>/hz/<rate>)")


@message("LockstepDone")
class LockstepDone:
    """A service delivered the outputs of its release (service -> master and all)."""

    header: Header
    service: str = text()
    release_tick: int = i64(0, "ticks")
    deadline_tick: int = i64(0, "ticks", "outputs stamped with this tick's time")


@message("Health")
class Health:
    """Per-service health at 1 Hz (service -> deploy tool)."""

    header: Header
    service: str = text()
    state: str = text("ok", "ok | degraded | fallback | stopped")
    rate_hz_target: float = f64(0.0, "Hz")
    rate_hz: float = f64(0.0, "Hz", "achieved release rate over the last window of stack time")
    releases: int = i64(0, "", "total releases")
    compute_ms_p50: float = f64(0.0, "ms")
    compute_ms_p99: float = f64(0.0, "ms")
    compute_ms_max: float = f64(0.0, "ms")
    deadline_misses: int = i64(0)
    bad_messages: int = i64(0, "", "inputs rejected by the codec or by the core's validation")
    input_names: list[str] = texts("subscribed topics, same order as input_ages_ms")
    input_ages_ms: object = array("<f8", (-1,), "ms", "age of the latest input; -1 = never received", finite=True)
    stack_time_ns: int = i64(0, "ns")
    detail_json: str = text("{}", "service-specific counters as a JSON object")


@message("MissionGoal")
class MissionGoal:
    """Target pose g of the task (deploy/UI -> planner, teleop)."""

    header: Header
    x: float = f64(0.0, "m")
    y: float = f64(0.0, "m")
    yaw: float = f64(0.0, "rad")
    tolerance: float = f64(0.25, "m")


@message("MissionStop")
class MissionStop:
    """Ask the clock master to end the run (e.g. the operator saw the robot reach the goal).

    A lockstep input of the master like any other: it ends the run at the tick where it
    becomes visible, so the end is as reproducible as the rest.
    """

    header: Header
    reason: str = text("", "why the run ends, e.g. 'goal reached'")
