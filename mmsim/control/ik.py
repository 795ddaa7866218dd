"""Inverse kinematics strategies: joint rates of j1..j3 for a desired wrist-centre velocity, given the
base's motion (paper eq. 4, q_dot = J^-1 (r_A_dot - F(v_B, omega_B))).

A strategy is given to a controller when it is built (`ControllerSetup.ik`) and called once a tick:

- `AnalyticIK` (`--ik analytic`): the closed-form inverse of `mmsim.model.kinematics`. Within the
  singularity tolerances (|rho| or |d4 c3 + a3 s3| below 1 cm) it does what a real arm's controller does
  there: damped least squares, q_dot = J^T (J J^T + lambda^2 I)^-1 (r_A_dot - F), with lambda rising from 0
  at the tolerance to DAMPING_MAX_M on the singularity (so the command is continuous), and it flags the
  tick as singular.
- `MinkIK` (`--ik mink`, `mmsim.control.ik_mink`): mink's differential IK on MuJoCo, with the joint limits.
- `ComparedIK` (`--ik both`): controls with the analytic answer, solves with mink too, and reports the
  difference (mink minus analytic) as telemetry `ik_diff_qd1..3`.

With a tool task (docs/orientation.md) a controller calls `solve_pose` instead: all six rates, for the wrist
centre's velocity and the tool's angular velocity. The analytic answer is eq. (4) for j1..j3 and the wrist's
analytic inverse for j4..j6 (`mmsim.model.wrist.wrist_rates`), the wrist making up the tool's angular
velocity less what the base's yaw and j1..j3 give it; mink solves a FrameTask on the tool site over the six
joints; `ComparedIK` reports `ik_diff_qd1..6`.
"""

from __future__ import annotations

import numpy as np

from mmsim.control.api import IKSolution, IKStrategy, Observation
from mmsim.errors import SingularJacobianError, UsageError
from mmsim.model import kinematics as kin
from mmsim.model import wrist
from mmsim.model.spec import ArmGeometry

__all__ = ["AnalyticIK", "ComparedIK", "IKSolution", "IKStrategy"]

# Damped least squares on the singularity itself [m] (J in m/rad): the joint rates stay below
# |r_A_dot - F| / (2 lambda), 1.5 rad/s at 0.15 m/s.
DAMPING_MAX_M = 0.05


class AnalyticIK(IKStrategy):
    """The closed-form J^-1 (eq. 4); damped least squares, flagged singular, within the tolerances."""

    name = "analytic"

    def __init__(self, geometry: ArmGeometry):
        self.geometry = geometry

    def solve(self, observation, r_A_dot, v_B, omega_B) -> IKSolution:
        try:
            q_dot = kin.arm_joint_velocity_tuple(self.geometry, observation.base_pose[2], observation.arm_q,
                                                 r_A_dot, v_B, omega_B)
        except SingularJacobianError:
            return IKSolution(self.damped(observation, r_A_dot, v_B, omega_B), True)
        return IKSolution(q_dot, False)

    def damped(self, observation, r_A_dot, v_B: float, omega_B: float) -> tuple[float, float, float]:
        """Damped least squares near a singularity, lambda^2 = DAMPING_MAX_M^2 (1 - (m / tol)^2) for the
        nearer singularity's measure m (0 at its tolerance, DAMPING_MAX_M on it)."""
        g, theta_B, q = self.geometry, observation.base_pose[2], np.array(observation.arm_q)
        shoulder, elbow = kin.singularity_measures(g, q)
        share = min(1.0, shoulder / kin.SHOULDER_SINGULARITY_TOL_M, elbow / kin.ELBOW_SINGULARITY_TOL_M)
        lam2 = DAMPING_MAX_M**2 * (1.0 - share * share)
        J = kin.world_jacobian(g, theta_B, q)  # (3, 3)
        b = np.asarray(r_A_dot) - kin.base_motion_term(g, theta_B, q, v_B, omega_B)
        x = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(3), b)
        return float(x[0]), float(x[1]), float(x[2])

    def solve_pose(self, observation, r_A_dot, omega_T, v_B, omega_B) -> IKSolution:
        sol = self.solve(observation, r_A_dot, v_B, omega_B)
        theta_B, q = observation.base_pose[2], observation.arm_q
        arm = wrist.arm_angular_velocity(theta_B, q, sol.q_dot, omega_B)  # the base's and j1..j3's share
        w, _ = wrist.wrist_rates(theta_B, q, (omega_T[0] - arm[0], omega_T[1] - arm[1], omega_T[2] - arm[2]))
        return IKSolution((*sol.q_dot, *w), sol.singular)


class ComparedIK(IKStrategy):
    """Controls with `primary` (analytic) and solves the same eq. (4) with `check` (mink) every tick."""

    name = "both"
    telemetry_fields = ("ik_diff_qd1", "ik_diff_qd2", "ik_diff_qd3")
    pose_telemetry_fields = tuple(f"ik_diff_qd{i}" for i in range(1, 7))

    def __init__(self, primary: IKStrategy, check: IKStrategy):
        self.primary, self.check = primary, check

    def solve(self, observation, r_A_dot, v_B, omega_B) -> IKSolution:
        a = self.primary.solve(observation, r_A_dot, v_B, omega_B)
        b = self.check.solve(observation, r_A_dot, v_B, omega_B).q_dot
        qa = a.q_dot
        return IKSolution(qa, a.singular, (b[0] - qa[0], b[1] - qa[1], b[2] - qa[2]))

    def solve_pose(self, observation, r_A_dot, omega_T, v_B, omega_B) -> IKSolution:
        a = self.primary.solve_pose(observation, r_A_dot, omega_T, v_B, omega_B)
        b = self.check.solve_pose(observation, r_A_dot, omega_T, v_B, omega_B).q_dot
        return IKSolution(a.q_dot, a.singular, tuple(y - x for x, y in zip(a.q_dot, b)))
