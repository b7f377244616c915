"""Topic names and Zenoh key expressions: ``tandem/<robot>/<topic>``.

Several robots and stacks share a LAN without crossing wires by choosing another
``robot`` name (the runtime's ``--robot`` flag, default ``go2``).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

from . import go2, loco, perception, planner, sim, system, teleop

__all__ = [
    "Topic",
    "ALL",
    "clock_for",
    "clock_for_rate",
    "rate_copy",
    "rate_suffix",
    "key",
    "health_key",
    "liveliness_key",
    "PREFIX",
]

PREFIX = "tandem"


@dataclass(frozen=True)
class Topic:
    name: str  # relative key, e.g. "go2/low_state"
    type: type  # message dataclass
    rate_hz: float  # nominal rate (0 = on change)


CLOCK = Topic("clock", system.Clock, 500)


def rate_suffix(rate: Fraction) -> str:
    """``hz/60``, or ``hz/200_3`` for 66.666... Hz: the last part of a rate's keys."""
    if not isinstance(rate, Fraction) or rate <= 0:
        raise ValueError(f"rate_suffix: expected a positive Fraction (exact_rate), got {rate!r}")
    return f"hz/{rate.numerator}" if rate.denominator == 1 else f"hz/{rate.numerator}_{rate.denominator}"


def rate_copy(topic: Topic, rate: Fraction) -> Topic:
    """``<topic>/hz/<rate>``: the clock master's copy of one of its 500 Hz streams, put only at the
    release ticks of that rate (see ``services.runtime.node``): what a slower follower reads instead of
    receiving every message."""
    return Topic(f"{topic.name}/{rate_suffix(rate)}", topic.type, float(rate))


def clock_for_rate(rate: Fraction) -> Topic:
    """``clock/hz/<rate>``: the ticks at which a service of this rate is released.

    ``rate`` is the exact rational the schedules use (``services.runtime.schedule.exact_rate``),
    written ``60`` or ``200_3`` for 66.666... Hz.
    """
    if not isinstance(rate, Fraction) or rate <= 0:
        raise ValueError(f"clock_for_rate: expected a positive Fraction (exact_rate), got {rate!r}")
    return Topic(f"clock/{rate_suffix(rate)}", system.Clock, float(rate))


def clock_for(rate: Fraction, tick_ns: int) -> Topic:
    """The clock a follower of ``rate`` listens to when the master ticks every ``tick_ns``: ``clock``
    itself at the master's own rate (the same ticks, the same deliveries: the master sends no copy
    of it), else ``clock/hz/<rate>``."""
    if rate == Fraction(10**9, tick_ns):
        return CLOCK
    return clock_for_rate(rate)


LOCKSTEP_JOIN = Topic("lockstep/join", system.LockstepJoin, 0)
LOCKSTEP_DONE = Topic("lockstep/done", system.LockstepDone, 0)
LOW_STATE = Topic("go2/low_state", go2.LowState, 500)
BASE_STATE = Topic("go2/base_state", go2.BaseState, 500)
LOW_CMD = Topic("go2/low_cmd", go2.LowCmd, 500)
LIDAR = Topic("go2/lidar", go2.LidarScan, 10)
ODOMETRY = Topic("perception/odometry", perception.Odometry, 10)
OBSTACLES = Topic("perception/obstacles", perception.Obstacles, 10)
TELEOP_COMMAND = Topic("teleop/command", teleop.TeleopCommand, 50)
CMD_VEL = Topic("planner/cmd_vel", planner.CmdVel, 10)
# every velocity command after the robot-side safety stage (services/safety): what the base uses
SAFE_CMD_VEL = Topic("safety/cmd_vel", planner.CmdVel, 50)
PLANNER_STATUS = Topic("planner/status", planner.PlannerStatus, 10)
LOCO_PLAN = Topic("loco/plan", loco.LocoPlan, 60)
MISSION_GOAL = Topic("mission/goal", system.MissionGoal, 0)
MISSION_STOP = Topic("mission/stop", system.MissionStop, 0)
SIM_TRUTH = Topic("sim/truth", sim.SimTruth, 500)
HEALTH = Topic("health", system.Health, 1)  # per service: health/<service>

ALL = (
    CLOCK,
    LOCKSTEP_JOIN,
    LOCKSTEP_DONE,
    LOW_STATE,
    BASE_STATE,
    LOW_CMD,
    LIDAR,
    ODOMETRY,
    OBSTACLES,
    TELEOP_COMMAND,
    CMD_VEL,
    SAFE_CMD_VEL,
    PLANNER_STATUS,
    LOCO_PLAN,
    MISSION_GOAL,
    MISSION_STOP,
    SIM_TRUTH,
    HEALTH,
)


def key(robot: str, topic: Topic | str) -> str:
    """Zenoh key expression of a topic for one robot."""
    name = topic.name if isinstance(topic, Topic) else topic
    return f"{PREFIX}/{robot}/{name}"


def health_key(robot: str, service: str) -> str:
    return f"{PREFIX}/{robot}/health/{service}"


def liveliness_key(robot: str, service: str) -> str:
    return f"{PREFIX}/{robot}/alive/{service}"
