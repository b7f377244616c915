"""Hand-made plans, and the recorded inputs of a closed-loop trot, for the WBC tests."""

import numpy as np

from services.srb_mpc.core import gait as G
from services.srb_mpc.core.plan import PlanData, SRBSolution


def stand_plan(base_pos, t0: float = 0.0, n: int = 16, dt: float = 0.025, mass: float = 15.2064) -> PlanData:
    """Stand still at ``base_pos`` (x, y, z) [m], all four feet down sharing the weight, knot 0 at ``t0`` [s]."""
    pos = np.tile(np.asarray(base_pos, dtype=float), (n + 1, 1))
    z = np.zeros((n + 1, 3))
    grf = np.tile([0.0, 0.0, mass * 9.81 / 4], (n, 4))
    return PlanData(
        t0=t0,
        dt=dt,
        base_pos=pos,
        base_rpy=z.copy(),
        base_vel=z.copy(),
        base_omega=z.copy(),
        grf=grf,
        contact=np.ones((n, 4), np.uint8),
        footholds=np.zeros((4, 3)),
        gait=G.initial_gait_state(False),
        gait_cfg=G.GaitConfig(),
        cmd_v=0.0,
        cmd_omega=0.0,
        height_ref=float(pos[0, 2]),
        solution=SRBSolution(x=np.zeros((n + 1, 12)), u=grf, found=True, status="", iterations=0, solve_ms=0.0),
    )


def recorded_trot(duration: float, v: float, omega: float, cmd_start: float = 0.5) -> list[tuple]:
    """The (t, q, v, plan) of every WBC call of an in-process closed loop (stand-up, then a trot at
    (v, omega) from ``cmd_start``), to replay into other controllers."""
    from bench.loco_loop import ClosedLoop, LoopConfig

    loop = ClosedLoop()
    calls = []
    orig = loop.wbc.compute

    def rec(t, q, qd, plan):
        calls.append((t, np.array(q), np.array(qd), plan))
        return orig(t, q, qd, plan)

    loop.wbc.compute = rec
    loop.run(LoopConfig(duration=duration, v=v, omega=omega, cmd_start=cmd_start))
    return calls
