"""The zero-horizon CBF filter: never leaves the safe set, leaves far commands alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.safety.core.cbf import (
    FilterParams,
    arc_step,
    barriers,
    cover_circles,
    filter_command,
)
from services.safety.core.errors import SafetyInputError

CIRCLES = cover_circles(-0.35, 0.35, 0.155, 3)  # the Go2 footprint, 0.70 x 0.31 m
ROOM = np.array([[0, 0, 6, 0], [6, 0, 6, 5], [6, 5, 0, 5], [0, 5, 0, 0]], float)


def params(**kw) -> FilterParams:
    base = dict(period=0.01, gamma=0.0104, margin=0.05, v_max=0.4, omega_max=0.8)
    base.update(kw)
    return FilterParams(**base)


def _random_world(rng: np.random.Generator):
    n = int(rng.integers(1, 9))
    obs = np.column_stack([rng.uniform(0.5, 5.5, n), rng.uniform(0.5, 4.5, n), rng.uniform(0.05, 0.4, n)])
    # a start pose outside every barrier
    for _ in range(1000):
        pose = np.array([rng.uniform(0.6, 5.4), rng.uniform(0.6, 4.4), rng.uniform(-math.pi, math.pi)])
        h, _, _ = barriers(pose, obs, ROOM, CIRCLES, 0.05)
        if h.min() > 0.0:
            return obs, pose
    pytest.skip("no free start pose")  # pragma: no cover


@pytest.mark.parametrize("seed", range(12))
def test_never_enters_the_barrier_set(seed):
    """Random obstacle sets, random and adversarial commands, exact arc integration (with and
    without the exact refinement)."""
    rng = np.random.default_rng(seed)
    p = params(gamma=float(rng.uniform(0.005, 1.0)), w_omega=float(rng.uniform(0.01, 2.0)), refine=bool(seed % 2))
    obs, pose = _random_world(rng)
    h_min = math.inf
    modified = 0
    for k in range(1500):
        if k % 50 == 0:  # a new request every 0.5 s: random, or straight at the nearest obstacle
            if rng.random() < 0.5:
                cmd = (float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-1.2, 1.2)))
            else:
                cmd = (0.4, 0.0)
        r = filter_command(pose, cmd, obs, ROOM, CIRCLES, p)
        assert abs(r.v) <= p.v_max + 1e-12 and abs(r.omega) <= p.omega_max + 1e-12
        modified += r.modified
        h_before, _, _ = barriers(pose, obs, ROOM, CIRCLES, p.margin)
        pose = arc_step(pose, r.v, r.omega, p.period)
        h, _, _ = barriers(pose, obs, ROOM, CIRCLES, p.margin)
        # the DT-CBF condition itself, and the safe set
        assert np.all(h >= (1.0 - p.gamma) * h_before - 1e-9), (k, float(h.min()))
        h_min = min(h_min, float(h.min()))
    assert h_min >= -1e-9
    assert modified > 0  # the filter had something to do in every world


def test_drives_head_on_until_the_margin_and_stops():
    obs = np.array([[3.0, 2.0, 0.125]])
    pose = np.array([1.0, 2.0, 0.0])
    p = params()
    for _ in range(2000):
        r = filter_command(pose, (0.4, 0.0), obs, np.zeros((0, 4)), CIRCLES, p)
        pose = arc_step(pose, r.v, r.omega, p.period)
    front = pose[0] + CIRCLES.offsets[-1]
    clearance = 3.0 - front - 0.125 - CIRCLES.radius
    assert 0.05 - 1e-6 <= clearance < 0.06  # it got close (the filter is not over-cautious) but kept the margin
    assert r.v < 1e-3 and r.reason == "cbf"


def test_far_from_obstacles_commands_pass_unchanged():
    rng = np.random.default_rng(7)
    obs = np.array([[10.0, 10.0, 0.2], [-8.0, 3.0, 0.3]])
    walls = np.array([[-20.0, -20.0, 20.0, -20.0]])
    p = params()
    for _ in range(500):
        cmd = (float(rng.uniform(-0.4, 0.4)), float(rng.uniform(-0.8, 0.8)))
        pose = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)])
        r = filter_command(pose, cmd, obs, walls, CIRCLES, p)
        assert (r.v, r.omega) == cmd and not r.modified and r.reason == "" and r.active == 0


def test_turn_rate_matters_beside_an_obstacle():
    """An obstacle beside the nose: turning into it is cut, turning away is kept."""
    circles = CIRCLES
    a = circles.offsets[-1]
    d_th = 0.1 + circles.radius + 0.05
    obs = np.array([[a, d_th + 1e-4, 0.1]])  # just outside the front circle's barrier, to its left
    p = params()
    into = filter_command((0.0, 0.0, 0.0), (0.0, 0.8), obs, np.zeros((0, 4)), circles, p)
    away = filter_command((0.0, 0.0, 0.0), (0.0, -0.8), obs, np.zeros((0, 4)), circles, p)
    assert into.modified and into.omega < 0.8 - 1e-3
    assert not away.modified and away.omega == -0.8


def test_inside_a_barrier_it_never_gets_closer():
    obs = np.array([[0.5, 0.0, 0.1]])  # reported late: the front circle is already inside
    pose = np.array([0.0, 0.0, 0.0])
    p = params()
    h0, _, _ = barriers(pose, obs, np.zeros((0, 4)), CIRCLES, p.margin)
    r = filter_command(pose, (0.4, 0.3), obs, np.zeros((0, 4)), CIRCLES, p)
    assert r.inside and r.modified
    h1, _, _ = barriers(arc_step(pose, r.v, r.omega, p.period), obs, np.zeros((0, 4)), CIRCLES, p.margin)
    assert np.all(h1[h0 < 0] >= h0[h0 < 0] - 1e-9)
    back = filter_command(pose, (-0.3, 0.0), obs, np.zeros((0, 4)), CIRCLES, p)
    assert not back.modified  # backing away is allowed


def _meets(pose, r, obs, walls, p) -> bool:
    h0, _, _ = barriers(pose, obs, walls, CIRCLES, p.margin)
    h1, _, _ = barriers(arc_step(pose, r.v, r.omega, p.period), obs, walls, CIRCLES, p.margin)
    return bool(np.all(h1 - h0 >= -p.gamma * np.maximum(h0, 0.0) - 1e-12))


def test_inside_a_barrier_beside_a_cylinder_the_base_may_still_turn():
    """The legged base's stalemate: a cylinder beside the body, the middle circle inside its
    barrier. A turn in place does not move that circle; the exact test lets the turn through
    as far as the end circles allow, the polygon alone (refine off) forbids every turn."""
    obs = np.array([[0.0, 0.32, 0.125]])
    pose = np.array([0.0, 0.0, 0.0])
    p = params(period=0.02, gamma=0.021, refine=True)
    for w in (0.5, -0.5):
        exact = filter_command(pose, (0.0, w), obs, np.zeros((0, 4)), CIRCLES, p)
        assert exact.inside and exact.reason == "cbf" and 0.1 < abs(exact.omega) < 0.5
        assert np.sign(exact.omega) == np.sign(w) and _meets(pose, exact, obs, np.zeros((0, 4)), p)
        polygon = filter_command(
            pose, (0.0, w), obs, np.zeros((0, 4)), CIRCLES, params(period=0.02, gamma=0.021, refine=False)
        )
        assert polygon.omega == 0.0


@pytest.mark.parametrize("seed", range(6))
def test_every_command_meets_the_dt_cbf_condition_exactly_also_inside_barriers(seed):
    rng = np.random.default_rng(100 + seed)
    p = params(period=0.02, gamma=float(rng.uniform(0.005, 0.5)), refine=bool(seed % 2))
    obs = np.column_stack([rng.uniform(0.5, 5.5, 6), rng.uniform(0.5, 4.5, 6), rng.uniform(0.05, 0.3, 6)])
    inside = 0
    for _ in range(300):
        pose = np.array([rng.uniform(0.3, 5.7), rng.uniform(0.3, 4.7), rng.uniform(-math.pi, math.pi)])
        cmd = (float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-1.2, 1.2)))
        r = filter_command(pose, cmd, obs, ROOM, CIRCLES, p)
        inside += r.inside
        if r.reason != "infeasible":
            assert _meets(pose, r, obs, ROOM, p), (pose.tolist(), cmd, r)
    assert inside > 10  # the poses put the base inside some barrier often


def test_the_box_alone_is_named():
    r = filter_command((0.0, 0.0, 0.0), (5.0, 0.0), np.zeros((0, 3)), np.zeros((0, 4)), CIRCLES, params())
    assert r.v == 0.4 and r.reason == "box"


@pytest.mark.parametrize(
    "obs, walls, needle",
    [
        (np.array([[1.0, np.nan, 0.2]]), np.zeros((0, 4)), "obstacles[0]"),
        (np.array([[1.0, 1.0, -0.2]]), np.zeros((0, 4)), "radius"),
        (np.array([[1.0, 1.0]]), np.zeros((0, 4)), "shape"),
        (np.zeros((0, 3)), np.array([[0, 0, np.inf, 1]]), "walls[0]"),
    ],
)
def test_bad_inputs_are_named(obs, walls, needle):
    with pytest.raises(SafetyInputError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        filter_command((0.0, 0.0, 0.0), (0.1, 0.0), obs, walls, CIRCLES, params())
