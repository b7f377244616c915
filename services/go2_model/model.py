"""Loaders and conventions: MuJoCo and Pinocchio models of the same Go2 tree.

Joint order: the model order *is* the wire order (Unitree FR FL RR RL x (hip, thigh, calf)),
in MuJoCo (``qpos[7:]``, ``qvel[6:]``, ``ctrl``) and in Pinocchio (``q[7:]``, ``v[6:]``).
``WIRE_TO_MODEL`` / ``MODEL_TO_WIRE`` exist so code can say so explicitly.

Free-flyer conventions differ:
  MuJoCo    qpos = (x y z, qw qx qy qz, joints),  qvel = (v_world, omega_base, dq)
  Pinocchio q    = (x y z, qx qy qz qw, joints),  v    = (v_base, omega_base, dq)
(``v_world`` is the base origin's linear velocity in the world, ``v_base`` the same vector in
the base frame.) Use :func:`mj_to_pin_q`, :func:`mj_to_pin_v` and their inverses.
"""

from __future__ import annotations

import os
import tempfile
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from services.common.geometry import quat_to_matrix, yaw_quat

from .mjcf import FOOT_SITES, LidarMount, PhysicsOptions, lab_mjcf, robot_mjcf
from .params import Go2ModelError, load_params

__all__ = [
    "WIRE_TO_MODEL",
    "MODEL_TO_WIRE",
    "FOOT_FRAMES",
    "HOME_JOINT_ANGLES",
    "STANDING_HEIGHT",
    "PinocchioGo2",
    "load_mujoco_model",
    "write_mjcf",
    "load_pinocchio_model",
    "wire_to_model",
    "model_to_wire",
    "home_qpos",
    "home_q_pin",
    "home_contact_height",
    "mj_to_pin_q",
    "pin_to_mj_q",
    "mj_to_pin_v",
    "pin_to_mj_v",
]

WIRE_TO_MODEL = np.arange(12)  # model_vec = wire_vec[WIRE_TO_MODEL]
MODEL_TO_WIRE = np.arange(12)  # wire_vec = model_vec[MODEL_TO_WIRE]
FOOT_FRAMES = FOOT_SITES  # ("FR_foot", "FL_foot", "RR_foot", "RL_foot"): foot sphere centres
HOME_JOINT_ANGLES = np.tile(load_params().home_leg_angles, 4)  # (12,) [rad], wire order
STANDING_HEIGHT = load_params().standing_height_nominal  # 0.28 m, the paper's nominal base height


def wire_to_model(x: np.ndarray) -> np.ndarray:
    """(12,) joint vector in wire order -> model order."""
    x = np.asarray(x)
    if x.shape[-1] != 12:
        raise Go2ModelError(f"wire_to_model: expected a last dimension of 12, got shape {x.shape}")
    return x[..., WIRE_TO_MODEL]


def model_to_wire(x: np.ndarray) -> np.ndarray:
    """(12,) joint vector in model order -> wire order."""
    x = np.asarray(x)
    if x.shape[-1] != 12:
        raise Go2ModelError(f"model_to_wire: expected a last dimension of 12, got shape {x.shape}")
    return x[..., MODEL_TO_WIRE]


def write_mjcf(path: str | os.PathLike, scenario=None, **kw) -> str:
    """Write the MJCF (robot on a floor, or in a scenario's lab) to ``path``; returns the XML."""
    if scenario is None:
        xml = robot_mjcf(floor=True, **kw)
    else:
        if isinstance(scenario, (str, os.PathLike)):
            from services.common.scenario import load_scenario

            scenario = load_scenario(os.fspath(scenario))
        xml = lab_mjcf(scenario, **kw)
    with open(path, "w") as f:
        f.write(xml)
    return xml


def load_mujoco_model(
    scenario=None,
    *,
    base_height: float | None = None,
    lidar: LidarMount | None = None,
    physics: PhysicsOptions | None = None,
) -> Any:
    """``mujoco.MjModel`` of the Go2: alone on a floor (``scenario=None``) or in the lab.

    ``scenario`` is a ``services.common.scenario.Scenario`` or a path/name ``load_scenario`` accepts.
    The keyframe ``"home"`` (key 0) holds the home pose at ``robot.start``. ``lidar``/``physics``
    default to ``LidarMount()`` / ``PhysicsOptions()``.
    """
    import mujoco

    lidar = lidar or LidarMount()
    physics = physics or PhysicsOptions()

    if scenario is None:
        xml = robot_mjcf(floor=True, base_height=base_height, lidar=lidar, physics=physics)
    else:
        if isinstance(scenario, (str, os.PathLike)):
            from services.common.scenario import load_scenario

            scenario = load_scenario(os.fspath(scenario))
        xml = lab_mjcf(scenario, base_height=base_height, lidar=lidar, physics=physics)
    return mujoco.MjModel.from_xml_string(xml)


class PinocchioGo2(NamedTuple):
    """``model, foot_frames = load_pinocchio_model()``."""

    model: Any  # pinocchio.Model with a free-flyer root (nq = 19, nv = 18); the library is untyped
    foot_frames: tuple[str, ...]  # frame names of the foot sphere centres, FR FL RR RL


