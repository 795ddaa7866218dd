"""The guard's last word: the workspace kept by the final joint-rate command, whatever IK produced it.

The distances the workspace bounds are functions of the arm's joints alone (docs/paper.md, section 2), so
their barrier conditions are linear constraints on the joint rates q_dot = (q1_dot, q2_dot, q3_dot), with
no base velocity and no base pose estimate in them:

- the shell: |e|^2 = P(q3)^2 = a2^2 + a3^2 + d3^2 + d4^2 + 2 a2 (a3 c3 - d4 s3), so with
  h_out = Pmax'^2 - |e|^2, h_in = |e|^2 - Pmin'^2 and G = 2 a2 (a3 s3 + d4 c3),
      h_out_dot = G q3_dot >= -kappa h_out,    h_in_dot = -G q3_dot >= -kappa h_in;
- the shoulder cylinder: the horizontal distance^2 = rho^2 + d3^2, so with h_cyl = rho^2 + d3^2 - r_c^2,
      h_cyl_dot = 2 rho (-z q2_dot - w q3_dot) >= -kappa h_cyl     (rho, z, w of mmsim.model.kinematics);
- the joints: each rate within its speed limit, and within `joint_limit_margin` of a stop (JOINT_STOP_RAD
  short of the limit) toward it no faster than the speed limit times the share of the margin left.

The command is the one closest to the IK's q_nom in the wrist's own metric,
    min |J'(q_dot - q_nom)|^2 + EPS |q_dot - q_nom|^2      (J' the position Jacobian, EPS a small damping),
subject to all of them: a 3-variable QP, solved by daqp (the solver mink uses) only when q_nom breaks a
constraint; otherwise q_nom is returned untouched. A joint at its stop therefore never freezes the others:
they still move the wrist as close to where the IK wanted as the constraints allow. Should the state be
outside the guard's margins (a push) and the joints unable to bring it back at the barrier's rate, the
barrier rows become soft: the least violation the joint limits allow.

The joints are velocity servos: a load on a joint (a push, the base stopping under the arm, a contact, a weak
actuator) makes it run slower or faster than commanded by the load over the servo's gain, and a barrier that
assumed the commanded rate would let the wrist settle beyond its bound by that error over kappa. So the
barrier rows use the rate the joint will actually run at: the command minus the servo's error, measured
from the joint angles over the last control period (e_i = u_i(previous) - (q_i - q_i(previous)) / dt, the
load's share of the command that did not become motion). A load that persists is then met exactly; what
is left is its change within one period, which the guard's margin covers.

Sampled at ctrl_dt, the conditions hold at the tick's start; over the tick the held rates change h by a
second-order term, the servos lag the command, and a load that starts or stops is measured one period
late: the guard's margin covers all three (`mmsim.scenario.feasibility.minimum_guard_margin` derives the
bound from the robot's servos and the scenario's pushes, and the loader enforces it; docs/paper.md, section 6).

A joint-rate command that is not finite (NaN, inf: from an IK, or from a user's stage) is never clamped into
motion: `apply` raises `NonFiniteCommand`, and the runner ends the run as a fault with its reason.
"""

from __future__ import annotations

import math

import daqp
import numpy as np

from mmsim.control.coordinated import Coordination, JointStage
from mmsim.errors import NonFiniteCommand
from mmsim.model.spec import JOINT_STOP_RAD, ArmGeometry, RobotLimits
from mmsim.model.workspace import WorkspaceBounds
EPS_M2 = 1e-4  # damping of the metric [m^2 per (rad/s)^2]: 1 rad/s of joint rate weighs as 1 cm/s of wrist
_SOFT, _HARD = 8, 0  # daqp's constraint senses
_INF = 1e30


def _allowed(vmax: float, room: float, margin: float) -> float:
    """The rate [rad/s] allowed toward a stop `room` [rad] away: the speed limit vmax beyond the margin,
    within it vmax times the share of the margin left (0 at the stop or past it)."""
    if room >= margin:
        return vmax
    return vmax * (room if room > 0.0 else 0.0) / margin if margin > 0.0 else 0.0


