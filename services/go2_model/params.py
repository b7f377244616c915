"""The Go2's physical figures, read from ``go2_physical_parameters.toml`` (one source of truth).

Everything the MJCF and the Pinocchio model need is derived here, per leg, with the
mirroring rules of the table: left-side values are given; right legs mirror y, rear hip
links mirror x of their centre of mass. Units: m, kg, kg*m^2, rad, N*m.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from shared_msgs.errors import TandemError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

__all__ = [
    "PARAMS_FILE",
    "LEGS",
    "JOINT_KINDS",
    "Go2ModelError",
    "BodySpec",
    "LegSpec",
    "Go2Params",
    "load_params",
]

PARAMS_FILE = Path(__file__).resolve().parent / "go2_physical_parameters.toml"

LEGS = ("FR", "FL", "RR", "RL")  # the model's leg order = Unitree's wire order
JOINT_KINDS = ("hip", "thigh", "calf")  # abduction, hip pitch, knee


class Go2ModelError(TandemError, ValueError):
    """A bad parameter file, configuration or argument for the Go2 model."""


Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class BodySpec:
    """One rigid body of the tree: joint placement in the parent, joint, inertia."""

    name: str  # body name, e.g. "FR_thigh"
    joint: str  # joint name, e.g. "FR_thigh_joint"
    pos: Vec3  # joint origin in the parent body frame [m]
    axis: Vec3  # joint axis in the body frame
    range: tuple[float, float]  # joint limits [rad]
    mass: float  # [kg]
    com: Vec3  # centre of mass in the body frame [m]
    inertia_diag: Vec3  # principal moments [kg*m^2]
    inertia_quat: tuple[float, float, float, float]  # principal axes (w, x, y, z) in the body frame
    torque_limit: float  # [N*m]


@dataclass(frozen=True)
class LegSpec:
    name: str  # "FR" ...
    hip: BodySpec
    thigh: BodySpec
    calf: BodySpec
    foot_pos: Vec3  # foot sphere centre in the calf frame [m]

    @property
    def bodies(self) -> tuple[BodySpec, BodySpec, BodySpec]:
        return (self.hip, self.thigh, self.calf)


@dataclass(frozen=True)
class Go2Params:
    """The whole robot as derived from the TOML table."""

    base_mass: float
    base_com: Vec3
    base_inertia_diag: Vec3
    base_inertia_quat: tuple[float, float, float, float]
    base_box_half_extents: Vec3
    imu_site: Vec3
    legs: tuple[LegSpec, LegSpec, LegSpec, LegSpec]  # FR FL RR RL
    foot_radius: float
    foot_friction: float
    joint_damping: float
    joint_armature: float
    joint_frictionloss: float
    total_mass_nominal: float
    standing_height_nominal: float
    home_base_height: float
    home_leg_angles: Vec3  # (abduction, hip, knee) [rad]
    low_level_rate_hz: float

    @property
    def total_mass(self) -> float:
        """Sum of all body masses [kg] (the table's nominal figure is ``total_mass_nominal``)."""
        return self.base_mass + sum(b.mass for leg in self.legs for b in leg.bodies)

    @property
    def torque_limits(self):
        """(12,) torque limits in the model order = wire order [N*m]."""
        import numpy as np

        return np.array([b.torque_limit for leg in self.legs for b in leg.bodies])

    @property
    def joint_lower(self):
        import numpy as np

        return np.array([b.range[0] for leg in self.legs for b in leg.bodies])

    @property
    def joint_upper(self):
        import numpy as np

        return np.array([b.range[1] for leg in self.legs for b in leg.bodies])


def _get(raw: dict[str, Any], key: str) -> Any:
    val: Any = raw
    try:
        for k in key.split("."):
            val = val[k]
    except KeyError as exc:
        raise Go2ModelError(f"{PARAMS_FILE.name}: missing key {key!r}") from exc
    return val


def _num(raw: dict[str, Any], key: str) -> float:
    """The number at ``key`` (dotted path)."""
    return float(_get(raw, key))


def _vec(raw: dict[str, Any], key: str, n: int) -> list[float]:
    """The list of ``n`` numbers at ``key`` (dotted path)."""
    val = _get(raw, key)
    if not isinstance(val, list) or len(val) != n:
        raise Go2ModelError(f"{PARAMS_FILE.name}: {key} must be a list of {n} numbers, got {val!r}")
    return [float(x) for x in val]


def _v(raw: dict[str, Any], key: str) -> Vec3:
    x = _vec(raw, key, 3)
    return (x[0], x[1], x[2])


def _v2(raw: dict[str, Any], key: str) -> tuple[float, float]:
    x = _vec(raw, key, 2)
    return (x[0], x[1])


def _v4(raw: dict[str, Any], key: str) -> tuple[float, float, float, float]:
    x = _vec(raw, key, 4)
    return (x[0], x[1], x[2], x[3])


def _leg(raw: dict, leg: str) -> LegSpec:
    right = leg[1] == "R"
    rear = leg[0] == "R"
    sy = -1.0 if right else 1.0
    sx = -1.0 if rear else 1.0
    j = raw["joints"]
    a = raw["actuators"]
    ident = (1.0, 0.0, 0.0, 0.0)

    hc = _v(raw, "hip_link.com")
    hip = BodySpec(
        name=f"{leg}_hip",
        joint=f"{leg}_hip_joint",
        pos=_v(raw, f"hips.{leg}"),
        axis=_v(raw, "joints.axis_abduction"),
        range=_v2(raw, "joints.range_abduction"),
        mass=_num(raw, "hip_link.mass"),
        com=(sx * hc[0], sy * hc[1], hc[2]),
        inertia_diag=_v(raw, "hip_link.inertia_diag"),
        inertia_quat=ident,
        torque_limit=float(a["torque_limit_hip_and_thigh"]),
    )
    to = _v(raw, "hip_link.thigh_offset")
    tc = _v(raw, "thigh_link.com")
    thigh = BodySpec(
        name=f"{leg}_thigh",
        joint=f"{leg}_thigh_joint",
        pos=(to[0], sy * to[1], to[2]),
        axis=_v(raw, "joints.axis_hip"),
        range=_v2(raw, "joints.range_rear_hip" if rear else "joints.range_front_hip"),
        mass=_num(raw, "thigh_link.mass"),
        com=(tc[0], sy * tc[1], tc[2]),
        inertia_diag=_v(raw, "thigh_link.inertia_diag"),
        inertia_quat=ident,
        torque_limit=float(a["torque_limit_hip_and_thigh"]),
    )
    cc = _v(raw, "calf_link.com")
    calf = BodySpec(
        name=f"{leg}_calf",
        joint=f"{leg}_calf_joint",
        pos=(0.0, 0.0, -_num(raw, "thigh_link.length")),
        axis=_v(raw, "joints.axis_knee"),
        range=_v2(raw, "joints.range_knee"),
        mass=_num(raw, "calf_link.mass"),
        com=(cc[0], sy * cc[1], cc[2]),
        inertia_diag=_v(raw, "calf_link.inertia_diag"),
        inertia_quat=ident,
        torque_limit=float(a["torque_limit_knee"]),
    )
    del j
    return LegSpec(leg, hip, thigh, calf, foot_pos=_v(raw, "foot.position_in_calf"))


@lru_cache(maxsize=4)
def load_params(path: str | None = None) -> Go2Params:
    """Read the figures (default: the table shipped with this package) into :class:`Go2Params`."""
    p = Path(path) if path else PARAMS_FILE
    if not p.exists():
        raise Go2ModelError(f"Go2 parameter file {str(p)!r} not found")
    raw = tomllib.loads(p.read_text())
    iq = _v4(raw, "base.inertia_quat")
    return Go2Params(
        base_mass=_num(raw, "base.mass"),
        base_com=_v(raw, "base.com"),
        base_inertia_diag=_v(raw, "base.inertia_diag"),
        base_inertia_quat=iq,
        base_box_half_extents=_v(raw, "base.collision_box_half_extents"),
        imu_site=_v(raw, "base.imu_site"),
        legs=tuple(_leg(raw, leg) for leg in LEGS),  # type: ignore[arg-type]
        foot_radius=_num(raw, "foot.radius"),
        foot_friction=_num(raw, "foot.friction"),
        joint_damping=_num(raw, "joints.damping"),
        joint_armature=_num(raw, "joints.armature"),
        joint_frictionloss=_num(raw, "joints.frictionloss"),
        total_mass_nominal=_num(raw, "total_mass"),
        standing_height_nominal=_num(raw, "standing_height"),
        home_base_height=_num(raw, "home_pose.base_height"),
        home_leg_angles=_v(raw, "home_pose.joint_angles_per_leg"),
        low_level_rate_hz=_num(raw, "actuators.low_level_rate_hz"),
    )
