"""A baseline without coordination: whole-body resolved-rate control of the wrist (docs/controllers.md).

    mmsim run scenarios/line.toml --controller mmsim.control.resolved_rate:ResolvedRateController

The gripper reference runs along the path with the paper's own speed law, s_dot = c_A e^{-alpha_A rho_A}
v_A0 / |r_A'| (eq. 9 with S_AB = 1: it waits while the wrist lags), and the wrist is driven from its error
to that reference alone, x_dot = r_Ad' s_dot + k_A (r_Ad - r_A). The five rates u = (v_B, omega_B, q1_dot,
q2_dot, q3_dot) that give the wrist that velocity are the weighted least-norm solution of
    J_wb u = x_dot,   J_wb = [(cos theta_B, sin theta_B, 0), e_z x (r_A - r_B) | J(theta_B, q)]  (3 x 5),
    u = W^-1 J_wb^T (J_wb W^-1 J_wb^T + lambda^2 I)^-1 x_dot,
with W = diag(1 / limit^2): each actuator's rate counts as a share of its limit, so neither the base nor
the arm is preferred. Nothing keeps the wrist in the dextrous workspace, and no base path is planned: the
base moves only as much as the least-norm split gives it. The base command is then limited to the base's
speed and acceleration, and the arm's rates come from the IK strategy for that base command (eq. 4). The
wrist joints follow the same wrist law as the paper's pipeline (`mmsim.control.wrist_law`): they hold their
start angles, or with a tool task the tool frame follows its orientation.
"""

from __future__ import annotations

import math

import numpy as np

from mmsim.control.api import Command, Controller, ControllerSetup, Observation, Tick
from mmsim.control.coordinated import limit_base
from mmsim.control.paper import PaperReferenceLaw
from mmsim.control.wrist_law import wrist_law_for
from mmsim.model import kinematics as kin

DAMPING_M_S = 1e-3  # lambda of the damped least-norm solution [m/s per unit rate]: keeps it finite near a singularity


class ResolvedRateController(Controller):
    """Whole-body resolved-rate control of the wrist toward a reference on the path, no coordination."""

    telemetry_fields = ("s_A", "s_A_dot", "x_Ad", "y_Ad", "z_Ad", "x_A", "y_A", "z_A", "rho_A", "v_B", "omega_B",
                        "qd1", "qd2", "qd3", "qd4", "qd5", "qd6", "singular")

    def __init__(self, setup: ControllerSetup):
        super().__init__(setup)
        sc, lim = setup.scenario, setup.limits
        self.path, self.gains, self.dt, self.geometry = sc.path, sc.gains, setup.ctrl_dt, setup.geometry
        self.speed_law = PaperReferenceLaw(sc.gains)  # eq. (9), here with S_AB = 1
        self.inv_weight = np.array([lim.v_max**2, lim.omega_max**2, *(v * v for v in lim.q_dot_max[:3])])  # W^-1
        self._pe = np.zeros((3, 3))
        self.wrist_law = wrist_law_for(setup)  # j4..j6: the hold, or the tool task's orientation
        self.telemetry_fields = type(self).telemetry_fields + self.wrist_law.telemetry_fields

    def reset(self, observation: Observation) -> None:
        self.s_A = self.setup.scenario.start.s_A
        self.v_B = self.omega_B = 0.0
        self.wrist_law.reset(observation)

    def step(self, observation: Observation) -> Tick:
        g, lim, dt = self.gains, self.setup.limits, self.dt
        x_B, y_B, theta_B = observation.base_pose
        q = observation.arm_q
        r_A = np.array(kin.wrist_world_xyz(self.geometry, x_B, y_B, theta_B, q[0], q[1], q[2]))
        pe = self._pe
        self.path.eval_into(self.s_A, pe)
        r_Ad, d_r = pe[0].copy(), pe[1].copy()
        rho_A = math.hypot(r_Ad[0] - r_A[0], r_Ad[1] - r_A[1])
        s_A_dot = 0.0
        if self.s_A < self.path.s_end:
            s_A_dot = self.speed_law.eq9(1.0, rho_A, math.hypot(d_r[0], d_r[1]))
        x_dot = d_r * s_A_dot + g.k_A * (r_Ad - r_A)  # (3,) desired wrist velocity, world [m/s]

        u = least_norm_rates(whole_body_jacobian(self.geometry, observation.base_pose, q), self.inv_weight, x_dot)

        v_B, omega_B, _ = limit_base(lim, dt, self.v_B, self.omega_B, float(u[0]), float(u[1]))
        self.v_B, self.omega_B = v_B, omega_B
        ik, x = self.setup.ik, tuple(x_dot.tolist())
        omega_T = self.wrist_law.target(observation, tuple(r_A.tolist()), self.s_A, s_A_dot, tuple(r_Ad.tolist()),
                                        tuple(d_r.tolist()))
        sol = ik.solve(observation, x, v_B, omega_B) if omega_T is None else ik.solve_pose(observation, x, omega_T,
                                                                                            v_B, omega_B)
        q_wrist, wrist_telemetry = self.wrist_law.rates(observation, sol.q_dot, sol.q_dot[:3], omega_B)
        q_dot = (*sol.q_dot[:3], *q_wrist)
        self.s_A = min(self.path.s_end, self.s_A + s_A_dot * dt)
        telemetry = (self.s_A, s_A_dot, *r_Ad.tolist(), *r_A.tolist(), rho_A, v_B, omega_B, *q_dot,
                     float(sol.singular)) + wrist_telemetry
        return Tick(Command(v_B, omega_B, q_dot), telemetry)


def whole_body_jacobian(geometry, base_pose, q) -> np.ndarray:
    """(3, 5) d r_A / d(v_B, omega_B, q1, q2, q3): the wrist's world velocity per unit of each rate."""
    x_B, y_B, theta_B = base_pose
    x_A, y_A, _ = kin.wrist_world_xyz(geometry, x_B, y_B, theta_B, q[0], q[1], q[2])
    J = np.zeros((3, 5))
    J[:2, 0] = math.cos(theta_B), math.sin(theta_B)  # eq. (3): the base moves along its heading
    J[:2, 1] = -(y_A - y_B), x_A - x_B  # yaw: e_z x (r_A - r_B)
    J[:, 2:] = kin.world_jacobian(geometry, theta_B, np.asarray(q, dtype=float))
    return J


def least_norm_rates(J: np.ndarray, inv_weight: np.ndarray, x_dot: np.ndarray,
                     damping: float = DAMPING_M_S) -> np.ndarray:
    """u = W^-1 J^T (J W^-1 J^T + damping^2 I)^-1 x_dot: the rates of least weighted norm u^T W u that give
    the velocity x_dot (exactly as damping -> 0). inv_weight: the diagonal of W^-1, (5,)."""
    JW = J * inv_weight
    return inv_weight * (J.T @ np.linalg.solve(JW @ J.T + damping * damping * np.eye(J.shape[0]), x_dot))
