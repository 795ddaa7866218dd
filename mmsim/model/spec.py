"""The robot's constants as plain values (no MuJoCo): what the kinematics, the controllers and the scenario
checks need to know about the arm and the actuators. `mmsim.model.robot` reads them from the compiled model."""

from __future__ import annotations

from typing import NamedTuple

# The model's names (models/xr4000_puma560): joints, and an actuator per joint named as the joint.
BASE_JOINTS = ("base_x", "base_y", "base_yaw")
ARM_JOINTS = ("j1", "j2", "j3", "j4", "j5", "j6")
JOINTS = BASE_JOINTS + ARM_JOINTS
SITES = ("shoulder", "wrist_center", "gripper")
# The arm bodies: link{i+1} sits in link{i} at Tz(d_i) Tx(a_i) Rx(alpha_i) (standard DH).
ARM_BODIES = ("link1", "link2", "link3", "link4", "link5", "link6")


class ArmGeometry(NamedTuple):
    """Puma560 standard DH constants of the position chain, and the joint limits. Lengths in [m]."""

    a2: float
    a3: float
    d3: float
    d4: float
    shoulder_height_m: float  # shoulder above the floor, base frame z (deck height + d1)
    q_min: tuple[float, ...]  # (6,) joint lower limits [rad]
    q_max: tuple[float, ...]  # (6,) joint upper limits [rad]


class RobotLimits(NamedTuple):
    """What the actuators can do: the base's unicycle speed and acceleration limits and the arm's joint
    speed limits (the velocity actuators' control ranges)."""

    v_max: float  # base longitudinal speed [m/s]
    omega_max: float  # base yaw rate [rad/s]
    accel_max: float  # [m/s^2]
    alpha_max: float  # [rad/s^2]
    q_dot_max: tuple[float, ...]  # (6,) joints j1..j6 [rad/s]
    # (6,) time constants of the joints' velocity servos [s]: the largest joint-space inertia the joint sees
    # (with its armature) over (gain kv + viscous damping); a commanded rate is reached in about this time.
    servo_time_constant_s: tuple[float, ...] = (0.0,) * 6