def _build_pin_from_mjcf():
    import pinocchio as pin

    xml = robot_mjcf(floor=False, base_height=0.0)
    fd, path = tempfile.mkstemp(prefix="tandem_go2_", suffix=".xml")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        return pin.buildModelFromMJCF(path)
    finally:
        os.unlink(path)


def load_pinocchio_model() -> PinocchioGo2:
    """Pinocchio model read from the same MJCF (``pinocchio.buildModelFromMJCF``).

    Free-flyer root joint ``root``; joints ``<leg>_<hip|thigh|calf>_joint`` in wire order;
    frames ``base``, ``imu``, ``lidar``, ``<leg>_foot`` (foot sphere centre; the contact point
    with flat ground lies ``foot_radius`` = 0.022 m below it). Rotor armature, damping, dry
    friction, joint and torque limits are carried over by the parser.
    """
    model = _build_pin_from_mjcf()
    # the parser bounds the free-flyer at +-1.01; give the base translation room in a lab
    model.lowerPositionLimit[:3] = -100.0
    model.upperPositionLimit[:3] = 100.0
    if model.nq != 19 or model.nv != 18:
        raise Go2ModelError(f"Pinocchio read nq={model.nq}, nv={model.nv}; expected a free-flyer with 12 joints")
    for f in FOOT_FRAMES:
        if not model.existFrame(f):
            raise Go2ModelError(f"Pinocchio model lacks foot frame {f!r}")
    return PinocchioGo2(model, FOOT_FRAMES)


def home_qpos(x: float = 0.0, y: float = 0.0, yaw: float = 0.0, base_height: float | None = None) -> np.ndarray:
    """MuJoCo qpos (19,) of the home pose: base at ``base_height`` (default 0.27 m), legs (0, 0.9, -1.8)."""
    h = load_params().home_base_height if base_height is None else base_height
    return np.concatenate([[x, y, h], yaw_quat(yaw), HOME_JOINT_ANGLES])


def home_q_pin(base_height: float | None = None) -> np.ndarray:
    """Pinocchio q (19,) of the home pose at the origin."""
    return mj_to_pin_q(home_qpos(base_height=base_height))


@lru_cache(maxsize=8)
def home_contact_height(leg_angles: tuple[float, float, float] | None = None) -> float:
    """Base height [m] at which the feet of a level base in the given leg pose just touch z = 0.

    For the home angles (0, 0.9, -1.8) this is about 0.2884 m; the table's keyframe height
    0.27 m lets the feet sink 1.8 cm, which is how the Menagerie model starts too.
    """
    import mujoco

    p = load_params()
    ang = p.home_leg_angles if leg_angles is None else leg_angles
    m = mujoco.MjModel.from_xml_string(robot_mjcf(floor=False, base_height=0.0))
    d = mujoco.MjData(m)
    d.qpos[:] = np.concatenate([[0, 0, 0, 1, 0, 0, 0], np.tile(ang, 4)])
    mujoco.mj_kinematics(m, d)
    zs = [d.site(s).xpos[2] for s in FOOT_SITES]
    return float(-min(zs) + p.foot_radius)


def mj_to_pin_q(qpos: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (.., 19) -> Pinocchio q (quaternion w-last)."""
    qpos = np.asarray(qpos, dtype=float)
    if qpos.shape[-1] != 19:
        raise Go2ModelError(f"mj_to_pin_q: expected 19 values, got shape {qpos.shape}")
    q = qpos.copy()
    q[..., 3:6] = qpos[..., 4:7]
    q[..., 6] = qpos[..., 3]
    return q


def pin_to_mj_q(q: np.ndarray) -> np.ndarray:
    """Pinocchio q (.., 19) -> MuJoCo qpos (quaternion w-first)."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 19:
        raise Go2ModelError(f"pin_to_mj_q: expected 19 values, got shape {q.shape}")
    qpos = q.copy()
    qpos[..., 3] = q[..., 6]
    qpos[..., 4:7] = q[..., 3:6]
    return qpos


def mj_to_pin_v(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """MuJoCo qvel (18,) -> Pinocchio v (18,): the linear part rotated into the base frame."""
    qpos = np.asarray(qpos, dtype=float)
    qvel = np.asarray(qvel, dtype=float)
    if qpos.shape != (19,) or qvel.shape != (18,):
        raise Go2ModelError(f"mj_to_pin_v: expected qpos (19,) and qvel (18,), got {qpos.shape}, {qvel.shape}")
    v = qvel.copy()
    v[0:3] = quat_to_matrix(qpos[3:7]).T @ qvel[0:3]
    return v


def pin_to_mj_v(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Pinocchio v (18,) at Pinocchio q (19,) -> MuJoCo qvel (18,)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    if q.shape != (19,) or v.shape != (18,):
        raise Go2ModelError(f"pin_to_mj_v: expected q (19,) and v (18,), got {q.shape}, {v.shape}")
    qvel = v.copy()
    qvel[0:3] = quat_to_matrix(np.array([q[6], q[3], q[4], q[5]])) @ v[0:3]
    return qvel
