"""The native RTI solver: independent contexts, the generated C/Python layout, honest counts."""

import threading

import numpy as np
import pytest

from services.common.scenario import load_scenario
from services.planner.core.config import PlannerConfig
from services.planner.core.nmpc import build_nmpc, pack_obstacles, reference_trajectory
from services.planner.core.planner import initial_guess, shift_solution
from services.planner.core.rti_build import stage_function
from services.planner.core.rti_layout import STAGE_OUTPUTS, RtiWeights, c_header, c_struct, stage_layout
from services.planner.core.rti_native import NativeRtiSolver


def _problem(scenario: str, horizon: int):
    """A solver and the inputs of a short RTI sequence at the scenario's start."""
    sc = load_scenario(scenario)
    cfg = PlannerConfig(horizon=horizon)
    prob = build_nmpc(cfg)
    solver = NativeRtiSolver(prob, prox=cfg.prox, prox_u=cfg.prox_u, qp_tol=cfg.qp_tol)
    x0, goal, obs = np.array(sc.robot.start), np.array(sc.goal.pose), sc.obstacles_array()
    p = prob.pack_params(x0, cfg.theta0, goal, 0.35, obs, reference_trajectory(x0, goal, cfg))
    bounds = prob.bounds(x0, pack_obstacles(obs, prob.layout.n_obs)[1], 0.35)
    w0 = initial_guess(cfg, prob.layout, x0, cfg.theta0, goal, obs, 0.35)
    return solver, w0, p, bounds


def _run(solver, w0, p, bounds, ticks: int = 6) -> list[np.ndarray]:
    """RTI ticks from w0: one SQP iteration each, warm-started from the shifted previous iterate."""
    solver.last_violation = 0.0  # the safeguard's memory of the previous tick
    out, w = [], w0
    for _ in range(ticks):
        r = solver.iterate(w, p, *bounds, iters=1)
        out.append(r.w.copy())
        w = shift_solution(solver.L, r.w)
    return out


@pytest.fixture(scope="module")
def two():
    return _problem("short_corridor", 30), _problem("lab_gA", 40)


def test_two_solvers_interleaved_give_what_each_gives_alone(two):
    (sa, *ia), (sb, *ib) = two
    alone_a, alone_b = _run(sa, *ia), _run(sb, *ib)
    wa, wb = ia[0], ib[0]
    sa.last_violation = sb.last_violation = 0.0
    for k in range(len(alone_a)):
        ra = sa.iterate(wa, ia[1], *ia[2], iters=1)
        rb = sb.iterate(wb, ib[1], *ib[2], iters=1)
        assert np.array_equal(ra.w, alone_a[k]) and np.array_equal(rb.w, alone_b[k])
        wa, wb = shift_solution(sa.L, ra.w), shift_solution(sb.L, rb.w)


def test_two_solvers_in_two_threads_give_what_each_gives_alone(two):
    """ctypes releases the GIL: the two kernels really run at the same time."""
    (sa, *ia), (sb, *ib) = two
    alone = [_run(sa, *ia), _run(sb, *ib)]
    got: list[list[list[np.ndarray]]] = [[], []]

    def work(i, solver, inputs):
        for _ in range(4):
            got[i].append(_run(solver, *inputs))

    threads = [threading.Thread(target=work, args=(0, sa, ia)), threading.Thread(target=work, args=(1, sb, ib))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in (0, 1):
        for seq in got[i]:
            assert all(np.array_equal(a, b) for a, b in zip(seq, alone[i], strict=True))


def test_stage_outputs_read_through_ctypes_equal_casadi(two, rng):
    (solver, _w0, p, _bd), _ = two
    cfg = solver.cfg
    fun, npc = stage_function(cfg)
    layout = stage_layout(fun)
    assert [o.name for o in layout.outputs] == [name for name, _ in STAGE_OUTPUTS]
    n = cfg.max_obstacles
    for _ in range(3):
        x = np.array([rng.uniform(0.5, 3.0), rng.uniform(0.5, 2.5), rng.uniform(-np.pi, np.pi)])
        u = rng.uniform(-0.4, 0.4, 5)
        pk = np.concatenate([p[3 : 11 + 4 * n], rng.uniform(0.0, 3.0, 3)])
        out = solver.eval_stage(x, u, pk)
        ref = fun(x, u, pk)
        for o, r in zip(layout.outputs, ref, strict=True):
            # the compiled code contracts a * b + c into fma, CasADi's virtual machine does not
            np.testing.assert_allclose(getattr(out, o.name), np.asarray(r).ravel(order="F"), rtol=1e-12, atol=1e-12)


def test_the_header_is_rendered_from_the_python_definitions(two):
    (solver, *_), _ = two
    fun, _ = stage_function(solver.cfg)
    layout = stage_layout(fun)
    h = c_header(layout, fun.name(), 0, 0)
    assert f"#define NIN {layout.nin}" in h and f"double dineq_dz[{8 * layout.nin}];" in h
    w = c_struct(RtiWeights)
    for name, _typ in RtiWeights._fields_:
        assert f" {name}" in w and RtiWeights.DOC[name] in w


def test_weights_mirror_the_config(two):
    (solver, *_), _ = two
    cfg = solver.cfg
    wt = solver.weights
    assert tuple(wt.q) == cfg.q_r and tuple(wt.p) == cfg.p_r and tuple(wt.r) == cfg.r_r and tuple(wt.rh) == cfg.r_h
    assert (wt.w_slack, wt.v_max, wt.omega_max, wt.prox, wt.prox_u) == (
        cfg.w,
        cfg.v_max,
        cfg.omega_max,
        cfg.prox,
        cfg.prox_u,
    )


def test_iterations_are_those_run(two):
    (solver, w0, p, bd), _ = two
    r = solver.iterate(w0, p, *bd, iters=60, tol=1e-6)
    assert r.found and r.step < 1e-6
    assert 1 < r.iterations < 60 * (solver.retries + 1)
    assert r.qp_iterations >= r.iterations
    one = solver.iterate(r.w, p, *bd, iters=1)
    assert one.iterations == 1 + solver.retries
