"""One release of the safety stage: supervision (stale, stop, e-stop, degraded), the pose it
filters at, the paper's path with the filter off, and the configuration's checks."""

from __future__ import annotations

import numpy as np
import pytest

from services.safety.core.config import SafetyConfig, step_gamma
from services.safety.core.errors import SafetyConfigError, SafetyInputError
from services.safety.core.footprint import Footprint, go2_footprint
from services.safety.core.stage import SafetyStage, StageInputs, between, compose

FP = Footprint(-0.35, 0.35, 0.155)
MS = 1_000_000


def _stage(**kw) -> SafetyStage:
    return SafetyStage(SafetyConfig(**kw), FP)


def _feed_base(st: SafetyStage, t_ns: int, pose=(1.0, 1.0, 0.0)) -> None:
    st.add_base_state(t_ns, *pose)


def _inp(t_ns: int, **kw) -> StageInputs:
    base = dict(
        t_ns=t_ns,
        command=(0.4, 0.0, False),
        command_age_ms=20.0,
        pose=(1.0, 1.0, 0.0),
        pose_valid_ns=t_ns - 50 * MS,
        obstacles=np.zeros((0, 3)),
        obstacles_age_ms=50.0,
        walls=np.zeros((0, 4)),
    )
    base.update(kw)
    return StageInputs(**base)


def _ready(st: SafetyStage, t_ns: int) -> None:
    for k in range(0, 60):
        _feed_base(st, t_ns - (60 - k) * 2 * MS)
    _feed_base(st, t_ns)


def test_free_space_passes_the_command():
    st = _stage()
    t = 2_000 * MS
    _ready(st, t)
    d = st.release(_inp(t))
    assert (d.v, d.omega, d.stop, d.action) == (0.4, 0.0, False, "pass")


@pytest.mark.parametrize(
    "kw, reason",
    [
        (dict(command=None, command_age_ms=-1.0), "stale_cmd"),
        (dict(command_age_ms=460.0), "stale_cmd"),  # the stop is visible within 0.5 s of the last command
        (dict(command=(0.4, 0.0, True)), "cmd_stop"),
        (dict(estop=True), "estop"),
        (dict(pose=None), "no_odometry"),
        (dict(pose_valid_ns=2_000 * MS - 500 * MS), "stale_odometry"),
        (dict(obstacles=None, obstacles_age_ms=-1.0), "no_obstacles"),
        (dict(obstacles_age_ms=900.0), "stale_obstacles"),
    ],
)
def test_supervision_stops_and_names_why(kw, reason):
    st = _stage()
    t = 2_000 * MS
    _ready(st, t)
    d = st.release(_inp(t, **kw))
    assert d.stop and (d.v, d.omega) == (0.0, 0.0) and d.reason == reason
    assert st.counts == {f"stop:{reason}": 1}


def test_no_base_state_stops():
    st = _stage()
    t = 2_000 * MS
    assert st.release(_inp(t)).reason == "no_base_state"
    _feed_base(st, t - 200 * MS)
    assert st.release(_inp(t)).reason == "stale_base_state"


def test_degraded_odometry_slows_then_stops():
    st = _stage(degraded="slow", slow_scale=0.5, degraded_stop_after_ms=2000.0)
    t0 = 2_000 * MS
    outs = []
    _feed_base(st, t0 - 50 * MS)
    for k in range(0, 120):  # 2.4 s of degraded odometry at 50 Hz
        t = t0 + k * 20 * MS
        _feed_base(st, t)
        outs.append(st.release(_inp(t, pose_valid_ns=t - 50 * MS, pose_degraded=True)))
    assert outs[0].v == pytest.approx(0.2) and outs[0].reason == "degraded_odometry" and outs[0].action == "slowed"
    assert all(not o.stop for o in outs[:100]) and all(o.stop and o.reason == "degraded_odometry" for o in outs[100:])
    _feed_base(st, t + 20 * MS)
    assert st.release(_inp(t + 20 * MS, pose_valid_ns=t - 30 * MS)).action == "pass"  # trusted again


def test_filter_off_is_the_papers_path_but_still_stops_on_stale_commands():
    st = _stage(enabled=False)
    t = 2_000 * MS
    obstacle_on_the_nose = np.array([[1.5, 1.0, 0.1]])
    d = st.release(_inp(t, obstacles=obstacle_on_the_nose, pose=None))
    assert (d.v, d.action, d.reason) == (0.4, "pass", "filter_off")
    assert st.release(_inp(t, command_age_ms=600.0)).stop


