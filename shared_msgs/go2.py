"""The Go2's low-level interface, the same for the MuJoCo bridge and the real robot.

Joint order on the wire is Unitree's motor order: FR, FL, RR, RL legs, each (hip
abduction, thigh/hip pitch, calf/knee). Quaternions are (w, x, y, z).
"""

from __future__ import annotations

from .codec import Header, array, f64, flag, i64, message, text

__all__ = ["LEG_NAMES", "JOINT_NAMES", "LowState", "LowCmd", "BaseState", "LidarScan"]

LEG_NAMES = ("FR", "FL", "RR", "RL")
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in ("hip", "thigh", "calf"))


@message("LowState")
class LowState:
    """Joint and IMU state (bridge -> wbc, srb_mpc), 500 Hz."""

    header: Header
    q: object = array("<f8", (12,), "rad", "joint positions, Unitree order")
    dq: object = array("<f8", (12,), "rad/s", "joint velocities")
    tau_est: object = array("<f8", (12,), "N*m", "estimated joint torques")
    imu_quat: object = array("<f8", (4,), "", "IMU orientation (w, x, y, z), world <- imu")
    gyro: object = array("<f8", (3,), "rad/s", "IMU angular velocity, body frame")
    accel: object = array("<f8", (3,), "m/s^2", "IMU specific force, body frame")
    foot_force: object = array("<f8", (4,), "N", "foot contact force estimate, FR FL RR RL")
    tick: int = i64(0, "", "robot/sim tick counter")


@message("LowCmd")
class LowCmd:
    """Per-joint command, the Go2 LowCmd meaning: tau = kp (q - q_m) + kd (dq - dq_m) + tau (wbc -> bridge)."""

    header: Header
    q: object = array("<f8", (12,), "rad", "position targets")
    dq: object = array("<f8", (12,), "rad/s", "velocity targets")
    kp: object = array("<f8", (12,), "N*m/rad", "position gains")
    kd: object = array("<f8", (12,), "N*m*s/rad", "velocity gains")
    tau: object = array("<f8", (12,), "N*m", "feed-forward torques")
    damping: bool = flag(False, "True: the sender asks for damping (kp = 0, kd > 0)")


@message("BaseState")
class BaseState:
    """Floating-base estimate (bridge / estimator -> wbc, srb_mpc), 500 Hz, world frame."""

    header: Header
    position: object = array("<f8", (3,), "m", "base origin in world")
    quat: object = array("<f8", (4,), "", "base orientation (w, x, y, z), world <- base")
    lin_vel: object = array("<f8", (3,), "m/s", "base linear velocity in world")
    ang_vel: object = array("<f8", (3,), "rad/s", "base angular velocity in the base frame")
    source: str = text("sim", "sim | estimator")


@message("LidarScan")
class LidarScan:
    """One LiDAR frame in the sensor frame (bridge -> perception), 10 Hz.

    ``header.stamp_ns`` is when the frame becomes visible, its end: the frame started at
    ``stamp - frame_period``, and point i was measured at that start + time_offsets[i].
    """

    header: Header
    points: object = array("<f4", (-1, 3), "m", "points in the sensor frame")
    time_offsets: object = array("<f4", (-1,), "s", "per-point time after the frame start, monotonic")
    intensity: object = array("<f4", (-1,), "", "return intensity (may be empty)")
    frame_period: float = f64(0.1, "s", "duration of the frame")
    sensor_in_base: object = array("<f8", (7,), "", "sensor pose in the base frame: x y z qw qx qy qz")
