import numpy as np

from bench.eval_planner import config_from_scenario, run_closed_loop
from services.common.scenario import load_scenario
from services.planner.core.blending import blend, guard_command, saturate
from services.planner.core.config import PlannerConfig, blend_weight
from services.planner.core.models import unicycle_step
from services.planner.core.planner import SharedAutonomyPlanner


def test_blend_and_saturation():
    u = blend([0.4, 0.8], [0.4, -0.8], 0.35, 0.4, 0.8)
    assert np.allclose(u, [0.4, 0.35 * 0.8 - 0.65 * 0.8])
    assert np.allclose(saturate([2.0, -3.0], 0.4, 0.8), [0.4, -0.8])
    assert blend_weight("baseline", 0.35) == 0.0 and blend_weight("autonomy", 0.35) == 1.0


def test_guard_keeps_inner_barrier(rng):
    o = np.array([[1.0, 0.0, 0.125]])
    rin = 0.375
    for _ in range(200):
        x = np.array([rng.uniform(0.0, 2.0), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi)])
        h0 = np.hypot(*(x[:2] - o[0, :2])) - rin
        if h0 < 0:
            continue
        u, _ = guard_command(x, np.array([rng.uniform(-0.4, 0.4), 0.3]), o, 0.1, rin, 0.3, 0.4)
        h1 = np.hypot(*(unicycle_step(x, u, 0.1)[:2] - o[0, :2])) - rin
        assert h1 >= 0.7 * h0 - 1e-9


def test_autonomy_with_zero_slack_is_forward_invariant():
    """lambda = 1, paper's CBF only (no inner barrier, no guard): h >= 0 along the run and
    h(x_{t+1}) >= (1 - gamma) h(x_t) at every tick whose slack is zero."""
    sc = load_scenario("short_corridor")
    cfg = config_from_scenario(sc, mode="autonomy", hard_barrier=False, command_guard=False, sqp_iters=2)
    pl = SharedAutonomyPlanner(cfg)
    o = sc.obstacles_array()
    goal = np.array(sc.goal.pose)
    x = np.array(sc.robot.start)
    h = lambda z: np.hypot(z[0] - o[:, 0], z[1] - o[:, 1]) - cfg.d_th  # noqa: E731
    checked = 0
    for _ in range(120):
        st = pl.step(x, goal, o, (0.0, 0.0), deadman=False)
        assert st.ok
        xn = unicycle_step(x, st.u, cfg.ts)
        if abs(pl.w_prev[pl.L.u_index(0)][4]) < 1e-7:
            assert np.all(h(xn) >= (1 - cfg.gamma) * h(x) - 1e-4)
            checked += 1
        x = xn
        assert np.all(h(x) >= -1e-4)
        if np.hypot(*(x[:2] - goal[:2])) < sc.goal.tolerance:
            break
    assert checked > 30


def test_shared_mode_reaches_goal_without_collision_short_corridor():
    sc = load_scenario("short_corridor")
    cfg = config_from_scenario(sc)
    out = run_closed_loop(sc, cfg)
    assert out["reached"] and out["contacts"] == 0 and out["min_clearance_m"] > 0
    assert out["n_decision_variables"] == 803


def test_failed_solve_uses_shifted_plan_then_stops(lab):
    cfg = config_from_scenario(lab)
    pl = SharedAutonomyPlanner(cfg)
    x, g, o = np.array(lab.robot.start), np.array(lab.goal.pose), lab.obstacles_array()
    first = pl.step(x, g, o, (0.3, 0.0))
    assert first.ok
    good = pl.w_prev.copy()
    pl.solver.qp_max_iter = 1  # the real solver, made to fail
    st = pl.step(x, g, o, (0.3, 0.0))
    assert not st.ok and not st.stop and st.failed_solves == 1
    assert np.allclose(st.u_r, good[pl.L.u_index(1)][:2])  # shifted last good plan
    for _ in range(12):
        st = pl.step(x, g, o, (0.3, 0.0))
    assert st.stop and np.allclose(st.u, 0.0)


def test_guard_firing_is_reported_and_the_takeover_flagged(lab):
    """An operator driving full speed at a cylinder: the guard fires (guarded), then the takeover
    drives shared mode as autonomy (takeover, lambda = 1) for takeover_s, then shared again."""
    from dataclasses import replace

    cfg = replace(config_from_scenario(lab), mode="shared")
    pl = SharedAutonomyPlanner(cfg)
    o = np.array([[2.0, 0.0, 0.15]])
    x, g = np.array([1.2, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])
    steps = []
    for _ in range(40):
        st = pl.step(x, g, o, (cfg.v_max, 0.0), True)
        steps.append(st)
        x = unicycle_step(x, st.u, cfg.ts)
        if st.guarded:
            break
    assert steps[-1].guarded and not steps[-1].takeover
    after = pl.step(x, g, o, (cfg.v_max, 0.0), True)
    assert after.takeover and after.mode == "autonomy" and after.lam == 1.0
    assert not any(s.takeover for s in steps)  # no takeover before the guard fired


def test_inside_the_inner_barrier_the_nlp_stays_feasible_and_plans_without_the_guard():
    """A robot 3 cm inside the NLP's inner barrier, heading along it (random lab 114: the guard held it
    there for 40 s). With ``hard_inside = "recover"`` the barrier asks for 9 mm back in one step, which
    no v gives along the barrier: the NLP is infeasible, is solved without the barrier and plans into
    it, and the guard cuts v. With "hold" (never nearer) v = 0 meets it: the NLP keeps the barrier."""
    from dataclasses import replace

    obs = np.array([[6.446, 1.175, 0.125]])
    x = np.array([6.445, 1.72, -0.092])
    goal = np.array([7.5, 1.333, -1.5708])
    cfg = PlannerConfig(mode="autonomy")
    assert cfg.hard_inside == "hold"
    r_nlp = 0.125 + cfg.robot_radius + cfg.hard_margin + cfg.plan_margin
    assert -0.031 < np.hypot(*(x[:2] - obs[0, :2])) - r_nlp < -0.029
    for mode, feasible in (("recover", False), ("hold", True)):
        pl = SharedAutonomyPlanner(replace(cfg, hard_inside=mode))
        assert pl.solve(x, goal, obs, 1.0, iters=30).result.found is feasible, mode
        st = pl.step(x, goal, obs, (0.0, 0.0), deadman=False)
        assert pl.hard_dropped is (not feasible) and st.guarded is (not feasible), mode


def test_the_guard_never_cuts_a_standstill_inside_the_barrier(rng):
    o = np.array([[1.0, 0.0, 0.125]])
    rin = 0.42 + 0.125
    for _ in range(200):
        a, d = rng.uniform(-np.pi, np.pi), rng.uniform(0.2, rin)  # inside
        x = np.array([1.0 + d * np.cos(a), d * np.sin(a), rng.uniform(-np.pi, np.pi)])
        v = rng.uniform(-0.4, 0.4)
        u, _ = guard_command(x, np.array([v, 0.3]), o, 0.1, rin, 0.3, 0.4, "hold")
        h0 = np.hypot(*(x[:2] - o[0, :2])) - rin
        h1 = np.hypot(*(unicycle_step(x, u, 0.1)[:2] - o[0, :2])) - rin
        assert h1 >= h0 - 1e-9  # never nearer
        u0, changed = guard_command(x, np.array([0.0, 0.3]), o, 0.1, rin, 0.3, 0.4, "hold")
        assert not changed and u0[0] == 0.0  # a standstill always passes (turning in place included)
