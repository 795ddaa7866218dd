"""The guarded controller (`--controller guarded`, the default): the paper's controller plus what it
takes to keep the wrist in the dextrous workspace at every physics step (NOTES section 4).

1. Safety filter on the arm's Cartesian command u = r_A_dot (control barrier functions). With
   e = r_A - s the wrist relative to the measured shoulder and n = e / |e|,
       h_out = Pmax'^2 - |e|^2,  h_in = |e|^2 - Pmin'^2,  h_cyl = e_x^2 + e_y^2 - r_c^2,
   Pmax' = P_max - margin, Pmin' = P_min + margin, r_c = d3 + shoulder_margin + margin (the shoulder
   singularity, rho = 0, is the cylinder of radius d3 around axis 1). The relative velocity the joints
   produce is w = u - F(v_B, omega_B) (eq. 4) and n . F = n . s_dot (the yaw term is tangential), so the
   distance's rate is n . (u - s_dot) whatever the base really does. h_dot >= -kappa h gives
       n . u   in [n . s_dot - kappa h_in / (2|e|),  n . s_dot + kappa h_out / (2|e|)]
       n_h . u >= n_h . s_dot - kappa h_cyl / (2|e_h|)            (n_h: horizontal unit of e)
   u is the closest point to the paper's u that meets them (a QP with two normals, solved exactly).
   Sampled at ctrl_dt this gives h_{k+1} >= (1 - kappa dt) h_k - |w|^2 dt^2; the margin absorbs the
   second-order term and the servos' lag (milliseconds), and kappa dt < 1 is required.
2. Joint speeds and limits: q_dot is scaled down uniformly until every joint is within its speed limit
   and, within `joint_limit_margin` of its stop (0.02 rad short of the limit), moves toward it no faster
   than its speed limit times the share of the margin left, so it slows to rest at the stop.
   Scaling w by a factor in [0, 1] keeps every barrier condition above (each interval contains 0 while
   the state is safe), so the filter still holds after the arm slows.
3. Reference governor: the gripper reference s_A moves only as far as the shell around the actual
   shoulder allows: with e_d = r_Ad - s and g = e_d . r_A', s_A_dot <= kappa h_out(e_d) / (2 g) for
   g > 0, and the mirror bounds for the inner shell and the cylinder. The shoulder's own motion is left
   out (taken as zero), so it needs no base velocity estimate, which odometry noise and a held base
   would corrupt: the reference waits for the base as the paper's conclusion promises. (It is the
   reference that is bounded here; the filter of 1 is what guarantees the actual wrist.)
4. Separation regulated in both directions: s_B_dot = phi c_B exp(-alpha_B rho_B) in place of S_BA, with
   phi = clip(v_A / v_B0 + (rho_r - R_d) / w, -phi_max, phi_max) and v_A the gripper reference's velocity
   along the base path's heading. NOTES fix 3 plus that feed-forward: the separation converges to R_d
   at the rate v_B0 / w whether the gripper reference moves or waits, so the base reference backs off
   when the gripper path comes back toward the base. S_AB is kept but never below 0: the gripper
   reference waits rather than running backwards along its path (the printed livelock).
5. The base may drive backwards: when its reference lies on the far side from the gripper reference
   (the cosine between the two directions below -0.3, back above 0.3), it reverses instead of turning
   its back on the path, so the arm keeps facing the gripper path (joint 1 cannot reach behind the
   base); and its heading loop fades out as rho_B -> 0, where the direction to the reference is
   meaningless.
"""

from __future__ import annotations

import math

import numpy as np

from mmsim import kinematics as kin
from mmsim.controller import THETA_BD_HOLD_M, T, BaseLimits, PaperController
from mmsim.kinematics import ArmGeometry
from mmsim.paths import Path
from mmsim.scenario import Gains, Guard, Workspace

# Reverse when cos(way to the base reference, way to the gripper reference) < -0.3, forward above 0.3.
REVERSE_HYSTERESIS = 0.3
JOINT_STOP_RAD = 0.02
# The heading loop is weighted by rho_B^2 / (rho_B^2 + HEADING_FADE_M^2) [m].
HEADING_FADE_M = 0.02
_GUARD_RADIAL, _GUARD_ACTIVE, _GOVERNOR_ACTIVE = T["guard_radial_mps"], T["guard_active"], T["governor_active"]


