"""The guarded controller (`--controller guarded`, the default): the paper's pipeline with the parts that
keep the wrist in the dextrous workspace at every physics step and keep it moving (docs/paper.md,
section 6).

Its parts, against the paper's:
- reference law (`SeparationReferenceLaw`): S_AB is kept but never below 0, so the gripper reference waits
  rather than running backwards along its path (the printed livelock); the base reference regulates the
  separation in both directions, s_B_dot = phi c_B exp(-alpha_B rho_B) in place of S_BA, with
  phi = clip(v_A / v_B0 + (rho_r - R_d) / w, -phi_max, phi_max) and v_A the gripper reference's velocity
  along the base path's heading: the separation converges to R_d at the rate v_B0 / w whether the gripper
  reference moves or waits, and the base reference backs off when the gripper path comes back toward it;
- governor (`mmsim.control.guard.SafetyGovernor`): the gripper reference waits for the actual base;
- base law (`ReversingBaseLaw`): when the base reference lies on the far side from the gripper reference
  (the cosine between the two directions below -0.3, back above 0.3) the base drives backwards instead of
  turning its back on the path, so the arm keeps facing it (joint 1 cannot reach behind the base); its
  heading loop fades out as rho_B -> 0, where the direction to the reference is meaningless;
- the final stage (`mmsim.control.safety_filter`): the workspace and the joint limits kept by the joint-rate
  command itself, whatever the IK strategy produced.
"""

from __future__ import annotations

import math

from mmsim.control.api import ControllerSetup
from mmsim.control.coordinated import CoordinatedController, Coordination
from mmsim.control.guard import SafetyGovernor, WorkspaceBounds
from mmsim.control.paper import HEADING_FADE_M, THETA_BD_HOLD_M, PaperBaseLaw, PaperReferenceLaw
from mmsim.control.safety_filter import WorkspaceSafetyFilter
from mmsim.scenario.types import Gains, Guard

# Reverse when cos(way to the base reference, way to the gripper reference) < -0.3, forward above 0.3.
REVERSE_HYSTERESIS = 0.3


class SeparationReferenceLaw(PaperReferenceLaw):
    """Eq. (9) with S_AB >= 0; the base reference regulates the separation to R_d (see the module docstring)."""

    def __init__(self, gains: Gains, guard: Guard):
        super().__init__(gains)
        self.guard = guard
        self.R_d = guard.separation(gains)

    def separation_phi(self, rho_r: float, v_A_along: float) -> float:
        """phi = clip(v_A / v_B0 + (rho_r - R_d) / w, -phi_max, phi_max); v_A_along [m/s], rho_r [m]."""
        gd = self.guard
        phi = v_A_along / self.gains.v_B0 + (rho_r - self.R_d) / gd.phi_width
        phi = phi if phi < gd.phi_max else gd.phi_max
        return phi if phi > -gd.phi_max else -gd.phi_max  # max(-phi_max, min(phi_max, phi)), the same float

    def gripper_rate(self, c: Coordination) -> float:
        return self.eq9(max(0.0, c.S_AB), c.rho_A, c.speed_A)

    def base_rate(self, c: Coordination, s_A_dot: float) -> float:
        v_A_along = (c.dp_A * c.dp_B + c.dq_A * c.dq_B) / self.gains.v_B0 * s_A_dot  # along the base path
        return self.eq7(self.separation_phi(c.rho_r, v_A_along), c.rho_B)

    def base_rate_at_end(self, c: Coordination) -> float:
        """The gripper reference waits at the path's end; the base reference still closes (or opens) the
        separation to R_d, so a base that is still far away brings the wrist to the end."""
        return self.eq7(self.separation_phi(c.rho_r, 0.0), c.rho_B)


class ReversingBaseLaw(PaperBaseLaw):
    """Algorithm 3.1 that drives backwards toward a reference behind it, with a fading heading loop."""

    def reset(self, theta_B: float) -> None:
        super().reset(theta_B)
        self.reversing = False

    def command(self, c: Coordination, x_Bd_dot: float, y_Bd_dot: float) -> tuple[float, float, float, float]:
        g = self.gains
        dx, dy, rho_B = c.x_Bd - c.x_B, c.y_Bd - c.y_B, c.rho_B
        gripper_dx, gripper_dy = c.x_Ad - c.x_B, c.y_Ad - c.y_B
        dtheta = self.heading_error(dx, dy, rho_B, c.theta_B)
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
        fade = rho2 / (rho2 + HEADING_FADE_M**2)  # at all times, not only once the reference stands still
        theta_Bd_dot = self.theta_Bd_rate(dx, dy, rho_B, c.theta_B, v_B, x_Bd_dot, y_Bd_dot)
        return v_B, fade * (g.k_B * dtheta_B + theta_Bd_dot), self.theta_Bd, dtheta_B


class GuardedController(CoordinatedController):
    """`--controller guarded`: the paper's pipeline with the guard's parts (see the module docstring)."""

    def __init__(self, setup: ControllerSetup):
        sc = setup.scenario
        self.bounds = WorkspaceBounds.of(setup.geometry, sc.workspace, sc.guard)
        kappa = sc.guard.kappa
        super().__init__(
            setup,
            reference_law=SeparationReferenceLaw(sc.gains, sc.guard),
            base_law=ReversingBaseLaw(sc.gains),
            governor=SafetyGovernor(self.bounds, kappa),
            joint_stages=(WorkspaceSafetyFilter(setup.geometry, setup.limits, self.bounds, kappa,
                                                sc.guard.joint_limit_margin),),
        )