def test_an_obstacle_ahead_modifies_the_command():
    st = _stage()
    t = 2_000 * MS
    _ready(st, t)
    d = st.release(_inp(t, obstacles=np.array([[1.0 + 0.35 + 0.13 + 0.06, 1.0, 0.1]])))
    assert d.action == "modified" and d.reason == "cbf" and d.v < 0.4
    assert st.counts["modified:cbf"] == 1


def test_pose_is_carried_forward_by_base_state_and_the_last_command():
    st = _stage()
    t = 2_000 * MS
    # base_state world differs from the odometry frame by a rotation and shift; the robot
    # moved 0.1 m forward (base frame) between the pose time and now
    for k in range(0, 60):
        tk = t - (60 - k) * 2 * MS
        x = 5.0 + 0.1 * max(0, k - 35) / 25
        st.add_base_state(tk, 0.0, x, np.pi / 2)  # world: heading +y
    st.add_base_state(t, 0.0, 5.1, np.pi / 2)
    st._last_u = (0.2, 0.0)
    pose, why = st.pose_now(_inp(t, pose=(1.0, 1.0, 0.0), pose_valid_ns=t - 50 * MS))
    assert why == ""
    # odometry pose (1, 1, 0), 0.1 m forward, then 0.2 m/s over (t + T - t_b) = 20 ms
    assert pose == pytest.approx([1.0 + 0.1 + 0.2 * 0.02, 1.0, 0.0], abs=1e-9)


def test_planar_compose_and_between_are_inverse():
    a, b = np.array([1.0, 2.0, 0.7]), np.array([-0.3, 4.0, -2.9])
    assert compose(a, between(a, b)) == pytest.approx(b)


def test_bad_base_state_is_rejected_and_named():
    st = _stage()
    with pytest.raises(SafetyInputError, match="not finite"):
        st.add_base_state(10, float("nan"), 0.0, 0.0)
    st.add_base_state(10, 0.0, 0.0, 0.0)
    with pytest.raises(SafetyInputError, match="older"):
        st.add_base_state(5, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(gamma=0.0), "gamma"),
        (dict(gamma=1.5), "gamma"),
        (dict(margin=-0.1), "margin"),
        (dict(rate_hz=float("nan")), "rate_hz"),
        (dict(stale="ignore"), "stale"),
        (dict(circles=0), "circles"),
        (dict(slow_scale=0.0), "slow_scale"),
        (dict(cmd_timeout_ms=-1.0), "cmd_timeout_ms"),
    ],
)
def test_bad_config_is_named(kw, field):
    with pytest.raises(SafetyConfigError, match=field):
        SafetyConfig(**kw)


def test_step_gamma_keeps_the_decay_per_second():
    g = step_gamma(0.1, 0.1, 0.02)
    assert (1 - g) ** 5 == pytest.approx(0.9)


def test_the_footprint_is_the_one_contacts_are_counted_with():
    from services.go2_model.footprint import FOOTPRINT

    fp = go2_footprint()
    assert (fp.length, fp.width) == pytest.approx((FOOTPRINT.length, FOOTPRINT.width))
    assert fp.front == -fp.rear  # centred on the base origin, as FOOTPRINT


def test_the_base_state_at_a_time_is_the_nearest_sample_earliest_on_ties():
    """The bisection finds what a search over every sample finds: the nearest stamp, the earliest
    sample among equal stamps and on a tie, none beyond the largest gap (random histories)."""
    rng = np.random.default_rng(7)
    for _ in range(400):
        st = SafetyStage(SafetyConfig(), go2_footprint())
        t = 0
        for i in range(int(rng.integers(1, 60))):
            t += int(rng.choice([0, 0, 1, 2, 5, 200])) * 1_000_000
            st.add_base_state(t, float(i), 0.0, 0.0)
        stamps = np.array([s for s, _ in st._base])
        for q in rng.integers(-300, t // 1_000_000 + 300, size=20) * 1_000_000 + rng.choice([0, 500_000], size=20):
            k = int(np.argmin(np.abs(stamps - int(q))))  # the first index of the smallest distance
            want = None if abs(int(stamps[k]) - int(q)) > st.cfg.max_pose_gap_ms * 1e6 else st._base[k][1]
            got = st._base_at(int(q))
            assert (want is None) == (got is None)
            if want is not None:
                assert got is want
