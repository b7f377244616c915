"""The WBC follows a plan while it is young enough and inside its horizon, holds the stand otherwise; a
starved SRB NMPC (releases 0.05-0.35 s apart, as in real time on a loaded computer) is still tracked."""

import numpy as np
import pytest

from bench.loco_loop import TICK, ClosedLoop, LoopConfig
from services.go2_model import pin_state
from services.sim_bridge.core.config import LidarCfg, LowLevelCfg, SimCfg
from services.sim_bridge.core.sim import SimCore
from services.srb_mpc.core.planner import PlannerConfig
from services.wbc.core.command import NO_PLAN, to_low_cmd
from services.wbc.core.controller import WBCConfig
from services.wbc.core.factory import make_wbc

from .plans import stand_plan

FAST_TURNS = LoopConfig(duration=10.0, v=0.5, omega=0.0, cmd_start=1.0, schedule=[(4.0, 0.6, 0.6), (7.0, 0.4, -0.8)])


def test_a_plan_is_usable_within_its_timeout_and_never_past_its_horizon():
    wbc = make_wbc(WBCConfig(plan_timeout=0.3))
    plan = stand_plan((0.0, 0.0, 0.28), t0=1.0)  # horizon 16 x 25 ms = 0.4 s
    assert wbc.plan_usable(plan, 1.0) and wbc.plan_usable(plan, 1.3)
    assert not wbc.plan_usable(plan, 1.302)
    long = make_wbc(WBCConfig(plan_timeout=5.0))
    assert long.plan_usable(plan, 1.4) and not long.plan_usable(plan, 1.402)  # the horizon caps the timeout


def test_a_plan_too_old_gives_the_stand_hold_and_is_counted():
    core = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False)))
    out = core.outputs()
    q, v = pin_state(out.low_state, out.base_state)
    wbc = make_wbc(WBCConfig(plan_timeout=0.3))
    plan = stand_plan((0.0, 0.0, 0.28), t0=0.0)
    fresh = wbc.compute(0.1, q, v, plan)
    assert fresh.status != NO_PLAN and wbc.stale_plan_ticks == 0
    old = wbc.compute(0.35, q, v, plan)
    assert old.status == NO_PLAN and not old.found
    assert wbc.stale_plan_ticks == 1 and wbc.no_plan_ticks == 1
    assert abs(wbc.last_plan_age - 0.35) < 1e-12
    assert np.all(np.isfinite(old.q)) and np.all(np.isfinite(old.tau))


@pytest.mark.slow
def test_the_stand_hold_keeps_a_standing_robot_up_before_any_plan():
    """The bridge's startup mode is damping (the sim stack's): with nothing sent the robot sinks below the
    fall height; the WBC's hold (what it sends before the first plan) keeps it standing."""
    heights = {}
    for hold in (False, True):
        core = SimCore(None, SimCfg(lidar=LidarCfg(enabled=False), lowlevel=LowLevelCfg(startup="damping")))
        wbc = make_wbc()
        out, cmd = core.outputs(), None
        for k in range(int(2.0 / TICK)):
            q, v = pin_state(out.low_state, out.base_state)
            nxt = wbc.compute(k * TICK, q, v, None) if hold else None
            out = core.step(cmd)
            if nxt is not None:
                cmd = to_low_cmd(nxt)
                cmd.header.stamp_ns = int(round((k + 1) * TICK * 1e9))
                cmd.header.seq = k
        heights[hold] = float(out.truth.position[2])
        assert out.truth.fell_latched is (not hold)
    assert heights[True] > 0.24 and heights[False] < 0.15


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12])
def test_a_starved_srb_nmpc_is_still_tracked(seed):
    """SRB releases 0.05-0.35 s apart (about 5 Hz instead of 60): the robot trots at the command. With the
    previous 0.1 s timeout it held the stand most of the time and barely moved (the comparison run)."""
    v = {}
    for timeout in (0.3, 0.1):
        loop = ClosedLoop(
            planner_cfg=PlannerConfig(slow_when_late=False),  # the wbc's timeout alone
            wbc_cfg=WBCConfig(plan_timeout=timeout),
            srb_gap_s=(0.05, 0.35),
            seed=seed,
        )
        res = loop.run(LoopConfig(duration=8.0, v=0.4, omega=0.0, cmd_start=1.0, settle=2.0))
        assert not res.fell
        v[timeout] = float(np.mean(res.v_body[res.steady]))
    assert abs(v[0.3] - 0.4) < 0.08
    assert v[0.1] < 0.25


@pytest.mark.slow
def test_a_starved_srb_nmpc_at_speed_with_turns_does_not_fall():
    """Plans 0.05-0.35 s apart while trotting at 0.5-0.6 m/s and turning at 0.6 and -0.8 rad/s: no fall.
    (Plans up to 0.5 s apart fell on every seed tried, with a 0.3 or 0.4 s timeout: docs/realtime.md.)"""
    loop = ClosedLoop(wbc_cfg=WBCConfig(plan_timeout=0.3), srb_gap_s=(0.05, 0.35), seed=3)
    res = loop.run(FAST_TURNS)
    assert not res.fell
    assert loop.wbc.stale_plan_ticks > 0  # it was starved: some ticks held the stand for want of a fresh plan
    assert float(np.mean(res.v_body[res.steady])) > 0.3


@pytest.mark.slow
def test_plans_half_a_second_apart_slow_the_robot_down_instead_of_felling_it():
    """Plans 0.05-0.5 s apart at the same speeds: the robot fell with the command as given; the SRB planner
    scales the command down by its recent release gaps (``slow_when_late``) and it does not."""
    fell = {}
    for slow in (True, False):
        loop = ClosedLoop(planner_cfg=PlannerConfig(slow_when_late=slow), srb_gap_s=(0.05, 0.5), seed=2)
        fell[slow] = loop.run(FAST_TURNS).fell
        if slow:
            assert loop.planner.slowed_releases > 0  # it did slow down
    assert fell == {True: False, False: True}


@pytest.mark.slow
def test_a_trot_started_on_a_starved_and_late_planner_does_not_fall():
    """The start of the real-time run that fell, in process: SRB releases 0.1-0.3 s apart that each also
    finish 0.05-0.25 s late, a walking command that the safety filter stops 80 ms later (a stand
    requested mid-swing) and gives again 0.6 s after. The trot starts at phase 0 (it started two thirds
    into the first swing before) and the robot does not fall."""
    loop = ClosedLoop(srb_gap_s=(0.1, 0.3), srb_latency_s=(0.05, 0.25), seed=5)
    step = loop.step

    def with_stop(v, omega, push=None):
        t = loop.tick * TICK
        if 2.08 <= t < 2.68:  # the safety filter's stop: the planner comes to a stand at once
            loop.planner.request_stand()
            v, omega = 0.0, 0.0
        step(v, omega, push)

    loop.step = with_stop
    starts = []
    advance = loop.planner.step

    def record_start(*a, **k):
        was = loop.planner.gait.mode
        plan = advance(*a, **k)
        if was == "stand" and loop.planner.gait.mode == "walk":
            starts.append(loop.planner.gait.phase)
        return plan

    loop.planner.step = record_start
    res = loop.run(LoopConfig(duration=6.0, v=0.4, omega=-0.34, cmd_start=2.0, schedule=[(2.68, 0.4, -0.15)]))
    assert starts and all(p == 0.0 for p in starts)  # every start from a stand at phase 0
    assert not res.fell
    assert loop.planner.slowed_releases > 0  # the late releases did slow it