class WorkspaceSafetyFilter(JointStage):
    """The barrier conditions and the joint limits of the module docstring, on the final joint rates."""

    telemetry_fields = ("guard_radial_mps", "guard_active", "guard_servo_error_j3")

    def __init__(self, geometry: ArmGeometry, limits: RobotLimits, bounds: WorkspaceBounds, kappa: float,
                 joint_limit_margin: float):
        self.geometry, self.bounds, self.kappa, self.margin = geometry, bounds, kappa, joint_limit_margin
        self.q_dot_max = tuple(limits.q_dot_max[:3])  # joint speed limits [rad/s]
        self.q_lo = tuple(q + JOINT_STOP_RAD for q in geometry.q_min[:3])
        self.q_hi = tuple(q - JOINT_STOP_RAD for q in geometry.q_max[:3])
        self._A = np.zeros((2, 3))  # general rows: the shell (on q3_dot) and the cylinder
        self._A[0, 2] = 1.0
        self._upper, self._lower = np.zeros(5), np.zeros(5)  # 3 joint bounds, then the 2 rows
        self._sense = np.zeros(5, dtype=np.int32)
        self.reset()

    def reset(self) -> None:
        """Forget the previous period (a new run): no servo error is known yet."""
        self._last: tuple[float, tuple, tuple] | None = None  # (t [s], q j1..j3 [rad], command [rad/s])

    def servo_error(self, t: float, q) -> tuple[float, float, float]:
        """The joints' servo errors [rad/s] over the last period: what was commanded minus what the joint
        angles show was run, (u - dq/dt); zeros when no previous period of this run is known."""
        last = self._last
        if last is None or not t > last[0]:
            return (0.0, 0.0, 0.0)
        t0, q0, u = last
        dt = t - t0
        return (u[0] - (q[0] - q0[0]) / dt, u[1] - (q[1] - q0[1]) / dt, u[2] - (q[2] - q0[2]) / dt)

    def joint_box(self, q) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(lower, upper) joint rates j1..j3 [rad/s] the speed limits and the stops allow at angles q."""
        margin, (v1, v2, v3), (lo1, lo2, lo3), (hi1, hi2, hi3) = self.margin, self.q_dot_max, self.q_lo, self.q_hi
        q1, q2, q3 = q[0], q[1], q[2]
        return ((-_allowed(v1, q1 - lo1, margin), -_allowed(v2, q2 - lo2, margin), -_allowed(v3, q3 - lo3, margin)),
                (_allowed(v1, hi1 - q1, margin), _allowed(v2, hi2 - q2, margin), _allowed(v3, hi3 - q3, margin)))

    def barrier_rows(self, q) -> tuple[float, float, float, float, float, float, float]:
        """(G, shell_lo, shell_hi, cyl_q2, cyl_q3, cyl_lo, P): shell_lo <= G q3_dot <= shell_hi and
        cyl_q2 q2_dot + cyl_q3 q3_dot >= cyl_lo, the barrier conditions at angles q; P = |e| [m]."""
        g, b, kappa = self.geometry, self.bounds, self.kappa
        s3, c3 = math.sin(q[2]), math.cos(q[2])
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
        u, w = g.a3 * c23 - g.d4 * s23, g.a3 * s23 + g.d4 * c23
        rho, z = g.a2 * c2 + u, g.a2 * s2 + w
        P2 = rho * rho + z * z + g.d3 * g.d3
        G = 2.0 * g.a2 * (g.a3 * s3 + g.d4 * c3)
        h_out, h_in = b.P_out * b.P_out - P2, P2 - b.P_in * b.P_in
        h_cyl = rho * rho + g.d3 * g.d3 - b.r_cyl * b.r_cyl
        return G, -kappa * h_out, kappa * h_in, -2.0 * rho * z, -2.0 * rho * w, -kappa * h_cyl, math.sqrt(P2)

    def apply(self, c: Coordination, observation, q_dot, v_B: float, omega_B: float):
        q = observation.arm_q
        x1, x2, x3 = q_dot
        if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(x3)):
            raise NonFiniteCommand(f"the joint rates j1..j3 handed to the safety filter are not finite ({x1}, {x2}, "
                                   f"{x3} rad/s); they are never turned into motion")
        lo, hi = self.joint_box(q)
        G, s_lo, s_hi, a2_, a3_, cyl_lo, P = self.barrier_rows(q)
        e1, e2, e3 = self.servo_error(observation.t, q)
        # The joints will run at (u - e): the rows on u shift by the rates the servos' errors take away.
        s_lo, s_hi, cyl_lo = s_lo + G * e3, s_hi + G * e3, cyl_lo + a2_ * e2 + a3_ * e3
        if (lo[0] <= x1 <= hi[0] and lo[1] <= x2 <= hi[1] and lo[2] <= x3 <= hi[2]
                and s_lo <= G * x3 <= s_hi and a2_ * x2 + a3_ * x3 >= cyl_lo):
            out, telemetry = q_dot, (0.0, 0.0, e3)
        else:
            out = self._solve(q, q_dot, lo, hi, G, s_lo, s_hi, a2_, a3_, cyl_lo)
            # The change of the shoulder-wrist distance's rate this made [m/s]: d|e|/dt = -G q3_dot / (2 |e|).
            telemetry = (-G * (out[2] - x3) / (2.0 * P), 1.0, e3)
        self._last = (observation.t, (q[0], q[1], q[2]), out)
        return out, telemetry

    def _solve(self, q, q_nom, lo, hi, G, s_lo, s_hi, a2_, a3_, cyl_lo) -> tuple[float, float, float]:
        g = self.geometry
        c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
        u, w = g.a3 * c23 - g.d4 * s23, g.a3 * s23 + g.d4 * c23
        rho, z = g.a2 * math.cos(q[1]) + u, g.a2 * math.sin(q[1]) + w
        J = np.array([[g.d3, -z, -w], [rho, 0.0, 0.0], [0.0, rho, u]])  # J' in joint 1's basis
        H = J.T @ J + EPS_M2 * np.eye(3)
        x_nom = np.array(q_nom)
        f = -(H @ x_nom)
        A, upper, lower, sense = self._A, self._upper, self._lower, self._sense
        A[0, 2] = G
        A[1, 1], A[1, 2] = a2_, a3_
        upper[:3], lower[:3] = hi, lo
        upper[3], lower[3] = s_hi, s_lo
        upper[4], lower[4] = _INF, cyl_lo
        sense[3:] = _HARD
        x, _, flag, _ = daqp.solve(H, f, A, upper, lower, sense, primal_tol=1e-12)
        if flag < 1:  # the barriers cannot all hold within the joint limits: the least violation
            sense[3:] = _SOFT
            x, _, flag, _ = daqp.solve(H, f, A, upper, lower, sense, primal_tol=1e-12)
        if flag < 1 or not np.all(np.isfinite(x)):  # not even that (cannot happen with a non-empty joint
            return (0.0, 0.0, 0.0)  # box, but a solver's failure must never pass a command on): stop the arm
        return (min(hi[0], max(lo[0], float(x[0]))), min(hi[1], max(lo[1], float(x[1]))),
                min(hi[2], max(lo[2], float(x[2]))))
