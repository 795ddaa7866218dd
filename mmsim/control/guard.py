"""The guard: the parts that keep the wrist in the dextrous workspace whatever the paper's law asks
(docs/paper.md, section 6). Each is a stage of the pipeline in `mmsim.control.coordinated`.

- `WorkspaceBounds`: the bounds the guard keeps, inside the checked ones by its margin:
  Pmax' = P_max - margin, Pmin' = P_min + margin, r_c = d3 + shoulder_margin + margin (the shoulder
  singularity, rho = 0, is the cylinder of radius d3 around axis 1).
- `SafetyGovernor` (a `ReferenceGovernor`): the gripper reference moves only as far as the shell around
  the actual shoulder allows. With e_d = r_Ad - s and g = e_d . r_A', s_A_dot <= kappa h_out(e_d) / (2 g)
  for g > 0, and the mirror bounds for the inner shell and the cylinder. The shoulder's own motion is left
  out (taken as zero), so it needs no base velocity estimate, which odometry noise and a held base would
  corrupt: the reference waits for the base. (It bounds the reference; the filter guarantees the wrist.)
- `CartesianSafetyFilter` (a `TaskStage`): control barrier functions on the wrist's command u = r_A_dot.
  With e = r_A - s the wrist relative to the measured shoulder and n = e / |e|,
      h_out = Pmax'^2 - |e|^2,  h_in = |e|^2 - Pmin'^2,  h_cyl = e_x^2 + e_y^2 - r_c^2.
  The relative velocity the joints produce is w = u - F(v_B, omega_B) (eq. 4) and n . F = n . s_dot (the
  yaw term is tangential), so the distance's rate is n . (u - s_dot) whatever the base really does, and
  h_dot >= -kappa h gives
      n . u   in [n . s_dot - kappa h_in / (2|e|),  n . s_dot + kappa h_out / (2|e|)]
      n_h . u >= n_h . s_dot - kappa h_cyl / (2|e_h|)            (n_h: horizontal unit of e).
  u is the closest point to the law's u that meets them (a QP with two normals, solved exactly).
- `UniformJointLimiter` (a `JointStage`): q_dot scaled down by one factor until every joint is within
  its speed limit and, within `joint_limit_margin` of its stop (JOINT_STOP_RAD short of the limit),
  moves toward it no faster than its speed limit times the share of the margin left. Scaling keeps every
  barrier condition (each interval contains 0 while the state is safe).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from mmsim.control.coordinated import Coordination, JointStage, ReferenceGovernor, TaskStage
from mmsim.model import workspace as wsp
from mmsim.model.spec import ArmGeometry, RobotLimits
from mmsim.scenario.types import Guard, Workspace

JOINT_STOP_RAD = 0.02  # the arm comes to rest this far short of each joint limit [rad]


class WorkspaceBounds(NamedTuple):
    """The guard's bounds [m]: the checked workspace shrunk by the guard's margin."""

    P_out: float  # P_max - margin
    P_in: float  # P_min + margin
    r_cyl: float  # d3 + shoulder_margin + margin
    z_shoulder: float  # the shoulder's height above the floor

    @classmethod
    def of(cls, geometry: ArmGeometry, workspace: Workspace, guard: Guard) -> "WorkspaceBounds":
        return cls(workspace.P_max - guard.margin, workspace.P_min + guard.margin,
                   wsp.shoulder_singularity_radius(geometry, workspace.shoulder_margin + guard.margin),
                   geometry.shoulder_height_m)


class SafetyGovernor(ReferenceGovernor):
    """The gripper reference stays inside the guard's shell around the actual (still) shoulder."""

    telemetry_fields = ("governor_active",)

    def __init__(self, bounds: WorkspaceBounds, kappa: float):
        self.bounds, self.kappa = bounds, kappa

    def bound(self, c: Coordination) -> float:
        """Largest s_A_dot that keeps the reference inside the shell around the shoulder (taken still)."""
        b, kappa = self.bounds, self.kappa
        ex, ey, ez = c.x_Ad - c.x_B, c.y_Ad - c.y_B, c.z_Ad - b.z_shoulder
        dx, dy, dz = c.dp_A, c.dq_A, c.dh_A
        e2 = ex * ex + ey * ey + ez * ez
        eh2 = ex * ex + ey * ey
        g = ex * dx + ey * dy + ez * dz  # d|e_d|^2/ds / 2
        gh = ex * dx + ey * dy
        bound = math.inf
        if g > 0.0:
            bound = min(bound, kappa * max(0.0, b.P_out * b.P_out - e2) / (2.0 * g))
        elif g < 0.0:
            bound = min(bound, kappa * max(0.0, e2 - b.P_in * b.P_in) / (-2.0 * g))
        if gh < 0.0:
            bound = min(bound, kappa * max(0.0, eh2 - b.r_cyl * b.r_cyl) / (-2.0 * gh))
        return bound

    def limit(self, c: Coordination, s_A_dot: float) -> tuple[float, tuple[float, ...]]:
        bound = self.bound(c)
        return min(s_A_dot, max(0.0, bound)), (float(bound < s_A_dot),)


