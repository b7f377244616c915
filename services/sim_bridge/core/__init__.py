"""Pure core of the sim bridge: MuJoCo physics, the Go2 low-level law, the L1 LiDAR, kinematic mode.

from services.sim_bridge.core import SimCore, SimCfg
core = SimCore("lab_gA", SimCfg())
out = core.step(low_cmd)          # one 2 ms tick -> TickOutputs(low_state, base_state, truth, lidar | None)
out = core.outputs()              # the current tick's outputs (at tick 0: the initial state)
"""

from .config import EstimatorNoiseCfg, KinematicCfg, LidarCfg, LowLevelCfg, SimBridgeError, SimCfg
from .estimator import EstimatorNoise
from .kinematic import Unicycle
from .lidar import L1Lidar, LidarFrame, PoseTrack
from .lowlevel import JointTargets, LowLevelController, validate_low_cmd
from .sim import SOURCE, SimCore, TickObserver, TickOutputs

__all__ = [
    "EstimatorNoiseCfg",
    "KinematicCfg",
    "LidarCfg",
    "LowLevelCfg",
    "SimBridgeError",
    "SimCfg",
    "EstimatorNoise",
    "Unicycle",
    "L1Lidar",
    "LidarFrame",
    "PoseTrack",
    "JointTargets",
    "LowLevelController",
    "validate_low_cmd",
    "SOURCE",
    "SimCore",
    "TickObserver",
    "TickOutputs",
]
