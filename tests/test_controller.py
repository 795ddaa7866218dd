"""Tests of the paper's controller (`mmsim.control.paper`, the corrections of docs/paper.md section 3):
the base law in a kinematic unicycle simulation, the virtual vehicles' rates, and `PaperController.step`
on synthetic states.

Kinematic simulations integrate the unicycle (eq. 3) with forward Euler at KIN_DT, much finer than the
controller's tick, so what is measured is the law, not the discretisation.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mmsim.control.coordinated import WRIST_HOLD_GAIN, Errata
from mmsim.control.guarded import GuardedController
from mmsim.control.paper import PaperBaseLaw, PaperController, PaperReferenceLaw, PrintedController
from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.paths import Arc, Line
from mmsim.scenario.types import Gains, Guard, Printed, Start, Workspace

from conftest import random_arm_q, random_base_pose
from support import HOME_Q, coordination, make_setup, observe, telemetry

KIN_DT = 1e-3  # [s] Euler step of the kinematic simulations
CTRL_DT = 0.01  # [s]
# Heading error against dtheta(0) exp(-k_B t), relative to |dtheta(0)|: the eps guard of theta_Bd_dot
# (THETA_BD_RATE_EPS_M) and Euler's O(k_B dt) leave < 1 %.
HEADING_DECAY_REL_TOL = 0.02
DECAY_RATE_REL_TOL = 0.06  # fitted slope of log|dtheta| against -k_B
CONVERGED_REL_TOL = 1e-6  # v_B against v_B0 and rho_B against v_B0 / gamma after the transient
EQ12_SLACK = 1e-9  # [m]
RATE_TOL = 1e-12  # [1/s] s_A_dot against its closed form
ZERO_CMD_TOL = 1e-12  # [m/s, rad/s] the command at zero error
JQ_TOL = 1e-9  # [m/s] J q_dot + F against k_A (r_Ad - r_A)
RHO_R_STEP_TOL = 1e-6  # [m] rho_r's change per tick against dt (base + arm terms): O(dt^2 |rho_r''|)
# The printed heading law's steady state on a straight reference of heading h: omega = k_B dtheta + theta_Bd
# = 0 with theta_B = h gives dtheta = -h / (1 + k_B) and theta_Bd = h k_B / (1 + k_B), so |dtheta| = theta_Bd
# / k_B. The simulated one is within this of it [rad] (the eps guard and Euler's step).
PRINTED_STEADY_TOL_RAD = 1e-3
CORRECTED_LATE_ERROR_RAD = 1e-6


def _controller(arm, gains: Gains | None = None, path=None, kind: str = "paper") -> PaperController:
    path = path if path is not None else Line((0.55, -0.15, 0.95), (5.55, -0.15, 0.95))
    cls = PaperController if kind == "paper" else GuardedController
    return cls(make_setup(arm, path, gains=gains))


def _simulate_base(ctl, pose, ref, T_end, ref_velocity=None, S_BA=None, heading=0.0, printed=False, law=None,
                   reference_law=None):
    """Kinematic unicycle driven by the controller's base law toward a reference point moving on a line.

    The reference moves at ref_velocity (x, y) [m/s], or, with S_BA given, by eq. (7) with eq. (13):
    s_B_dot = S_BA c_B e^{-alpha_B rho_B} along `heading` at |r_B'| = v_B0.
    printed: omega_B = k_B dtheta + theta_Bd (Algorithm 3.1 as printed). No speed or acceleration limits.
    law, reference_law: parts to use instead of the controller's (the tests' mutants).
    Returns columns t, dtheta_B (measured: atan2 to the reference minus the heading), rho_B, v_B, theta_Bd.
    """
    g = ctl.gains
    law = law or (PaperBaseLaw(g, Errata(heading_law=True)) if printed else ctl.base_law)
    reference_law = reference_law or ctl.reference_law
    x, y, th = pose
    xr, yr = ref
    law.reset(th)
    out = np.empty((round(T_end / KIN_DT), 5))
    for k in range(out.shape[0]):
        dx, dy = xr - x, yr - y
        rho = math.hypot(dx, dy)
        if S_BA is None:
            vx, vy = ref_velocity
        else:
            s_dot = reference_law.eq7(S_BA, rho)
            vx, vy = g.v_B0 * math.cos(heading) * s_dot, g.v_B0 * math.sin(heading) * s_dot
        v, w, _, dth = law.command(coordination(x_B=x, y_B=y, theta_B=th, x_Bd=xr, y_Bd=yr, rho_B=rho), vx, vy)
        out[k] = k * KIN_DT, math.remainder(math.atan2(dy, dx) - th, 2 * math.pi), rho, v, math.atan2(dy, dx)
        x += KIN_DT * v * math.cos(th)
        y += KIN_DT * v * math.sin(th)
        th += KIN_DT * w
        xr += KIN_DT * vx
        yr += KIN_DT * vy
    return out


# --- the base law (Algorithm 3.1, eq. 8 corrected) -------------------------------------------------


@pytest.mark.parametrize("k_B", [1.0, 2.0, 4.0], ids=lambda k: f"k_B={k}")
def test_heading_error_decays_at_rate_k_B(arm, k_B):
    """Eq. (10): dtheta_B = dtheta_B(0) exp(-k_B t), with the reference moving (0.15 m/s)."""
    ctl = _controller(arm, Gains(k_B=k_B))
    sim = _simulate_base(ctl, pose=(-0.3, 0.2, 0.0), ref=(0.0, 0.0), T_end=3.0 / k_B, ref_velocity=(0.15, 0.0))
    t, dth = sim[:, 0], sim[:, 1]
    assert abs(dth[0]) > 0.5
    np.testing.assert_allclose(dth, dth[0] * np.exp(-k_B * t), atol=HEADING_DECAY_REL_TOL * abs(dth[0]))
    slope = np.polyfit(t, np.log(np.abs(dth)), 1)[0]
    assert slope == pytest.approx(-k_B, rel=DECAY_RATE_REL_TOL)
    # The law's own dtheta_B is the measured one (wrapped to (-pi, pi]).
    _, _, _, dtheta = ctl.base_law.command(coordination(y_Bd=-1.0, rho_B=1.0, theta_B=3.0), 0.0, 0.0)
    assert dtheta == pytest.approx(math.remainder(-math.pi / 2 - 3.0, 2 * math.pi))


HEADINGS = {"heading_29deg": 0.5, "heading_57deg": 1.0, "heading_115deg": 2.0}


@pytest.mark.parametrize("h", HEADINGS.values(), ids=HEADINGS.keys())
def test_printed_heading_law_leaves_a_large_error_the_corrected_one_removes(arm, h):
    """docs/paper.md C1: omega_B = k_B dtheta + theta_Bd (an angle added to a rate) leaves the base turned
    away from its reference: on a straight reference of heading h it settles at dtheta_B = -h / (1 + k_B),
    theta_Bd = h k_B / (1 + k_B), so |dtheta_B| = theta_Bd / k_B (not theta_Bd / (1 + k_B)); the corrected
    law (theta_Bd_dot) removes the error."""
    g = Gains()
    k_B = g.k_B
    pose, ref_vel = (-0.1 * math.cos(h), -0.1 * math.sin(h), h), (0.15 * math.cos(h), 0.15 * math.sin(h))
    printed = _simulate_base(_controller(arm, g), pose, (0.0, 0.0), 20.0, ref_velocity=ref_vel, printed=True)
    corrected = _simulate_base(_controller(arm, g), pose, (0.0, 0.0), 20.0, ref_velocity=ref_vel)
    late = printed[:, 0] > 15.0
    np.testing.assert_allclose(printed[late, 1], -h / (1.0 + k_B), atol=PRINTED_STEADY_TOL_RAD)
    np.testing.assert_allclose(printed[late, 4], h * k_B / (1.0 + k_B), atol=PRINTED_STEADY_TOL_RAD)
    assert np.max(np.abs(corrected[late, 1])) <= CORRECTED_LATE_ERROR_RAD


def test_printed_heading_law_oscillates_on_a_reference_heading_172_degrees(arm):
    """docs/paper.md C1: at h = 3 rad (172 degrees) the printed law does not settle at h / (1 + k_B) = 1 rad;
    its error oscillates between 0.75 and 1.19 rad (the 1.2 rad sometimes quoted is the peak)."""
    h = 3.0
    pose, ref_vel = (-0.1 * math.cos(h), -0.1 * math.sin(h), h), (0.15 * math.cos(h), 0.15 * math.sin(h))
    printed = _simulate_base(_controller(arm), pose, (0.0, 0.0), 20.0, ref_velocity=ref_vel, printed=True)
    corrected = _simulate_base(_controller(arm), pose, (0.0, 0.0), 20.0, ref_velocity=ref_vel)
    late = np.abs(printed[printed[:, 0] > 10.0, 1])
    assert np.min(late) == pytest.approx(0.75, abs=0.01) and np.max(late) == pytest.approx(1.19, abs=0.01)
    assert np.max(np.abs(corrected[corrected[:, 0] > 10.0, 1])) <= CORRECTED_LATE_ERROR_RAD


@pytest.mark.parametrize("printed", [False, True], ids=["corrected", "printed"])
def test_both_heading_laws_wrap_dtheta_B(arm, printed):
    """dtheta_B = theta_Bd - theta_B is wrapped to (-pi, pi] by both laws (docs/paper.md, section 5): the
    measured heading theta_B is not wrapped (the base's yaw joint turns freely), theta_Bd = atan2 is, and
    the raw difference would send a base that has turned round once spinning back. With theta_B = 0.1 + 4 pi
    and the reference straight ahead at 0.1 rad, dtheta_B is 0 and the command is that of theta_B = 0.1."""
    law = PaperBaseLaw(Gains(), Errata(heading_law=printed))
    here = coordination(x_Bd=math.cos(0.1), y_Bd=math.sin(0.1), rho_B=1.0, theta_B=0.1)
    turned = here._replace(theta_B=0.1 + 4.0 * math.pi)
    law.reset(0.1)
    v0, w0, _, d0 = law.command(here, 0.0, 0.0)
    law.reset(0.1 + 4.0 * math.pi)
    v1, w1, _, d1 = law.command(turned, 0.0, 0.0)
    assert d0 == pytest.approx(0.0, abs=1e-12) and d1 == pytest.approx(0.0, abs=1e-12)
    assert (v1, w1) == pytest.approx((v0, w0), abs=1e-12)


BASE_GAINS = {
    "defaults": Gains(),
    "slow_gamma": Gains(gamma=1.0, alpha_B=3.0, v_B0=0.2),
    "fast_gamma": Gains(gamma=4.0, alpha_B=1.0, v_B0=0.3, k_B=3.0),
}


@pytest.mark.parametrize("g", BASE_GAINS.values(), ids=BASE_GAINS.keys())
def test_straight_path_base_speed_tends_to_v_B0(arm, g):
    """Sec. 4.1 with S_BA = 1: c_B = exp(alpha_B v_B0 / gamma) makes v_B -> v_B0 and rho_B -> v_B0 / gamma
    (gamma rho = v_B0 c_B e^{-alpha_B rho} is solved by rho = v_B0 / gamma)."""
    assert g.c_B_value == pytest.approx(math.exp(g.alpha_B * g.v_B0 / g.gamma), rel=1e-15)
    sim = _simulate_base(_controller(arm, g), (-0.3, 0.25, -0.5), (0.0, 0.0), 15.0, S_BA=1.0, heading=0.4)
    assert sim[-1, 3] == pytest.approx(g.v_B0, rel=CONVERGED_REL_TOL)
    assert sim[-1, 2] == pytest.approx(g.v_B0 / g.gamma, rel=CONVERGED_REL_TOL)
    # Without the calibration (c_B = 1) the base runs slow: the calibration is what gives v_B0.
    ctl = _controller(arm, dataclasses.replace(g, c_B=1.0))
    uncalibrated = _simulate_base(ctl, (-0.3, 0.25, -0.5), (0.0, 0.0), 15.0, S_BA=1.0, heading=0.4)
    assert uncalibrated[-1, 3] < 0.95 * g.v_B0


@pytest.mark.parametrize("S", ["S_BA=1", "S_BA=1+e^mu_B"])
@pytest.mark.parametrize("g", BASE_GAINS.values(), ids=BASE_GAINS.keys())
def test_base_tracking_error_obeys_eq_12(arm, g, S):
    """Eq. (12): rho_B(t) <= e^{gamma (dth0^2 / k_B - t)} rho_B(0) + sup|S_BA| c_B v_B0 / gamma e^{gamma dth0^2 / k_B},
    with sup|S_BA| the S_BA driven (the paper's 1 + e^{mu_B} is the worst case)."""
    S_BA = 1.0 if S == "S_BA=1" else 1.0 + math.exp(g.mu_B)
    sim = _simulate_base(_controller(arm, g), (-0.3, 0.25, -0.5), (0.0, 0.0), 15.0, S_BA=S_BA, heading=0.4)
    t, dth0, rho0 = sim[:, 0], sim[0, 1], sim[0, 2]
    grow = math.exp(g.gamma * dth0**2 / g.k_B)
    bound = np.exp(g.gamma * (dth0**2 / g.k_B - t)) * rho0 + S_BA * g.c_B_value * g.v_B0 / g.gamma * grow
    assert np.all(sim[:, 2] <= bound + EQ12_SLACK)


class _NoCos(PaperBaseLaw):  # v_B = gamma rho_B: cos(dtheta_B) dropped
    def command(self, c, x_Bd_dot, y_Bd_dot):
        v, omega, theta_Bd, dtheta = super().command(c, x_Bd_dot, y_Bd_dot)
        return self.gains.gamma * c.rho_B, omega, theta_Bd, dtheta


class _NoExponential(PaperReferenceLaw):  # s_B_dot = S_BA c_B: e^{-alpha_B rho_B} dropped
    def eq7(self, phi, rho_B):
        return phi * self.c_B


def _eq12_ode_residual(g, sim, S_BA, heading) -> float:
    """Largest |rho_B_dot - (-gamma cos^2(dth) rho + S_BA c_B e^{-alpha_B rho} v_B0 cos(theta_Bd - theta_Br))|
    along a kinematic run [m/s], with theta_Br the base path's heading and the scenario's c_B."""
    dth, rho, theta_Bd = sim[:, 1], sim[:, 2], sim[:, 4]
    rhs = (-g.gamma * np.cos(dth) ** 2 * rho
           + S_BA * g.c_B_value * np.exp(-g.alpha_B * rho) * g.v_B0 * np.cos(theta_Bd - heading))
    return float(np.max(np.abs(np.diff(rho) / KIN_DT - rhs[:-1])))


@pytest.mark.parametrize("S", ["S_BA=1", "S_BA=1+e^-mu_B"])
def test_the_base_error_follows_eq_12s_ode_and_its_bound_with_the_halved_constant(arm, S):
    """The ODE behind eq. (12), rho_B_dot = -gamma cos^2(dtheta_B) rho_B + S_BA c_B e^{-alpha_B rho_B} v_B0
    cos(theta_Bd - theta_Br), holds along the run (to the Euler step's O(dt)); a law without cos(dtheta_B),
    without c_B's calibration, or without the exponential breaks it. And the bound (12), with eq. (11)'s
    constant 1 / k_B halved to 1 / (2 k_B), holds."""
    g = Gains()
    S_BA = 1.0 if S == "S_BA=1" else 1.0 + math.exp(-g.mu_B)
    start, heading = (-0.3, 0.25, 2.4), 0.4  # turned away (137 degrees): cos(dtheta_B) < 0 at first
    ctl = _controller(arm, g)
    sim = _simulate_base(ctl, start, (0.0, 0.0), 8.0, S_BA=S_BA, heading=heading)
    assert _eq12_ode_residual(g, sim, S_BA, heading) < 0.01
    mutants = {"no cos": {"law": _NoCos(g)}, "no exponential": {"reference_law": _NoExponential(g)},
               "c_B = 1": {"reference_law": PaperReferenceLaw(dataclasses.replace(g, c_B=1.0))}}
    for name, parts in mutants.items():
        wrong = _simulate_base(ctl, start, (0.0, 0.0), 8.0, S_BA=S_BA, heading=heading, **parts)
        assert _eq12_ode_residual(g, wrong, S_BA, heading) > 0.01, name
    t, dth0, rho0 = sim[:, 0], sim[0, 1], sim[0, 2]
    grow = math.exp(g.gamma * dth0**2 / (2.0 * g.k_B))
    bound = np.exp(g.gamma * (dth0**2 / (2.0 * g.k_B) - t)) * rho0 + S_BA * g.c_B_value * g.v_B0 / g.gamma * grow
    assert np.all(sim[:, 2] <= bound + EQ12_SLACK)


# --- the arm's virtual vehicle (Algorithm 3.2, eq. 9) ----------------------------------------------


@pytest.mark.parametrize("kind", ["paper", "guarded"])
@pytest.mark.parametrize("speed_A", [1.0, 1.7], ids=lambda s: f"speed_A={s}")
@pytest.mark.parametrize("S_AB", [0.3, 1.0, 1.9], ids=lambda s: f"S_AB={s}")
def test_gripper_reference_waits_as_its_tracking_error_grows(arm, kind, speed_A, S_AB):
    """s_A_dot falls with rho_A (exp(-alpha_A rho_A)) and equals S_AB c_A v_A0 / |r_A'| at rho_A = 0.
    The reference point sits at the home wrist, well inside the shell: the guarded governor does not bind."""
    g = Gains()
    ctl = _controller(arm, g, kind=kind)

    def rate_at(r):
        c = coordination(x_Ad=0.55, y_Ad=-0.15, z_Ad=0.95, dp_A=speed_A, S_AB=S_AB, rho_A=r, speed_A=speed_A)
        s_A_dot = ctl.reference_law.gripper_rate(c)
        return ctl.governor.limit(c, s_A_dot)[0] if ctl.governor is not None else s_A_dot

    rho = np.linspace(0.0, 0.5, 51)
    rate = np.array([rate_at(r) for r in rho])
    assert rate[0] == pytest.approx(S_AB * g.c_A_value * g.v_A0 / speed_A, abs=RATE_TOL)
    assert np.all(np.diff(rate) < 0.0)
    np.testing.assert_allclose(rate, rate[0] * np.exp(-g.alpha_A * rho), atol=RATE_TOL)


@pytest.mark.parametrize("kind", ["paper", "guarded"])
def test_stepping_with_a_displaced_arm_slows_the_gripper_reference(arm, kind):
    """Through `step`: the arm turned away from the path's start (joint 1) makes rho_A grow and s_A_dot fall."""
    g = Gains()
    wrist = kin.wrist_in_world(arm.geometry, np.zeros(3), HOME_Q)
    path = Line(tuple(wrist), (wrist[0] + 3.0, wrist[1], wrist[2]))
    rows = []
    for dq1 in (0.0, 0.02, 0.05, 0.1, 0.2, 0.3):
        ctl = _controller(arm, g, path, kind)
        q = HOME_Q.copy()
        q[0] = dq1
        ctl.reset(observe(np.zeros(3), q))
        tm = telemetry(ctl, ctl.step(observe(np.zeros(3), q)))
        rows.append((tm["rho_A"], tm["s_A_dot"], tm["S_AB"]))
    rho_A, s_A_dot, S_AB = np.array(rows).T
    assert rho_A[0] < 1e-12 and np.all(np.diff(rho_A) > 0.0)
    assert np.all(S_AB == S_AB[0])  # rho_r does not depend on the arm
    assert s_A_dot[0] == pytest.approx(S_AB[0] * g.c_A_value * g.v_A0, abs=RATE_TOL)
    assert np.all(np.diff(s_A_dot) < 0.0)
    np.testing.assert_allclose(s_A_dot, S_AB * g.c_A_value * np.exp(-g.alpha_A * rho_A) * g.v_A0, atol=RATE_TOL)


def test_arm_calibration_gives_v_A0(arm):
    """docs/paper.md C7 (Sec. 4.1, arm analogue): with S_AB = 1 on a straight path, c_A = exp(alpha_A v_A0 / k_A)
    makes an ideal arm (r_A_dot = k_A (r_Ad - r_A)) follow at v_A0, rho_A -> v_A0 / k_A."""
    g = Gains()
    ctl = _controller(arm, g)
    path = Line((0.0, 0.0, 1.0), (50.0, 0.0, 1.0))
    pe = np.zeros((3, 3))
    s, r_A, v = 0.0, np.array([-0.05, 0.1, 1.0]), np.zeros(3)
    for _ in range(int(10.0 / KIN_DT)):
        path.eval_into(s, pe)
        rho_A = math.hypot(pe[0, 0] - r_A[0], pe[0, 1] - r_A[1])
        s += KIN_DT * ctl.reference_law.eq9(1.0, rho_A, 1.0)
        v = g.k_A * (pe[0] - r_A)
        r_A = r_A + KIN_DT * v
    assert np.linalg.norm(v) == pytest.approx(g.v_A0, rel=1e-3)
    assert rho_A == pytest.approx(g.v_A0 / g.k_A, rel=1e-3)


# --- the controller's step on synthetic states -----------------------------------------------------


def _regular_states(arm, rng, n, inside_shell=True):
    """(base pose, arm q) pairs away from the singularities and with the wrist inside the guarded shell."""
    g, ws, guard = arm.geometry, Workspace(), Guard()
    r_cyl = wsp.shoulder_singularity_radius(g, ws.shoulder_margin + guard.margin)
    out = []
    for base, q in zip(random_base_pose(rng, 8 * n), random_arm_q(rng, arm, 8 * n), strict=True):
        e = kin.wrist_in_shoulder(g, q)
        ok = min(kin.singularity_measures(g, q)) > 0.05
        if inside_shell:
            in_shell = ws.P_min + guard.margin < np.linalg.norm(e) < ws.P_max - guard.margin
            ok &= in_shell and math.hypot(e[0], e[1]) > r_cyl
        if ok:
            out.append((base, q))
    assert len(out) >= n
    return out[:n]


@pytest.mark.parametrize("kind", ["paper", "guarded"])
def test_zero_error_gives_zero_command(arm, rng, kind):
    """Arm at its reference, base at its reference, the gripper reference at rest (end of the path): all nine
    commands are zero, and so are v_B and omega_B. The paper's base reference rests there too; the guarded
    controller's keeps bringing the separation to R_d (the base then follows it to the end)."""
    for base, q in _regular_states(arm, rng, 100):
        wrist = kin.wrist_in_world(arm.geometry, base, q)
        path = Line((wrist[0] - 1.0, wrist[1] + 0.5, wrist[2] - 0.05), tuple(wrist))
        start = Start(base_pose=tuple(base), base_reference=(base[0], base[1]), s_A=path.s_end)
        cls = PaperController if kind == "paper" else GuardedController
        ctl = cls(make_setup(arm, path, start=start))
        ctl.reset(observe(base, q))
        tick = ctl.step(observe(base, q))
        np.testing.assert_allclose(tick.command.q_dot, 0.0, atol=ZERO_CMD_TOL)
        tm = telemetry(ctl, tick)
        assert abs(tick.command.v_B) <= ZERO_CMD_TOL and abs(tick.command.omega_B) <= ZERO_CMD_TOL
        assert tm["v_B"] == tick.command.v_B and tm["omega_B"] == tick.command.omega_B
        assert tm["s_A_dot"] == 0.0
        if kind == "paper":
            assert tm["s_B_dot"] == 0.0
        else:  # toward the separation R_d: positive (closing in) beyond it, negative within
            R_d = ctl.setup.scenario.guard.separation(ctl.setup.scenario.gains)
            assert math.copysign(1.0, tm["s_B_dot"]) == math.copysign(1.0, tm["rho_r"] - R_d)


def test_step_realises_the_arm_and_base_laws(arm, rng):
    """Eq. (9) through eq. (4): J q_dot + F(v_B, omega_B) = k_A (r_Ad - r_A); the base command is the
    unicycle's (v_B, omega_B) (eq. 3); the wrist joints are held on their initial angles."""
    g = Gains()
    for base, q in _regular_states(arm, rng, 100, inside_shell=False):
        wrist = kin.wrist_in_world(arm.geometry, base, q)
        offset = rng.uniform(-0.1, 0.1, 3)
        start = wrist + offset
        path = Line(tuple(start), (start[0] + 2.0, start[1] - 1.0, start[2]))
        ref = base[:2] + rng.uniform(-0.2, 0.2, 2)
        ctl = PaperController(make_setup(arm, path, gains=g, start=Start(base_pose=tuple(base),
                                                                           base_reference=tuple(ref))))
        ctl.reset(observe(base, q))
        q_now = q + np.r_[0.0, 0.0, 0.0, rng.uniform(-0.1, 0.1, 3)]  # wrist joints moved since reset
        tick = ctl.step(observe(base, q_now))
        tm, cmd = telemetry(ctl, tick), tick.command
        F = kin.base_motion_term(arm.geometry, base[2], q_now, cmd.v_B, cmd.omega_B)
        J = kin.world_jacobian(arm.geometry, base[2], q_now)
        np.testing.assert_allclose(J @ np.array(cmd.q_dot[:3]) + F, g.k_A * offset, atol=JQ_TOL)
        np.testing.assert_allclose(cmd.q_dot[3:], WRIST_HOLD_GAIN * (q[3:6] - q_now[3:6]), atol=1e-15)
        # First tick from rest: the acceleration limits bound the base command.
        assert abs(cmd.v_B) <= ctl.limits.accel_max * CTRL_DT + 1e-15
        assert abs(cmd.omega_B) <= ctl.limits.alpha_max * CTRL_DT + 1e-15
        assert tm["rho_A"] == pytest.approx(math.hypot(offset[0], offset[1]), abs=1e-12)
        assert tm["rho_B"] == pytest.approx(math.hypot(*(ref - base[:2])), abs=1e-12)


def test_telemetry_rate_terms_predict_rho_r(arm):
    """The telemetry's base and arm terms of rho_r_dot add up to rho_r's change per tick, on a curved path;
    with the planner of Sec. 5.1 (eq. 13) the base reference always heads at the gripper reference, so
    cos(Delta_r - theta_Br) = -1 and the base term is -v_B0 s_B_dot (docs/paper.md, section 4)."""
    g = Gains()
    path = Arc((0.55, 1.35), 1.5, -math.pi / 2, math.pi, 0.95)
    ctl = PaperController(make_setup(arm, path, gains=g, start=Start(base_reference=(-0.3, 0.4))))
    obs = observe(np.zeros(3), HOME_Q)
    ctl.reset(obs)
    rows = []
    for _ in range(600):  # the arm does not move: only the virtual vehicles do
        tm = telemetry(ctl, ctl.step(obs))
        rows.append((tm["rho_r"], tm["rho_r_dot_base"], tm["rho_r_dot_arm"], tm["s_B_dot"]))
    rho_r, base, arm, s_B_dot = np.array(rows).T
    np.testing.assert_allclose(np.diff(rho_r), CTRL_DT * (base + arm)[:-1], atol=RHO_R_STEP_TOL)
    np.testing.assert_allclose(base, -g.v_B0 * s_B_dot, atol=1e-15)
    assert np.ptp(arm) > 0.01  # the arm term does vary along the arc: the check is not vacuous


# --- what `printed` keeps, the band's height, S_BA's jump -----------------------------------------


def _one_tick(ctl, base=(0.0, 0.0, 0.2), q=HOME_Q) -> dict[str, float]:
    ctl.reset(observe(base, q))
    return telemetry(ctl, ctl.step(observe(base, q)))


def test_printed_is_the_algorithm_as_printed(arm):
    """`printed` keeps C1 (omega_B = k_B dtheta_B + theta_Bd), C2 (theta_Ar = atan2(p', q')), C3 (S_AB with
    +) and C7 (c_A = 1), each computed here from the state: a `printed` with any of them corrected fails."""
    g = Gains()
    path = Line((0.45, 0.1, 0.95), (0.45 + 3.0 * math.cos(0.5), 0.1 + 3.0 * math.sin(0.5), 0.95))  # heading 0.5
    ref = (-0.3, 0.25)
    ctl = PrintedController(make_setup(arm, path, gains=g, start=Start(base_pose=(0.0, 0.0, 0.2), base_reference=ref)))
    tm = _one_tick(ctl)
    # C1, on the base law itself (the tick's command is ramped from rest)
    theta_Bd = math.atan2(ref[1], ref[0])
    dtheta = math.remainder(theta_Bd - 0.2, 2 * math.pi)
    state = coordination(x_Bd=ref[0], y_Bd=ref[1], rho_B=math.hypot(*ref), theta_B=0.2)
    ctl.base_law.reset(0.2)
    assert ctl.base_law.command(state, 0.0, 0.0)[1] == pytest.approx(g.k_B * dtheta + theta_Bd, abs=1e-12)
    # C2 and C3: the printed heading of the path and the printed sign
    p1, q1 = math.cos(0.5), math.sin(0.5)
    Delta_r = math.atan2(ref[1] - 0.1, ref[0] - 0.45)
    rho_r = math.hypot(ref[0] - 0.45, ref[1] - 0.1)
    S_AB = 1.0 + math.copysign(1.0, math.cos(Delta_r - math.atan2(p1, q1))) * math.exp(g.mu_A * (g.R_min - rho_r))
    assert tm["S_AB"] == pytest.approx(S_AB, rel=1e-12)
    # C7: at rho_A = 0 and S_AB = 1 the gripper reference runs at v_A0 / |r_A'|, uncalibrated
    assert ctl.reference_law.gripper_rate(coordination(S_AB=1.0, rho_A=0.0, speed_A=1.0)) == pytest.approx(g.v_A0)


def test_the_height_band_follows_the_gripper_reference(arm):
    """gains.height_band_margin = m: each tick's band is the workspace [P_min + m, P_max - m] outside the
    cylinder d3 + shoulder_margin + m projected at the gripper reference's height (mmsim.model.workspace),
    and S_AB uses it; `printed` takes the interval as printed (C5), its inner bound 0."""
    m, ws = 0.03, Workspace()
    g = Gains(height_band_margin=m)
    path = Line((0.55, -0.15, 0.75), (3.55, -0.15, 1.35))
    z_S, r = arm.geometry.shoulder_height_m, arm.geometry.d3 + ws.shoulder_margin + m
    for s_A in (0.0, 1.5, 3.0):
        start = Start(base_reference=(0.0, 0.0), s_A=s_A)
        tm = _one_tick(PaperController(make_setup(arm, path, gains=g, start=start)))
        lo, hi = wsp.projected_bounds(ws.P_min + m, ws.P_max - m, tm["z_Ad"] - z_S, r)
        assert (tm["R_min"], tm["R_max"]) == pytest.approx((float(lo), float(hi)), abs=1e-12)
        # under the planner the gripper reference runs away from the base reference: cos(...) < 0
        assert tm["S_AB"] == pytest.approx(1.0 + math.exp(g.mu_A * (float(lo) - tm["rho_r"])), rel=1e-12)
        printed = _one_tick(PrintedController(make_setup(arm, path, gains=g, start=start)))
        dz = printed["z_Ad"] - z_S
        assert printed["R_min"] == pytest.approx(math.sqrt(max(0.0, dz * dz - (ws.P_min + m) ** 2)), abs=1e-12)
        assert printed["R_max"] == pytest.approx(float(hi), abs=1e-12)


def test_only_printed_takes_S_BA_jump(arm):
    """printed.S_BA_jump gives `printed` the printed S_BA at R_max + 5 mm (inside the 2 cm smoothing):
    1 + e^{mu_B}, where the smoothed one is 1 + e^{mu_B / 4}; `paper` ignores the option."""
    g = Gains()
    path = Line((0.55, -0.15, 0.95), (3.55, -0.15, 0.95))
    start = Start(base_reference=(0.55 - (g.R_max + 0.005), -0.15))
    jump = {}
    for cls in (PrintedController, PaperController):
        for on in (False, True):
            setup = make_setup(arm, path, gains=g, start=start)
            setup = dataclasses.replace(setup, scenario=dataclasses.replace(setup.scenario, printed=Printed(on)))
            jump[cls.__name__, on] = _one_tick(cls(setup))["S_BA"]
    smoothed = 1.0 + math.exp(-g.mu_B * (-0.005 / g.coordination_width))
    assert jump["PrintedController", True] == pytest.approx(1.0 + math.exp(g.mu_B), rel=1e-12)
    for key in (("PrintedController", False), ("PaperController", False), ("PaperController", True)):
        assert jump[key] == pytest.approx(smoothed, rel=1e-12), key


STARTS = {"ahead_0.5m": (0.5, 0.0), "behind_left_5m": (5.0, 2.6), "behind_right_5m": (5.0, -2.6),
          "beside_2m": (2.0, 1.6), "ahead_5m": (5.0, 0.3), "behind_0.3m": (0.3, 3.0)}


@pytest.mark.parametrize("start", STARTS.values(), ids=STARTS.keys())
def test_from_any_start_the_base_settles_at_the_same_lag_not_at_zero(arm, start):
    """'Globally stable' (Introduction, Conclusions) as far as Sec. 4.1 shows it: from any distance and any
    heading error (here up to 172 degrees and 5 m) rho_B and dtheta_B stay within eq. (12)'s bound and
    settle at the same rho_B = v_B0 / gamma (S_BA = 1) and dtheta_B = 0: an ultimate bound, not zero error
    (footnote 5: no global asymptotic stability)."""
    g = Gains()
    distance, bearing = start  # the base at this distance [m] from its reference, the reference at this
    heading = 0.4  # bearing [rad] from the base's heading; the reference moves along `heading`
    pose = (-distance * math.cos(bearing), -distance * math.sin(bearing), 0.0)
    sim = _simulate_base(_controller(arm, g), pose, (0.0, 0.0), 8.0, S_BA=1.0, heading=heading)
    t, dth, rho = sim[:, 0], sim[:, 1], sim[:, 2]
    grow = math.exp(g.gamma * dth[0] ** 2 / (2.0 * g.k_B))
    bound = np.exp(g.gamma * (dth[0] ** 2 / (2.0 * g.k_B) - t)) * rho[0] + g.c_B_value * g.v_B0 / g.gamma * grow
    assert np.all(rho <= bound + EQ12_SLACK)
    assert rho[-1] == pytest.approx(g.v_B0 / g.gamma, rel=1e-4) and abs(dth[-1]) < 1e-4