class GuardedController(PaperController):
    name = "guarded"

    def __init__(
        self,
        geometry: ArmGeometry,
        path: Path,
        gains: Gains,
        base_limits: BaseLimits,
        ctrl_dt: float,
        *,
        workspace: Workspace,
        guard: Guard,
        ctrl_max: np.ndarray,
    ):
        super().__init__(geometry, path, gains, base_limits, ctrl_dt)
        if guard.kappa * ctrl_dt >= 1.0:
            raise ValueError(f"guard.kappa * ctrl_dt must be < 1, got {guard.kappa * ctrl_dt}")
        self.guard = guard
        self.P_out = workspace.P_max - guard.margin
        self.P_in = workspace.P_min + guard.margin
        self.r_cyl = kin.shoulder_singularity_radius(geometry, workspace.shoulder_margin + guard.margin)
        self.R_d = guard.R_d if guard.R_d is not None else 0.5 * (gains.R_min + gains.R_max)
        self.phi_feedforward = gains.v_A0 / gains.v_B0
        self.q_dot_max = tuple(float(v) for v in ctrl_max[:3])  # joint speed limits [rad/s]
        # The arm stops JOINT_STOP_RAD short of each limit and slows within joint_limit_margin of that.
        self.q_lo = tuple(q + JOINT_STOP_RAD for q in geometry.q_min[:3])
        self.q_hi = tuple(q - JOINT_STOP_RAD for q in geometry.q_max[:3])
        self.reversing = False

    def reset(self, start, base_pose, arm_q) -> None:
        super().reset(start, base_pose, arm_q)
        self.reversing = False

    # ------------------------------------------------------------------------------------------
    def _gripper_reference_rate(self, S_AB, rho_A, speed_A, x_B, y_B, pe) -> float:
        rate = super()._gripper_reference_rate(max(0.0, S_AB), rho_A, speed_A, x_B, y_B, pe)
        bound = self._governor_bound(x_B, y_B, pe)
        self.telemetry[_GOVERNOR_ACTIVE] = float(bound < rate)
        return min(rate, max(0.0, bound))

    def _governor_bound(self, x_B: float, y_B: float, pe: np.ndarray) -> float:
        """Largest s_A_dot that keeps the reference inside the shell around the shoulder (taken still)."""
        kappa = self.guard.kappa
        ex, ey, ez = pe[0, 0] - x_B, pe[0, 1] - y_B, pe[0, 2] - self.geometry.shoulder_height_m
        dx, dy, dz = pe[1, 0], pe[1, 1], pe[1, 2]
        e2 = ex * ex + ey * ey + ez * ez
        eh2 = ex * ex + ey * ey
        g = ex * dx + ey * dy + ez * dz  # d|e_d|^2/ds / 2
        gh = ex * dx + ey * dy
        bound = math.inf
        if g > 0.0:
            bound = min(bound, kappa * max(0.0, self.P_out * self.P_out - e2) / (2.0 * g))
        elif g < 0.0:
            bound = min(bound, kappa * max(0.0, e2 - self.P_in * self.P_in) / (-2.0 * g))
        if gh < 0.0:
            bound = min(bound, kappa * max(0.0, eh2 - self.r_cyl * self.r_cyl) / (-2.0 * gh))
        return bound

    def _base_reference_rate(self, S_BA: float, rho_B: float, rho_r: float, v_A_along: float) -> float:
        gd = self.guard
        phi = v_A_along / self.gains.v_B0 + (rho_r - self.R_d) / gd.phi_width
        phi = max(-gd.phi_max, min(gd.phi_max, phi))
        return phi * self.c_B * math.exp(-self.gains.alpha_B * rho_B)

    def _base_law(self, dx, dy, rho_B, theta_B, x_Bd_dot, y_Bd_dot, gripper_dx=0.0, gripper_dy=0.0):
        """The paper's base law, but the base drives backwards when its reference lies on the side away
        from the gripper reference, so that the arm keeps facing the gripper path (joint 1 cannot reach
        behind the base), and with the heading loop faded out as rho_B -> 0."""
        g = self.gains
        dtheta = self._heading_error(dx, dy, rho_B, theta_B)
        rho_g = math.hypot(gripper_dx, gripper_dy)
        if rho_g > THETA_BD_HOLD_M and rho_B > THETA_BD_HOLD_M:
            # cosine between the way to the base reference and the way to the gripper reference
            side = (dx * gripper_dx + dy * gripper_dy) / (rho_B * rho_g)
            if self.reversing and side > REVERSE_HYSTERESIS:
                self.reversing = False
            elif not self.reversing and side < -REVERSE_HYSTERESIS:
                self.reversing = True
        v_B = g.gamma * rho_B * math.cos(dtheta)  # negative when the reference is behind
        dtheta_B = math.remainder(dtheta + math.pi, 2.0 * math.pi) if self.reversing else dtheta
        rho2 = rho_B * rho_B
        fade = rho2 / (rho2 + HEADING_FADE_M**2)
        theta_Bd_dot = self._theta_Bd_rate(dx, dy, rho_B, theta_B, v_B, x_Bd_dot, y_Bd_dot)
        return v_B, fade * (g.k_B * dtheta_B + theta_Bd_dot), dtheta_B

    # ------------------------------------------------------------------------------------------
    def _filter_arm_command(self, r_dot, x_B, y_B, x_A, y_A, z_A, v_B, omega_B, theta_B, arm_q) -> None:
        kappa = self.guard.kappa
        sx, sy = v_B * math.cos(theta_B), v_B * math.sin(theta_B)  # commanded shoulder velocity
        ex, ey, ez = x_A - x_B, y_A - y_B, z_A - self.geometry.shoulder_height_m
        e_norm = math.sqrt(ex * ex + ey * ey + ez * ez)
        eh = math.hypot(ex, ey)
        ux, uy, uz = r_dot[0], r_dot[1], r_dot[2]
        # Constraint 1 (shell): lo <= n . u <= hi.
        nx, ny, nz = ex / e_norm, ey / e_norm, ez / e_norm
        n_s = nx * sx + ny * sy
        hi = n_s + kappa * (self.P_out * self.P_out - e_norm * e_norm) / (2.0 * e_norm)
        lo = n_s - kappa * (e_norm * e_norm - self.P_in * self.P_in) / (2.0 * e_norm)
        if lo > hi:  # outside both margins at once cannot happen; guard against round-off
            lo = hi = 0.5 * (lo + hi)
        # Constraint 2 (cylinder): m . u >= c, m the horizontal unit of e.
        mx, my = ex / eh, ey / eh
        c = mx * sx + my * sy - kappa * (eh * eh - self.r_cyl * self.r_cyl) / (2.0 * eh)
        ux2, uy2, uz2 = _project_shell_cylinder(ux, uy, uz, nx, ny, nz, lo, hi, mx, my, c)
        dx, dy, dz = ux2 - ux, uy2 - uy, uz2 - uz
        r_dot[0], r_dot[1], r_dot[2] = ux2, uy2, uz2
        tm = self.telemetry
        tm[_GUARD_RADIAL] = dx * nx + dy * ny + dz * nz
        tm[_GUARD_ACTIVE] = float(dx * dx + dy * dy + dz * dz > 1e-18)

    def _limit_arm(self, arm_q: np.ndarray) -> None:
        """Scale q_dot(1:3) uniformly into the speed limits and the joint-limit slow-down."""
        qd = self._q_dot
        margin = self.guard.joint_limit_margin
        scale = 1.0
        for i, v in enumerate(qd.tolist()):
            if v == 0.0:
                continue
            q = float(arm_q[i])
            room = (self.q_hi[i] - q) if v > 0.0 else (q - self.q_lo[i])
            allowed = self.q_dot_max[i]
            if room < margin:  # toward the limit: the allowed speed falls linearly to 0 at the stop
                allowed = allowed * max(0.0, room) / margin if margin > 0.0 else 0.0
            if abs(v) * scale > allowed:
                scale = allowed / abs(v)
        if scale < 1.0:
            qd *= scale


