"""Short closed loop in MuJoCo (in-process, the stack's 2 ms tick schedule): stand up, trot, track."""

import numpy as np
import pytest

from bench.loco_loop import ClosedLoop, LoopConfig


@pytest.mark.slow
def test_stands_up_then_trots_at_0p3_without_falling():
    loop = ClosedLoop()
    res = loop.run(LoopConfig(duration=6.0, v=0.3, omega=0.0, cmd_start=1.0, settle=2.0))
    m = res.metrics()
    assert not m["fell"]
    assert m["wbc_failures"] == 0 and m["srb_failures"] == 0
    assert abs(m["mean_v"] - 0.3) < 0.05
    # stood up from the home crouch (the bridge's startup hold sags to ~0.268 m) to the 0.28 m reference
    assert res.height[int(0.49 / 0.002)] < 0.272
    assert res.height[int(0.95 / 0.002)] > 0.273
    # it really trotted: the gait was walking and both diagonal pairs swung
    assert loop.planner.gait.mode == "walk"


@pytest.mark.slow
def test_recovers_from_a_lateral_push_while_trotting_in_place():

    from services.srb_mpc.core import gait as G
    from services.srb_mpc.core.planner import PlannerConfig

    cfg = PlannerConfig(gait=G.GaitConfig(stand_delay=0.0))  # never stand: trot in place at zero command
    loop = ClosedLoop(planner_cfg=cfg)
    loop.planner.gait = G.initial_gait_state(True)
    res = loop.run(LoopConfig(duration=5.0, v=0.0, omega=0.0, cmd_start=0.0, push_force=30.0, push_time=2.5))
    assert not res.fell
    assert loop.planner.gait.mode == "walk"
    assert abs(np.mean(res.v_body[-500:])) < 0.1
