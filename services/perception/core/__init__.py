"""Pure perception core: KISS-ICP odometry, open3d obstacle detection, obstacle map."""

from .circle_fit import CircleFit, fit_circle
from .config import ConfigError, DetectionCfg, MapCfg, OdometryCfg, PerceptionConfig
from .detection import CircleDetection, FrameDetections, band_points, detect_in_band, detect_obstacles, remove_ground
from .obstacle_map import ObstacleMap, Track
from .odometry import BasePrior, LidarOdometry, OdometryEstimate
from .pipeline import FrameResult, PerceptionCore
from .scan import BadScan, PreparedScan, deskew, prepare_scan

__all__ = [
    "CircleFit",
    "fit_circle",
    "ConfigError",
    "DetectionCfg",
    "MapCfg",
    "OdometryCfg",
    "PerceptionConfig",
    "CircleDetection",
    "FrameDetections",
    "band_points",
    "detect_in_band",
    "detect_obstacles",
    "remove_ground",
    "ObstacleMap",
    "Track",
    "BasePrior",
    "LidarOdometry",
    "OdometryEstimate",
    "FrameResult",
    "PerceptionCore",
    "BadScan",
    "PreparedScan",
    "deskew",
    "prepare_scan",
]
