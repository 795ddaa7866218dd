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
# The guard brings each arm joint to rest this far short of its limit [rad] (the safety filter's stops; the
# loader's reach checks use the same stops).
JOINT_STOP_RAD = 0.02


class ArmGeometry(NamedTuple):
    """Puma560 standard DH constants of the position chain, and the joint limits. Lengths in [m]."""

    a2: float
    a3: float
    d3: float
    d4: float
    shoulder_height_m: float  # shoulder above the floor, base frame z (deck height + d1)
    q_min: tuple[float, ...]  # (6,) joint lower limits [rad]
    q_max: tuple[float, ...]  # (6,) joint upper limits [rad]


class ServoModel(NamedTuple):
    """The arm's velocity servos and the loads they meet, as the guard's margin needs them (read from the model
    by `mmsim.model.robot`; docs/paper.md, section 6). A joint under a load torque runs slower or faster than
    commanded by load / (kv + damping); these say how large a scenario's loads on each joint can be."""

    kv: tuple[float, ...]  # (6,) velocity gains of the servos of j1..j6 [N m s/rad]
    torque_max: tuple[float, ...]  # (6,) their torque limits [N m]
    # Per body (`base`, `link1`..`link6`): the largest distance of its centre of mass from the axes of j1, j2 and
    # j3 over the joints' ranges [m]: a force F on the body loads joint i by at most |F| times that.
    lever_m: tuple[tuple[str, tuple[float, float, float]], ...]
    base_coupling_kg_m: float  # largest |M[j3, (base_x, base_y)]|: j3's load per m/s^2 of the base [kg m]
    arm_coupling_kg_m2: tuple[float, float]  # largest |M[j3, j1]|, |M[j3, j2]| [kg m^2]
    base_force_max_N: float  # the base's servo force limit per planar axis [N]
    total_mass_kg: float  # the robot's mass, base and arm [kg]

    def lever(self, body: str) -> tuple[float, float, float]:
        """(r1, r2, r3) [m] of `body` (zeros for a body the joints j1..j3 do not carry)."""
        return dict(self.lever_m).get(body, (0.0, 0.0, 0.0))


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
    servos: ServoModel | None = None  # the servos and their loads (None: not known, the load terms are left out)
