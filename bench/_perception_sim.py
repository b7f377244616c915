"""Frames for the perception eval from the sim bridge's core (in-process, kinematic mode).

``SimCore`` (services/sim_bridge, docs/sim_bridge.md) in kinematic mode: the base is the
unicycle of eq. (3) following our waypoint follower's (v, omega) each 2 ms tick; every
50th tick brings an L1 frame (mj_multiRay on the MuJoCo lab) and the bridge's
``go2/base_state`` (truth through its estimator-noise model) of the same tick.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from services.common.geometry import matrix_from_xyz_quat
from services.common.scenario import Scenario
from services.perception.core import BasePrior

Frame = tuple[Any, Any, Any, float, BasePrior, NDArray[np.float64]]  # points, times, sensor pose, period, prior, truth

__all__ = ["sim_source", "prior_from_base_state"]


def prior_from_base_state(bs: Any) -> BasePrior:
    """The perception prior of a ``BaseState`` message."""
    return BasePrior(
        np.asarray(bs.position, float),
        np.asarray(bs.quat, float),
        np.asarray(bs.lin_vel, float),
        np.asarray(bs.ang_vel, float),
    )


def sim_source(
    sc: Scenario,
    distance: float,
    speed: float,
    seed: int = 0,
    waypoints: Sequence[tuple[float, float]] | None = None,
) -> tuple[BasePrior, Iterator[Frame], str]:
    """(prior at the start, the frames until ``distance`` [m] is driven at ``speed`` [m/s], a description)."""
    from services.perception.synthetic import LAB_LOOP, waypoint_follower
    from services.sim_bridge.core import KinematicCfg, SimCfg, SimCore

    core = SimCore(sc, SimCfg(seed=seed, kinematic=KinematicCfg(enabled=True)))
    cmd = waypoint_follower(waypoints or LAB_LOOP, speed=speed)
    first = core.step(cmd_vel=(0.0, 0.0))  # the robot at the start, before it moves
    ref = prior_from_base_state(first.base_state)

    def frames() -> Iterator[Frame]:
        travelled = 0.0
        prev = None
        out = first
        while travelled < distance:
            tr: Any = out.truth
            yaw = float(tr.yaw)
            out = core.step(cmd_vel=cmd(core.t, (float(tr.position[0]), float(tr.position[1]), yaw)))
            now: Any = out.truth
            p = now.position
            if prev is not None:
                travelled += math.hypot(p[0] - prev[0], p[1] - prev[1])
            prev = (float(p[0]), float(p[1]))
            if out.lidar is not None:
                s = out.lidar
                truth = matrix_from_xyz_quat(now.position, now.quat)
                yield (
                    s.points,
                    s.time_offsets,
                    s.sensor_in_base,
                    s.frame_period,
                    prior_from_base_state(out.base_state),
                    truth,
                )

    return ref, frames(), f"sim_bridge SimCore L1 (mj_multiRay on the MuJoCo lab), kinematic mode, seed {seed}"