def _project_shell_cylinder(
    ux: float, uy: float, uz: float,
    nx: float, ny: float, nz: float, lo: float, hi: float,
    mx: float, my: float, c: float,
) -> tuple[float, float, float]:
    """argmin |v - u|^2 s.t. lo <= n . v <= hi and (m, 0) . v >= c, for unit n and unit horizontal m.

    At most one side of the shell constraint is active, so the active sets are: none, the shell side,
    the cylinder, or both (their intersection, a 2x2 solve).
    """
    nu = nx * ux + ny * uy + nz * uz
    mu = mx * ux + my * uy
    shell_target = lo if nu < lo else (hi if nu > hi else nu)
    if shell_target == nu and mu >= c:
        return ux, uy, uz
    # The shell alone.
    d = shell_target - nu
    vx, vy, vz = ux + d * nx, uy + d * ny, uz + d * nz
    if mx * vx + my * vy >= c - 1e-15:
        if shell_target != nu:
            return vx, vy, vz
    # The cylinder alone.
    if mu < c:
        d = c - mu
        vx, vy, vz = ux + d * mx, uy + d * my, uz
        nv = nx * vx + ny * vy + nz * vz
        if lo - 1e-15 <= nv <= hi + 1e-15:
            return vx, vy, vz
        shell_target = lo if nv < lo else hi
    # Both active: v = u + a n + b m with n . v = shell_target and m . v = c.
    nm = nx * mx + ny * my
    det = 1.0 - nm * nm
    r1, r2 = shell_target - nu, c - mu
    if det < 1e-12:  # parallel normals: the shell's side wins (the cylinder lies inside the shell)
        return ux + r1 * nx, uy + r1 * ny, uz + r1 * nz
    a = (r1 - nm * r2) / det
    b = (r2 - nm * r1) / det
    return ux + a * nx + b * mx, uy + a * ny + b * my, uz + a * nz
