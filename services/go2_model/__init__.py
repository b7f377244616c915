"""The project's Go2 model: one parameter table -> MuJoCo MJCF and Pinocchio model.

Quick use::

    from services.go2_model import load_mujoco_model, load_pinocchio_model, home_qpos
    m = load_mujoco_model()                     # robot on a floor; load_mujoco_model(scenario) for the lab
    model, feet = load_pinocchio_model()        # pinocchio.Model (free-flyer), ("FR_foot", ...)
    q = mj_to_pin_q(d.qpos); v = mj_to_pin_v(d.qpos, d.qvel)
    q, v = pin_state(low_state, base_state)     # Go2 messages -> the same Pinocchio state

Joint order everywhere is the wire order (FR FL RR RL x hip, thigh, calf). See README.md.
"""

from .mjcf import (
    FOOT_SITES,
    GEOM_GROUP_LAB,
    GEOM_GROUP_ROBOT,
    IMU_SITE,
    LIDAR_SITE,
    OBSTACLE_PREFIX,
    WALL_PREFIX,
    LidarMount,
    PhysicsOptions,
    lab_mjcf,
    robot_mjcf,
)
from .model import (
    FOOT_FRAMES,
    HOME_JOINT_ANGLES,
    MODEL_TO_WIRE,
    STANDING_HEIGHT,
    WIRE_TO_MODEL,
    PinocchioGo2,
    home_contact_height,
    home_q_pin,
    home_qpos,
    load_mujoco_model,
    load_pinocchio_model,
    mj_to_pin_q,
    mj_to_pin_v,
    model_to_wire,
    pin_to_mj_q,
    pin_to_mj_v,
    wire_to_model,
    write_mjcf,
)
from .params import JOINT_KINDS, LEGS, PARAMS_FILE, Go2ModelError, Go2Params, load_params
from .state import foot_positions, hip_offsets, pin_state

__all__ = [
    "FOOT_SITES",
    "GEOM_GROUP_LAB",
    "GEOM_GROUP_ROBOT",
    "IMU_SITE",
    "LIDAR_SITE",
    "OBSTACLE_PREFIX",
    "WALL_PREFIX",
    "LidarMount",
    "PhysicsOptions",
    "lab_mjcf",
    "robot_mjcf",
    "FOOT_FRAMES",
    "HOME_JOINT_ANGLES",
    "MODEL_TO_WIRE",
    "STANDING_HEIGHT",
    "WIRE_TO_MODEL",
    "PinocchioGo2",
    "home_contact_height",
    "home_q_pin",
    "home_qpos",
    "load_mujoco_model",
    "load_pinocchio_model",
    "mj_to_pin_q",
    "mj_to_pin_v",
    "model_to_wire",
    "pin_to_mj_q",
    "pin_to_mj_v",
    "wire_to_model",
    "write_mjcf",
    "JOINT_KINDS",
    "LEGS",
    "PARAMS_FILE",
    "Go2ModelError",
    "Go2Params",
    "load_params",
    "foot_positions",
    "hip_offsets",
    "pin_state",
]
