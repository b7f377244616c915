"""Sec. V-B: while the operator issues no command, lambda = 1 and the adaptation pauses."""

import numpy as np
import pytest

from services.planner.core.config import PlannerConfig, PlannerConfigError
from services.planner.core.models import BoltzmannOperator, unicycle_step
from services.planner.core.planner import SharedAutonomyPlanner


def _drive(planner, lab, sticks, x0=(1.0, 2.7, 0.0)):
    """Closed loop on the unicycle; ``sticks`` gives (u^H, deadman) per tick (None: the operator model)."""
    g, o = np.array(lab.goal.pose), lab.obstacles_array()
    op = BoltzmannOperator((4.0, 1.0, 0.5, 0.05), beta=1e4, seed=3)
    x = np.array(x0, float)
    steps = []
    for stick in sticks:
        u_h, deadman = (np.array(op.act(x, g, o)), True) if stick is None else (np.asarray(stick[0]), stick[1])
        st = planner.step(x, g, o, u_h, deadman=deadman)
        steps.append(st)
        x = unicycle_step(x, st.u, planner.cfg.ts)
    return steps


def test_idle_stick_gives_lambda_one_and_no_adaptation(lab):
    cfg = PlannerConfig(horizon=30)
    pl = SharedAutonomyPlanner(cfg)
    ramp = round(cfg.idle_ramp_s / cfg.ts)
    # 10 ticks commanding, 10 ticks stick at rest (deadman held), 10 ticks deadman released, 10 commanding
    sticks = [None] * 10 + [((0.005, -0.004), True)] * 10 + [((0.3, 0.2), False)] * 10 + [None] * 10
    steps = _drive(pl, lab, sticks)
    for st in steps[10:30]:
        assert st.idle and st.lam == 1.0 and not st.adapting
    # theta-hat frozen over the idle ticks
    for a, b in zip(steps[10:29], steps[11:30], strict=True):
        assert np.array_equal(a.theta_hat, b.theta_hat)
    # with lambda = 1 the command is the robot's own action (20), nothing of the stick
    for st in steps[12:30]:
        if st.ok:
            assert np.allclose(st.u, np.clip(st.u_r, (-cfg.v_max, -cfg.omega_max), (cfg.v_max, cfg.omega_max)))
    # commands resume: a linear ramp back to lambda_, then lambda_ and adaptation
    lams = [st.lam for st in steps[30:]]
    assert all(not st.idle for st in steps[30:])
    assert lams[:ramp] == pytest.approx([1.0 - (1.0 - cfg.lambda_) * k / ramp for k in range(1, ramp + 1)])
    assert all(lam == cfg.lambda_ for lam in lams[ramp:])
    assert any(st.adapting for st in steps[30:])
    # the first commanding ticks (before any idle tick) ramp too: the planner starts as if idle
    assert steps[0].lam == pytest.approx(1.0 - (1.0 - cfg.lambda_) / ramp)
    assert steps[ramp].lam == cfg.lambda_


def test_idle_autonomy_off_keeps_lambda_but_pauses_adaptation(lab):
    pl = SharedAutonomyPlanner(PlannerConfig(horizon=30, idle_autonomy=False))
    steps = _drive(pl, lab, [None] * 5 + [((0.0, 0.0), True)] * 5)
    assert all(st.lam == 0.35 for st in steps)
    assert all(st.idle and not st.adapting for st in steps[5:])
    assert not any(st.idle for st in steps[:5])


def test_baseline_and_autonomy_keep_their_weights(lab):
    for mode, lam in (("baseline", 0.0), ("autonomy", 1.0)):
        pl = SharedAutonomyPlanner(PlannerConfig(horizon=30, mode=mode))
        steps = _drive(pl, lab, [((0.0, 0.0), True)] * 3 + [None] * 3)
        assert all(st.lam == lam for st in steps)


def test_idle_config_is_checked():
    with pytest.raises(PlannerConfigError, match="idle_ramp_s"):
        PlannerConfig(idle_ramp_s=-1.0)
    with pytest.raises(PlannerConfigError, match="idle_threshold"):
        PlannerConfig(idle_threshold=float("nan"))
