"""Every Tandem message type, the codec and the topic names. Nothing else defines wire formats."""

from . import topics
from .codec import (
    SCHEMA_VERSION,
    DecodeError,
    EncodeError,
    Header,
    decode,
    decode_any,
    encode,
    registry,
)
from .errors import TandemError
from .go2 import JOINT_NAMES, LEG_NAMES, BaseState, LidarScan, LowCmd, LowState
from .loco import LocoPlan
from .perception import Obstacles, Odometry
from .planner import CmdVel, PlannerStatus
from .sim import SimTruth
from .system import Clock, Health, LockstepDone, LockstepJoin, MissionGoal, MissionStop
from .teleop import TeleopCommand

__all__ = [
    "SCHEMA_VERSION",
    "DecodeError",
    "EncodeError",
    "Header",
    "decode",
    "decode_any",
    "encode",
    "registry",
    "JOINT_NAMES",
    "LEG_NAMES",
    "BaseState",
    "LidarScan",
    "LowCmd",
    "LowState",
    "LocoPlan",
    "Obstacles",
    "Odometry",
    "CmdVel",
    "PlannerStatus",
    "SimTruth",
    "Clock",
    "Health",
    "LockstepDone",
    "LockstepJoin",
    "MissionGoal",
    "MissionStop",
    "TeleopCommand",
    "topics",
    "TandemError",
]
