"""Tandem runtime: Zenoh session, typed pub/sub, the release loop on the stack clock,
lockstep with logical execution time, health, liveliness, CLI helpers. See README.md."""

from .cli import ConfigError, NodeFactory, service_main, setup_logging
from .config import DEFAULT_ROUTER, RuntimeConfig, RuntimeConfigError, zenoh_config
from .io import LatestInput, Publisher, QueueInput
from .node import Node, NodeError
from .schedule import Schedule, ScheduleError
from .stats import RollingStats

__all__ = [
    "ConfigError",
    "service_main",
    "NodeFactory",
    "setup_logging",
    "DEFAULT_ROUTER",
    "RuntimeConfig",
    "RuntimeConfigError",
    "zenoh_config",
    "LatestInput",
    "Publisher",
    "QueueInput",
    "Node",
    "NodeError",
    "Schedule",
    "ScheduleError",
    "RollingStats",
]