class CartesianSafetyFilter(TaskStage):
    """The barrier conditions of the module docstring on the wrist's command, solved as an exact QP."""

    telemetry_fields = ("guard_radial_mps", "guard_active")

    def __init__(self, bounds: WorkspaceBounds, kappa: float):
        self.bounds, self.kappa = bounds, kappa

    def apply(self, c: Coordination, r_A_dot, v_B: float, omega_B: float):
        b, kappa = self.bounds, self.kappa
        sx, sy = v_B * math.cos(c.theta_B), v_B * math.sin(c.theta_B)  # commanded shoulder velocity
        ex, ey, ez = c.x_A - c.x_B, c.y_A - c.y_B, c.z_A - b.z_shoulder
        e_norm = math.sqrt(ex * ex + ey * ey + ez * ez)
        eh = math.hypot(ex, ey)
        ux, uy, uz = r_A_dot
        # Constraint 1 (shell): lo <= n . u <= hi.
        nx, ny, nz = ex / e_norm, ey / e_norm, ez / e_norm
        n_s = nx * sx + ny * sy
        hi = n_s + kappa * (b.P_out * b.P_out - e_norm * e_norm) / (2.0 * e_norm)
        lo = n_s - kappa * (e_norm * e_norm - b.P_in * b.P_in) / (2.0 * e_norm)
        if lo > hi:  # outside both margins at once cannot happen; guard against round-off
            lo = hi = 0.5 * (lo + hi)
        # Constraint 2 (cylinder): m . u >= c, m the horizontal unit of e.
        mx, my = ex / eh, ey / eh
        cyl = mx * sx + my * sy - kappa * (eh * eh - b.r_cyl * b.r_cyl) / (2.0 * eh)
        ux2, uy2, uz2 = project_shell_cylinder(ux, uy, uz, nx, ny, nz, lo, hi, mx, my, cyl)
        dx, dy, dz = ux2 - ux, uy2 - uy, uz2 - uz
        return (ux2, uy2, uz2), (dx * nx + dy * ny + dz * nz, float(dx * dx + dy * dy + dz * dz > 1e-18))


def project_shell_cylinder(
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


class UniformJointLimiter(JointStage):
    """Scales q_dot(1:3) uniformly into the speed limits and the slow-down near the joint stops."""

    def __init__(self, geometry: ArmGeometry, limits: RobotLimits, joint_limit_margin: float):
        self.margin = joint_limit_margin
        self.q_dot_max = tuple(limits.q_dot_max[:3])  # joint speed limits [rad/s]
        self.q_lo = tuple(q + JOINT_STOP_RAD for q in geometry.q_min[:3])
        self.q_hi = tuple(q - JOINT_STOP_RAD for q in geometry.q_max[:3])

    def apply(self, c, observation, q_dot, v_B, omega_B):
        margin, q = self.margin, observation.arm_q
        scale = 1.0
        for i in range(3):
            v = q_dot[i]
            if v == 0.0:
                continue
            room = (self.q_hi[i] - q[i]) if v > 0.0 else (q[i] - self.q_lo[i])
            allowed = self.q_dot_max[i]
            if room < margin:  # toward the limit: the allowed speed falls linearly to 0 at the stop
                allowed = allowed * max(0.0, room) / margin if margin > 0.0 else 0.0
            if abs(v) * scale > allowed:
                scale = allowed / abs(v)
        if scale < 1.0:
            q_dot = (q_dot[0] * scale, q_dot[1] * scale, q_dot[2] * scale)
        return q_dot, ()
