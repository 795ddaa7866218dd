"""The orientation law (docs/orientation.md): the tool frame follows the tool task's orientation on SO(3).

Every tick, from the observation alone (the joint angles, the base pose estimate):

1. where the task is: the path parameter sigma of the point of the wrist's path nearest the measured wrist
   centre (one Gauss-Newton step on |r_w(sigma) - r_A|^2 from the gripper reference's s_A: the wrist lags
   along the tangent, where the path's curvature does not enter), so that the tool is turned as the task
   asks where the tool is, not where its reference is (ahead by the arm's lag);
2. the desired frame R_d = R(sigma) and its angular velocity omega_d = w(sigma) s_A_dot (the reference's rate:
   in steady state the wrist moves along the path as fast as its reference);
3. the error on SO(3): e = log(R_d R^T) (world; |e| is the angle between the two frames), R = R_w^6 from the
   joints and the base's heading (`mmsim.model.wrist.tool_rotation`);
4. the law, omega_T = R R_d^T omega_d + k_O e: if the tool turns at omega_T, E = R_d R^T obeys
   E_dot = [omega_d - E omega_T] E = [-k_O e] E, so the error keeps its axis and its angle decays exactly as
   exp(-k_O t). (The feedforward is carried into the tool's frame; a plain omega_d would leave the term
   (I - E) omega_d, which to first order turns the error's axis with the task, and the decay is exact no
   more.)
5. the IK gives the six rates for (r_A_dot, omega_T) (`IKStrategy.solve_pose`: the wrist makes up omega_T less
   what the base's yaw and j1..j3 already turn the tool by); `rates` then takes off j4..j6's share of what
   the joint stages (the guard) changed in j1..j3, and keeps the wrist's limits: its speed limits by scaling
   the three rates together (so the tool still turns about the same axis), then each joint's stops
   (WRIST_STOP_RAD short of the limit, slowing within WRIST_LIMIT_MARGIN_RAD of it, like the guard's joint
   box for j1..j3).

The wrist's singularity (q5 near 0, j4 and j6 aligned) is handled in the inverse: damped least squares
within 10 deg of it (`mmsim.model.wrist.wrist_rates`), flagged in the telemetry `wrist_singular`.
"""

from __future__ import annotations

import math

import numpy as np

from mmsim.control.api import ControllerSetup, Observation
from mmsim.control.wrist_law import WristLaw
from mmsim.model import wrist
from mmsim.model.rotations import dot, log_so3, mat_mul, mat_t_vec, mat_vec, sub

WRIST_STOP_RAD = 0.02  # the wrist joints come to rest this far short of their limits [rad]
WRIST_LIMIT_MARGIN_RAD = 0.1  # within this of a stop, a wrist joint's rate toward it shrinks to 0 [rad]


class OrientationLaw(WristLaw):
    """The tool frame follows the task's R(s) (see the module docstring)."""

    telemetry_fields = ("s_O", "e_O_deg", "wrist_singular", "wrist_limited")

    def __init__(self, setup: ControllerSetup):
        task = setup.scenario.tool
        self.path, self.k_O = task.path, task.k_O
        g, lim = setup.geometry, setup.limits
        self.q_dot_max = tuple(lim.q_dot_max[3:6])
        self.q_lo = tuple(v + WRIST_STOP_RAD for v in g.q_min[3:6])
        self.q_hi = tuple(v - WRIST_STOP_RAD for v in g.q_max[3:6])

    def reset(self, observation: Observation) -> None:
        self._telemetry = (math.nan, math.nan)

    def parameter(self, r_A, s: float, r_Ad, d_Ad) -> float:
        """sigma: the path parameter of the wrist path's point nearest r_A [m], one Gauss-Newton step from s,
        where the path is at r_Ad with derivative d_Ad."""
        step = dot(sub(r_Ad, r_A), d_Ad) / dot(d_Ad, d_Ad)
        return min(self.path.s_end, max(0.0, s - step))

    def target(self, observation, r_A, s, s_dot, r_Ad, d_Ad):
        theta_B, q = observation.base_pose[2], observation.arm_q
        sigma = self.parameter(r_A, s, r_Ad, d_Ad)
        _, R_d, w, _ = self.path.pose(sigma)
        R = wrist.tool_rotation(theta_B, q).tolist()
        e = log_so3(np.array(mat_mul(R_d, tuple(zip(*R)))))  # log(R_d R^T), world [rad]
        ff = mat_vec(R, mat_t_vec(R_d, (w[0] * s_dot, w[1] * s_dot, w[2] * s_dot)))  # R R_d^T omega_d
        k = self.k_O
        self._telemetry = (sigma, math.degrees(math.sqrt(float(e @ e))))
        return ff[0] + k * float(e[0]), ff[1] + k * float(e[1]), ff[2] + k * float(e[2])

    def rates(self, observation, ik_q_dot, q_dot, omega_B):
        theta_B, q = observation.base_pose[2], observation.arm_q
        x = ik_q_dot[3:6]
        change = (q_dot[0] - ik_q_dot[0], q_dot[1] - ik_q_dot[1], q_dot[2] - ik_q_dot[2])
        if change != (0.0, 0.0, 0.0):  # the joint stages moved j1..j3: the wrist makes up their turn of the tool
            fix, _ = wrist.wrist_rates(theta_B, q, wrist.arm_angular_velocity(theta_B, q, change, 0.0))
            x = (x[0] - fix[0], x[1] - fix[1], x[2] - fix[2])
        out, limited = self.limit(q, x)
        singular = abs(math.sin(q[4])) < wrist.WRIST_SINGULARITY_TOL
        return out, (*self._telemetry, float(singular), float(limited))

    def limit(self, q, x) -> tuple[tuple[float, float, float], bool]:
        """The wrist rates x [rad/s] within the speed limits (scaled together) and the stops (each joint)."""
        k = 1.0
        for i in range(3):
            if abs(x[i]) * k > self.q_dot_max[i]:
                k = self.q_dot_max[i] / abs(x[i])
        out, limited = [], k < 1.0
        for i in range(3):
            v, vmax = k * x[i], self.q_dot_max[i]
            up, down = self.q_hi[i] - q[3 + i], q[3 + i] - self.q_lo[i]  # room to each stop [rad]
            hi = vmax * min(1.0, max(0.0, up) / WRIST_LIMIT_MARGIN_RAD)
            lo = -vmax * min(1.0, max(0.0, down) / WRIST_LIMIT_MARGIN_RAD)
            if not lo <= v <= hi:
                v, limited = min(hi, max(lo, v)), True
            out.append(v)
        return (out[0], out[1], out[2]), limited
