"""The paper's coordinated controller (Egerstedt & Hu 2000), with NOTES section 3's corrections.

Per control tick, from what the robot measures (base pose estimate, arm joint angles) only:

1. Virtual vehicles: the gripper reference s_A on the given path (Algorithm 3.2, eq. 9) and the base
   reference r_Bd on a path planned online toward the gripper reference (Sec. 5.1, eq. 13), their speeds
   shaped by the coordination terms S_AB and S_BA (Sec. 3.3, `mmsim.coordination`).
2. Base law (Algorithm 3.1, eq. 8, corrected): v_B = gamma rho_B cos(dtheta_B),
   omega_B = k_B dtheta_B + theta_Bd_dot, then limited to the base's speed and acceleration.
3. Arm law (eq. 9): r_A_dot = k_A (r_Ad - r_A) for the wrist centre, turned into joint velocities by the
   analytic inverse Jacobian, q_dot = J^-1 (r_A_dot - F(v_B, omega_B)) (eq. 4). The wrist joints hold
   their initial angles.

The result is the nine actuator commands (base_x, base_y, base_yaw velocities from the unicycle map,
eq. 3, then j1..j6). The controller keeps no reference to the simulator.

End of the path: once s_A reaches s_end both virtual vehicles stop (the paper assumes s_f = infinity).
"""

from __future__ import annotations

import math

import numpy as np

from mmsim import coordination as coord
from mmsim import kinematics as kin
from mmsim.errors import SingularJacobianError
from mmsim.kinematics import ArmGeometry
from mmsim.paths import Path
from mmsim.scenario import Gains, Start

# theta_Bd_dot = (dx dy_dot - dy dx_dot) / (rho_B^2 + eps^2): the eps guards rho_B -> 0 [m].
THETA_BD_RATE_EPS_M = 0.01
# Below this base tracking error theta_Bd = atan2(dy, dx) is undefined and is held [m].
THETA_BD_HOLD_M = 1e-6
# Proportional hold of the wrist joints on their initial angles [1/s].
WRIST_HOLD_GAIN = 5.0

# Telemetry: one float each, written every tick into Controller.telemetry (fixed order).
TELEMETRY_FIELDS = (
    "s_A", "s_B", "s_A_dot", "s_B_dot",
    "x_Ad", "y_Ad", "z_Ad", "x_Bd", "y_Bd",
    "x_A", "y_A", "z_A",
    "rho_A", "rho_B", "rho_r", "R_min", "R_max",
    "S_BA", "S_AB", "rho_r_dot_base", "rho_r_dot_arm",
    "theta_Bd", "dtheta_B", "v_B", "omega_B",
    "qd1", "qd2", "qd3", "qd4", "qd5", "qd6",
    "det_J", "singular", "base_limited",
    "guard_radial_mps", "guard_active", "governor_active",
)
T = {name: i for i, name in enumerate(TELEMETRY_FIELDS)}
_N_CORE = T["base_limited"] + 1  # the fields every controller writes; the rest are the guard's


class BaseLimits:
    """The base's speed and acceleration limits (model README): v [m/s], omega [rad/s], per second."""

    def __init__(self, v_max: float, omega_max: float, accel_max: float = 1.0, alpha_max: float = 3.0):
        self.v_max, self.omega_max = v_max, omega_max
        self.accel_max, self.alpha_max = accel_max, alpha_max


