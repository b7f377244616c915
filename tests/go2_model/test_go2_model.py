"""The MuJoCo and Pinocchio models of the Go2 are the same tree."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import services.go2_model as g
from services.common.scenario import load_scenario


@pytest.fixture(scope="module")
def mj():
    m = g.load_mujoco_model()
    return m, mujoco.MjData(m)


@pytest.fixture(scope="module")
def pinm():
    model, feet = g.load_pinocchio_model()
    return model, model.createData(), feet


def _random_qpos(rng: np.random.Generator, p) -> np.ndarray:
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    joints = rng.uniform(p.joint_lower, p.joint_upper)
    return np.concatenate([rng.uniform(-2, 2, 3), quat, joints])


def test_mass_com_and_feet_agree_at_random_configurations(mj, pinm):
    m, d = mj
    model, data, feet = pinm
    p = g.load_params()
    assert model.nq == 19 and model.nv == 18
    mass_pin = pin.computeTotalMass(model)
    mass_mj = float(m.body_mass.sum())
    assert abs(mass_pin - mass_mj) < 1e-9
    assert abs(mass_mj - p.total_mass_nominal) < 2e-3  # table: 15.205 kg
    rng = np.random.default_rng(4)
    for _ in range(10):
        qpos = _random_qpos(rng, p)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        q = g.mj_to_pin_q(qpos)
        pin.framesForwardKinematics(model, data, q)
        com_pin = pin.centerOfMass(model, data, q)
        np.testing.assert_allclose(com_pin, d.subtree_com[1], atol=1e-9, rtol=0)
        for f in feet:
            np.testing.assert_allclose(data.oMf[model.getFrameId(f)].translation, d.site(f).xpos, atol=1e-9, rtol=0)
        np.testing.assert_allclose(
            data.oMf[model.getFrameId("lidar")].translation, d.site("lidar").xpos, atol=1e-9, rtol=0
        )


def test_joint_order_is_wire_order(mj, pinm):
    m, _ = mj
    model, _, _ = pinm
    from shared_msgs.go2 import JOINT_NAMES

    mj_names = [m.joint(i).name for i in range(1, m.njnt)]
    pin_names = [model.names[i] for i in range(2, model.njoints)]
    expected = [f"{n}_joint" for n in JOINT_NAMES]
    assert [mj_names[i] for i in g.WIRE_TO_MODEL] == expected
    assert [pin_names[i] for i in g.WIRE_TO_MODEL] == expected
    assert [m.actuator(i).name for i in range(m.nu)] == list(JOINT_NAMES)
    x = np.arange(12.0)
    np.testing.assert_array_equal(g.model_to_wire(g.wire_to_model(x)), x)


def test_velocity_conventions_roundtrip(mj, pinm):
    m, d = mj
    model, data, _ = pinm
    rng = np.random.default_rng(1)
    qpos = _random_qpos(rng, g.load_params())
    qvel = rng.normal(size=18)
    v = g.mj_to_pin_v(qpos, qvel)
    np.testing.assert_allclose(g.pin_to_mj_v(g.mj_to_pin_q(qpos), v), qvel, atol=1e-12)
    np.testing.assert_allclose(g.pin_to_mj_q(g.mj_to_pin_q(qpos)), qpos)
    # the base velocity of the foot frame agrees: MuJoCo site velocity vs Pinocchio frame velocity
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    mujoco.mj_forward(m, d)
    res = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("FL_foot").id, res, 0)  # world frame
    q = g.mj_to_pin_q(qpos)
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    vf = pin.getFrameVelocity(model, data, model.getFrameId("FL_foot"), pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(vf.linear, res[3:], atol=1e-9)


def test_home_pose_and_limits():
    p = g.load_params()
    np.testing.assert_allclose(g.home_qpos()[7:], np.tile([0.0, 0.9, -1.8], 4))
    assert g.home_qpos()[2] == pytest.approx(0.27)
    assert 0.27 < g.home_contact_height() < 0.30
    np.testing.assert_allclose(p.torque_limits, np.tile([23.7, 23.7, 45.43], 4))
    m = g.load_mujoco_model()
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], p.torque_limits)
    assert m.opt.timestep <= 1e-3 and m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    np.testing.assert_allclose(m.key_qpos[0], g.home_qpos())


def test_lab_has_obstacles_and_walls():
    sc = load_scenario("lab_gA")
    m = g.load_mujoco_model(sc)
    names = [m.geom(i).name for i in range(m.ngeom)]
    assert sum(n.startswith(g.OBSTACLE_PREFIX) for n in names) == len(sc.world.obstacles)
    assert sum(n.startswith(g.WALL_PREFIX) for n in names) == 4
    np.testing.assert_allclose(m.key_qpos[0][:2], sc.robot.start[:2])


def test_bad_physics_option_is_rejected():
    with pytest.raises(g.Go2ModelError, match="timestep"):
        g.PhysicsOptions(timestep=0.002)


def test_lab_geometry_heights_and_wall_faces():
    from dataclasses import replace

    sc = load_scenario("short_corridor")
    m = g.load_mujoco_model(sc)
    o = m.geom("obstacle_0")
    assert o.size[1] * 2 == pytest.approx(1.0) and o.size[0] == pytest.approx(sc.world.obstacles[0].r)
    sx, sy = sc.world.size
    for i in range(4):
        assert m.geom(f"wall_{i}").size[2] * 2 == pytest.approx(2.0)
    assert m.geom_pos[m.geom("wall_0").id][1] + m.geom("wall_0").size[1] == pytest.approx(0.0)
    assert m.geom_pos[m.geom("wall_1").id][1] - m.geom("wall_1").size[1] == pytest.approx(sy)
    assert m.geom_pos[m.geom("wall_2").id][0] + m.geom("wall_2").size[0] == pytest.approx(0.0)
    assert m.geom_pos[m.geom("wall_3").id][0] - m.geom("wall_3").size[0] == pytest.approx(sx)
    open_lab = replace(sc, world=replace(sc.world, walls=False))
    m2 = g.load_mujoco_model(open_lab)
    assert not any(m2.geom(i).name.startswith(g.WALL_PREFIX) for i in range(m2.ngeom))


def test_write_mjcf_roundtrip(tmp_path):
    xml = g.write_mjcf(tmp_path / "go2.xml", "lab_gA")
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "go2.xml"))
    assert m.nu == 12 and "obstacle_0" in xml
