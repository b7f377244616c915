import pytest

from services.planner.core.config import PlannerConfig
from services.planner.core.supervisor import Inputs, PlannerSupervisor, SupervisorConfig


@pytest.fixture(scope="module")
def sup(lab):
    return PlannerSupervisor(PlannerConfig(horizon=30), SupervisorConfig())


def _inp(lab, **kw):
    base = dict(
        pose=tuple(lab.robot.start),
        pose_age_ms=50.0,
        obstacles=lab.obstacles_array(),
        obstacles_age_ms=50.0,
        goal=tuple(lab.goal.pose),
        teleop=(0.3, 0.0, True, False),
        teleop_age_ms=10.0,
    )
    base.update(kw)
    return Inputs(**base)


def test_nominal_release_blends(sup, lab):
    d = sup.release(_inp(lab))
    assert not d.stop and d.mode == "shared" and d.plan is not None and d.plan.ok


def test_stale_odometry_stops(sup, lab):
    d = sup.release(_inp(lab, pose_age_ms=900.0))
    assert d.stop and d.reason == "stale_odometry" and (d.v, d.omega) == (0.0, 0.0)
    assert sup.release(_inp(lab, pose=None, pose_age_ms=-1.0)).stop


def test_estop_stops_whatever_the_planner_says(sup, lab):
    d = sup.release(_inp(lab, teleop=(0.4, 0.0, True, True)))
    assert d.stop and d.reason == "estop"


def test_stale_teleop_falls_back_to_autonomy(sup, lab):
    d = sup.release(_inp(lab, teleop_age_ms=5000.0))
    assert not d.stop and d.mode == "autonomy" and d.reason == "teleop_fallback"
    assert not d.plan.adapting


def test_stale_teleop_can_stop(lab):
    s = PlannerSupervisor(PlannerConfig(horizon=20), SupervisorConfig(no_teleop="stop"))
    d = s.release(_inp(lab, teleop=None, teleop_age_ms=-1.0))
    assert d.stop and d.reason == "teleop_fallback"


def test_missing_goal_stops(sup, lab):
    assert sup.release(_inp(lab, goal=None)).reason == "no_goal"


def test_odometry_jump_stops_one_release(lab):
    s = PlannerSupervisor(PlannerConfig(horizon=20), SupervisorConfig())
    assert not s.release(_inp(lab)).stop
    x, y, a = lab.robot.start
    d = s.release(_inp(lab, pose=(x - 1.0, y, a)))
    assert d.stop and d.reason == "odometry_jump"
    assert not s.release(_inp(lab, pose=(x - 1.0, y, a))).stop


def test_degraded_odometry_slows_then_stops(lab):
    """Perception's degraded flag: the command is scaled by degraded_scale, then stops after
    degraded_stop_after releases in a row; a good frame resets the count."""
    cfg = SupervisorConfig(degraded_scale=0.5, degraded_stop_after=3)
    ref = PlannerSupervisor(PlannerConfig(horizon=20), cfg)
    s = PlannerSupervisor(PlannerConfig(horizon=20), cfg)
    good = ref.release(_inp(lab))
    d1 = s.release(_inp(lab, pose_degraded=True))
    assert not d1.stop and d1.v == pytest.approx(0.5 * good.v) and d1.omega == pytest.approx(0.5 * good.omega)
    assert abs(good.v) > 0.05  # there was something to slow
    assert not s.release(_inp(lab, pose_degraded=True)).stop
    d3 = s.release(_inp(lab, pose_degraded=True))
    assert d3.stop and d3.reason == "degraded_odometry"
    assert s.counts["degraded_odometry"] == 1 and s.counts["degraded_odometry_slowed"] == 2
    assert not s.release(_inp(lab)).stop  # trusted again