class PaperController:
    """The printed algorithm with NOTES section 3's corrections (`--controller paper`)."""

    name = "paper"

    def __init__(
        self,
        geometry: ArmGeometry,
        path: Path,
        gains: Gains,
        base_limits: BaseLimits,
        ctrl_dt: float,
    ):
        self.geometry, self.path, self.gains, self.limits, self.dt = geometry, path, gains, base_limits, ctrl_dt
        self.c_A, self.c_B = gains.c_A_value, gains.c_B_value
        self.telemetry = np.zeros(len(TELEMETRY_FIELDS))
        self._path_eval = np.zeros((3, 3))  # rows: r_Ad, r_Ad', r_Ad''
        self._r_A_dot = np.zeros(3)
        self._q_dot = np.zeros(3)
        self.singular_ticks = 0
        self.mink = None
        self.ik_mode = "analytic"
        self._q_dot_mink = np.zeros(3)
        self.ik_difference = np.full(3, np.nan)  # mink minus analytic q_dot(1:3) this tick [rad/s] ("both")

    def use_mink(self, solver, mode: str) -> None:
        """Solve eq. (4) with mink as well: mode "mink" controls with its answer, "both" only compares.

        solver: an `mmsim.mink_ik.MinkArmIK` (its own kinematic copy of the model, not the simulation).
        """
        if mode not in ("mink", "both"):
            raise ValueError(f"mode must be 'mink' or 'both', got {mode!r}")
        self.mink, self.ik_mode = solver, mode

    @property
    def r_A_dot(self) -> np.ndarray:
        """The wrist centre's commanded world velocity of the last tick, after any filter [m/s]. (3,)"""
        return self._r_A_dot

    def reset(self, start: Start, base_pose: np.ndarray, arm_q: np.ndarray) -> None:
        """Put the virtual vehicles at their start: s_A and the base reference (default: the base)."""
        self.s_A, self.s_B = start.s_A, 0.0
        ref = start.base_reference if start.base_reference is not None else (base_pose[0], base_pose[1])
        self.x_Bd, self.y_Bd = float(ref[0]), float(ref[1])
        self.theta_AB = float(base_pose[2])  # heading of the base path, eq. (13)
        self.theta_Bd = float(base_pose[2])
        self.v_B = self.omega_B = 0.0  # the commands of the previous tick, for the acceleration limits
        self.wrist_hold = [float(v) for v in arm_q[3:6]]
        self.singular_ticks = 0
        self.telemetry[:] = 0.0

    @property
    def completed_path(self) -> bool:
        return self.s_A >= self.path.s_end

    # ------------------------------------------------------------------------------------------
    def step(self, base_pose: np.ndarray, arm_q: np.ndarray, ctrl_out: np.ndarray) -> None:
        """One control tick: measured base pose (x, y, theta) and arm angles in, 9 actuator commands out."""
        gains = self.gains
        tm = self.telemetry
        geom = self.geometry
        x_B, y_B, theta_B = float(base_pose[0]), float(base_pose[1]), float(base_pose[2])

        # Measured wrist centre, world frame, from the joint angles and the base pose estimate.
        q = arm_q.tolist()  # Python floats: the scalar math below is several times faster on them
        q1, q2, q3 = q[0], q[1], q[2]
        x_A, y_A, z_A = kin.wrist_world_xyz(geom, x_B, y_B, theta_B, q1, q2, q3)
        cb, sb = math.cos(theta_B), math.sin(theta_B)

        # Gripper reference and its path derivative.
        pe = self._path_eval
        self.path.eval_into(self.s_A, pe)
        (x_Ad, y_Ad, z_Ad), (dpA, dqA, _), _ = pe.tolist()  # as Python floats
        speed_A = math.hypot(dpA, dqA)
        rho_A = math.hypot(x_Ad - x_A, y_Ad - y_A)
        rho_B = math.hypot(self.x_Bd - x_B, self.y_Bd - y_B)

        # Coordination (Sec. 3.3) and the online base path (Sec. 5.1, eq. 13).
        dx_r, dy_r = self.x_Bd - x_Ad, self.y_Bd - y_Ad
        rho_r = math.hypot(dx_r, dy_r)
        if rho_r > 1e-9:
            self.theta_AB = math.atan2(-dy_r, -dx_r)
        Delta_r = math.atan2(dy_r, dx_r) if rho_r > 1e-9 else self.theta_AB + math.pi
        dpB, dqB = gains.v_B0 * math.cos(self.theta_AB), gains.v_B0 * math.sin(self.theta_AB)  # eq. (13)
        theta_Br = self.theta_AB
        theta_Ar = math.atan2(dqA, dpA)  # corrected: atan2(q', p')
        cos_base, cos_arm = math.cos(Delta_r - theta_Br), math.cos(Delta_r - theta_Ar)
        S_BA = coord.S_BA(cos_base, rho_r, gains.R_max, gains.mu_B, gains.coordination_width)
        S_AB = coord.S_AB(cos_arm, rho_r, gains.R_min, gains.mu_A)

        s_A_dot = self._gripper_reference_rate(S_AB, rho_A, speed_A, x_B, y_B, pe)
        v_A_along = (dpA * dpB + dqA * dqB) / gains.v_B0 * s_A_dot  # along the base path's heading
        s_B_dot = self._base_reference_rate(S_BA, rho_B, rho_r, v_A_along)
        if self.completed_path:
            s_A_dot = s_B_dot = 0.0
        x_Bd_dot, y_Bd_dot = dpB * s_B_dot, dqB * s_B_dot

        # Base law (Algorithm 3.1, eq. 8, corrected).
        v_B, omega_B, dtheta_B = self._base_law(
            self.x_Bd - x_B, self.y_Bd - y_B, rho_B, theta_B, x_Bd_dot, y_Bd_dot, x_Ad - x_B, y_Ad - y_B
        )
        v_B, omega_B, limited = self._limit_base(v_B, omega_B)

        # Arm law (eq. 9) and joint velocities (eq. 4).
        r_dot = self._r_A_dot
        r_dot[0] = gains.k_A * (x_Ad - x_A)
        r_dot[1] = gains.k_A * (y_Ad - y_A)
        r_dot[2] = gains.k_A * (z_Ad - z_A)
        self._filter_arm_command(r_dot, x_B, y_B, x_A, y_A, z_A, v_B, omega_B, theta_B, q)
        singular = 0.0
        try:
            kin.arm_joint_velocities(geom, theta_B, q, r_dot, v_B, omega_B, self._q_dot)
        except SingularJacobianError:
            self._q_dot[:] = 0.0  # never invert a (near) singular Jacobian: stop the arm, count it
            self.singular_ticks += 1
            singular = 1.0
        if self.mink is not None:  # the same eq. (4) solved by mink, before any limiting
            self.mink.solve(base_pose, arm_q, r_dot, v_B, omega_B, self.dt, self._q_dot_mink)
            if self.ik_mode == "mink":
                self._q_dot[:] = self._q_dot_mink
            else:
                np.subtract(self._q_dot_mink, self._q_dot, out=self.ik_difference)
        self._limit_arm(q)

        # Actuator commands: unicycle map (eq. 3), arm, wrist hold.
        ctrl_out[0] = v_B * cb
        ctrl_out[1] = v_B * sb
        ctrl_out[2] = omega_B
        ctrl_out[3:6] = self._q_dot
        for i in range(3):
            ctrl_out[6 + i] = WRIST_HOLD_GAIN * (self.wrist_hold[i] - q[3 + i])

        # Telemetry, then advance the virtual vehicles (forward Euler over one control period).
        rB, rA = coord.rho_r_rate_terms(gains.v_B0, cos_base, s_B_dot, speed_A, cos_arm, s_A_dot)
        qd = self._q_dot
        tm[:_N_CORE] = (
            self.s_A, self.s_B, s_A_dot, s_B_dot,
            x_Ad, y_Ad, z_Ad, self.x_Bd, self.y_Bd,
            x_A, y_A, z_A,
            rho_A, rho_B, rho_r, gains.R_min, gains.R_max,
            S_BA, S_AB, rB, rA,
            self.theta_Bd, dtheta_B, v_B, omega_B,
            qd[0], qd[1], qd[2], ctrl_out[6], ctrl_out[7], ctrl_out[8],
            kin.jacobian_determinant(geom, q), singular, limited,
        )  # the first _N_CORE fields of TELEMETRY_FIELDS, in order

        self.s_A = min(self.path.s_end, max(0.0, self.s_A + s_A_dot * self.dt))
        self.s_B += s_B_dot * self.dt
        self.x_Bd += x_Bd_dot * self.dt
        self.y_Bd += y_Bd_dot * self.dt
        self.v_B, self.omega_B = v_B, omega_B

    # ------------------------------------------------------------------------------------------
    # The three places the guarded controller changes (`mmsim.guarded`).
    def _gripper_reference_rate(
        self, S_AB: float, rho_A: float, speed_A: float, x_B: float, y_B: float, path_eval: np.ndarray
    ) -> float:
        """Eq. (9): s_A_dot = S_AB c_A exp(-alpha_A rho_A) v_A0 / sqrt(p_A'^2 + q_A'^2)."""
        g = self.gains
        return S_AB * self.c_A * math.exp(-g.alpha_A * rho_A) * g.v_A0 / speed_A

    def _base_reference_rate(self, S_BA: float, rho_B: float, rho_r: float, v_A_along: float) -> float:
        """Eq. (7) with eq. (13): |r_B'| = v_B0, so s_B_dot = S_BA c_B exp(-alpha_B rho_B).

        v_A_along: the gripper reference's velocity along the base path's heading [m/s] (unused here).
        """
        return S_BA * self.c_B * math.exp(-self.gains.alpha_B * rho_B)

    def _base_law(
        self, dx: float, dy: float, rho_B: float, theta_B: float, x_Bd_dot: float, y_Bd_dot: float,
        gripper_dx: float = 0.0, gripper_dy: float = 0.0,
    ) -> tuple[float, float, float]:
        """Algorithm 3.1 (eq. 8, corrected): (v_B, omega_B, dtheta_B) from the error to the base reference.

        (dx, dy): base reference minus base [m]; (gripper_dx, gripper_dy): gripper reference minus base [m],
        which the printed law does not use.

        v_B = gamma rho_B cos(dtheta_B), omega_B = k_B dtheta_B + theta_Bd_dot, with
        theta_Bd_dot = (dx dy_dot - dy dx_dot) / rho_B^2 (guarded by eps^2) and dtheta_B wrapped to (-pi, pi].
        """
        g = self.gains
        dtheta_B = self._heading_error(dx, dy, rho_B, theta_B)
        v_B = g.gamma * rho_B * math.cos(dtheta_B)
        return v_B, g.k_B * dtheta_B + self._theta_Bd_rate(dx, dy, rho_B, theta_B, v_B, x_Bd_dot, y_Bd_dot), dtheta_B

    def _heading_error(self, dx: float, dy: float, rho_B: float, theta_B: float) -> float:
        """theta_Bd - theta_B wrapped to (-pi, pi] [rad]; theta_Bd is held while rho_B ~ 0 (undefined)."""
        if rho_B > THETA_BD_HOLD_M:
            self.theta_Bd = math.atan2(dy, dx)
        return math.remainder(self.theta_Bd - theta_B, 2.0 * math.pi)

    @staticmethod
    def _theta_Bd_rate(
        dx: float, dy: float, rho_B: float, theta_B: float, v_B: float, x_Bd_dot: float, y_Bd_dot: float
    ) -> float:
        """theta_Bd_dot = (dx dy_dot - dy dx_dot) / (rho_B^2 + eps^2) [rad/s] (NOTES section 3)."""
        dx_dot = x_Bd_dot - v_B * math.cos(theta_B)
        dy_dot = y_Bd_dot - v_B * math.sin(theta_B)
        return (dx * dy_dot - dy * dx_dot) / (rho_B * rho_B + THETA_BD_RATE_EPS_M**2)

    @property
    def gripper_reference(self) -> np.ndarray:
        """The gripper reference point of the last tick, world frame [m]. (3,) view."""
        return self._path_eval[0]

    def _filter_arm_command(
        self, r_dot: np.ndarray, x_B: float, y_B: float, x_A: float, y_A: float, z_A: float,
        v_B: float, omega_B: float, theta_B: float, arm_q: np.ndarray,
    ) -> None:
        """The paper applies r_A_dot as it is."""

    def _limit_arm(self, arm_q: np.ndarray) -> None:
        """The paper models no joint limits or speed limits (the runner clips to the actuators' range)."""

    # ------------------------------------------------------------------------------------------
    def _limit_base(self, v: float, omega: float) -> tuple[float, float, float]:
        """Clip (v_B, omega_B) to the base's speed limits and ramp them at its acceleration limits."""
        lim, dt = self.limits, self.dt
        v_c = max(-lim.v_max, min(lim.v_max, v))
        w_c = max(-lim.omega_max, min(lim.omega_max, omega))
        dv = lim.accel_max * dt
        dw = lim.alpha_max * dt
        v_c = max(self.v_B - dv, min(self.v_B + dv, v_c))
        w_c = max(self.omega_B - dw, min(self.omega_B + dw, w_c))
        return v_c, w_c, float(v_c != v or w_c != omega)
