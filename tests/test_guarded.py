"""Tests for mmsim.guarded: the workspace is held at every physics step under faults (closed loop, property
based), and each of its pieces on its own: the CBF safety filter and its QP, the reference governor, the
separation regulation, the joint-limit slow-down. And the failure it fixes is real: the paper's controller
leaves the workspace on base_stuck and u_turn, the guarded one does not and completes the path.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.control.guarded import GuardedController
from mmsim.control.paper import HEADING_FADE_M
from mmsim.control.paper import THETA_BD_RATE_EPS_M, PaperController
from mmsim.paths import Arc, Line, Polyline
from mmsim.sim.runner import Runner
from mmsim.scenario.types import BaseHold, Gains, Guard, OdometryNoise, Push, Scenario, Start, Workspace
from mmsim.scenario.loader import load_scenario, with_overrides

from conftest import random_arm_q, random_base_pose
from support import HOME_Q, HOME_WRIST, coordination, make_setup, observe, telemetry

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
CTRL_DT = 0.01  # [s]
N_STATES = 3000
QP_TOL = 1e-12  # [m/s] constraint residuals and optimality of the projection, per m/s of correction
# The projection's 2x2 solve loses about eps / (1 - (n.m)^2) when the two normals are close to parallel
# (the wrist at shoulder height). Random QP states keep 1 - (n.m)^2 >= this; the wrist's own states do
# (|e_z| / |e| >= 0.3 on every shipped path), and the exactly parallel case has its own test.
QP_MIN_CONDITION = 0.01
FD_STEP_S = 1e-6  # [s] finite-difference step of the barrier rates
BARRIER_FD_TOL = 1e-4  # [m^2/s] O(FD_STEP |e_ddot| |e|) and round-off eps |e|^2 / FD_STEP
SPEED_TOL = 1e-12  # [rad/s]
STALL_SHARE = 0.9  # share of the hold (after its transient) during which the gripper reference stands still
STALL_RATE = 1e-3  # [path units/s] "stands still": below this s_A_dot
HOLD_TRANSIENT_S = 2.0  # [s] the reference decelerates over this after the hold begins
RESUME_TRANSIENT_S = 1.0  # [s] and accelerates back over this after it ends
RESUMED_REL_TOL = 0.05  # s_A_dot after the hold against the ungoverned eq. (9) rate
COMPASS_RAD = tuple(k * math.pi / 4 for k in range(-3, 5))


def _guarded(robot, path=None, guard: Guard | None = None, gains: Gains | None = None) -> GuardedController:
    return GuardedController(make_setup(robot, path, gains=gains, guard=guard))


def _reference_rate(ctl, S_AB: float, pe: np.ndarray, x_B: float = 0.0, y_B: float = 0.0) -> float:
    """The gripper reference's rate at rho_A = 0 with the path evaluated as pe (rows r_Ad, r_Ad')."""
    c = coordination(S_AB=S_AB, speed_A=math.hypot(pe[1, 0], pe[1, 1]), x_B=x_B, y_B=y_B,
                     x_Ad=pe[0, 0], y_Ad=pe[0, 1], z_Ad=pe[0, 2], dp_A=pe[1, 0], dq_A=pe[1, 1], dh_A=pe[1, 2])
    rate = ctl.reference_law.gripper_rate(c)
    return ctl.governor.limit(c, rate)[0] if ctl.governor is not None else rate


@functools.cache
def _run(name: str, controller: str, duration: float | None = None):
    """One closed-loop run of a shipped scenario (cached: several tests read the same run)."""
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    if duration is not None:
        sc = with_overrides(sc, duration=duration)
    return sc, Runner(sc, controller=controller).run()


def _assert_workspace_held(result) -> None:
    assert result.fault is None
    assert result.P_step.size > 0 and np.all(np.isfinite(result.P_step))  # a NaN would escape `violations`
    assert result.violations == 0
    assert np.all((result.P_step >= result.P_min) & (result.P_step <= result.P_max))


# --- closed loop under faults (property based) -----------------------------------------------------


@st.composite
def _fault_scenarios(draw) -> Scenario:
    """A path starting near the home wrist (line, arc or polyline, 1-3 m, any heading), a start offset of
    the base, and up to three faults: a base hold, a push on the base, odometry noise."""
    x0 = HOME_WRIST[0] + draw(st.floats(-0.03, 0.03))
    y0 = HOME_WRIST[1] + draw(st.floats(-0.03, 0.03))
    z0 = draw(st.floats(0.9, 1.0))
    # A compass direction plus a jitter: 30 examples reach every direction, the backward ones included.
    heading = draw(st.sampled_from(COMPASS_RAD)) + draw(st.floats(-math.pi / 8, math.pi / 8))
    length = draw(st.floats(1.0, 3.0))
    kind = draw(st.sampled_from(["line", "arc", "polyline"]))
    if kind == "line":
        path = Line((x0, y0, z0), (x0 + length * math.cos(heading), y0 + length * math.sin(heading), z0))
    elif kind == "arc":
        radius = draw(st.floats(0.5, 2.0))
        side = draw(st.sampled_from([1.0, -1.0]))  # +1: counter-clockwise, centre to the left
        to_centre = heading + side * math.pi / 2
        cx, cy = x0 + radius * math.cos(to_centre), y0 + radius * math.sin(to_centre)
        path = Arc((cx, cy), radius, math.atan2(y0 - cy, x0 - cx), side * length / radius, z0)
    else:
        turn = draw(st.floats(0.3, 2.6)) * draw(st.sampled_from([1.0, -1.0]))
        first = draw(st.floats(0.3, 0.7)) * length
        w1 = (x0 + first * math.cos(heading), y0 + first * math.sin(heading), z0)
        second = length - first
        w2 = (w1[0] + second * math.cos(heading + turn), w1[1] + second * math.sin(heading + turn), z0)
        path = Polyline(((x0, y0, z0), w1, w2), 0.1)
    base = (draw(st.floats(-0.15, 0.15)), draw(st.floats(-0.15, 0.15)), math.radians(draw(st.floats(-15.0, 15.0))))
    faults = []
    if draw(st.booleans()):
        t0 = draw(st.floats(0.0, 15.0))
        faults.append(BaseHold(t0, t0 + draw(st.floats(1.0, 8.0))))
    if draw(st.booleans()):
        t0, force, angle = draw(st.floats(0.0, 20.0)), draw(st.floats(0.0, 300.0)), draw(st.floats(-math.pi, math.pi))
        push = (force * math.cos(angle), force * math.sin(angle), 0.0)
        faults.append(Push(t0, t0 + draw(st.floats(0.05, 0.5)), "base", push))
    if draw(st.booleans()):
        faults.append(OdometryNoise(0.0, 1000.0, sigma_xy=draw(st.floats(0.0, 0.01)),
                                    sigma_yaw=math.radians(draw(st.floats(0.0, 0.5)))))
    return Scenario(name=f"random_{kind}", source="", path=path, duration=25.0, seed=draw(st.integers(0, 2**16)),
                    start=Start(base_pose=base), disturbances=tuple(faults))


@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenario=_fault_scenarios())
@example(scenario=Scenario(  # a path straight back over the base, held while it passes, then pushed
    name="back_over_the_base", source="", duration=25.0, seed=1,
    path=Line((0.55, -0.15, 0.95), (-2.0, -0.25, 0.95)), start=Start(base_pose=(0.1, -0.1, math.radians(12.0))),
    disturbances=(BaseHold(3.0, 10.0), Push(12.0, 12.5, "base", (-300.0, 0.0, 0.0)),
                  OdometryNoise(0.0, 1000.0, sigma_xy=0.01, sigma_yaw=math.radians(0.5)))))
@example(scenario=Scenario(  # a hairpin: out 1.5 m, turn 150 degrees, back 1.5 m; held in the turn
    name="hairpin", source="", duration=25.0, seed=2,
    path=Polyline(((0.55, -0.15, 0.95), (2.05, -0.15, 0.95), (0.75, 0.6, 0.95)), 0.1),
    start=Start(base_pose=(-0.15, 0.15, math.radians(-15.0))),
    disturbances=(BaseHold(8.0, 14.0), Push(15.0, 15.5, "base", (0.0, 300.0, 0.0)))))
def test_workspace_holds_under_random_paths_and_faults(scenario):
    runner = Runner(scenario, controller="guarded")
    result = runner.run()
    _assert_workspace_held(result)
    # The controller itself keeps the arm's joint speed limits: the runner never had to clip j1..j3.
    assert result.clipped["j1"] == result.clipped["j2"] == result.clipped["j3"] == 0
    for i, name in enumerate(("qd1", "qd2", "qd3")):
        assert np.max(np.abs(result.telemetry[name])) <= runner.parts.robot.ctrl_max[3 + i] + SPEED_TOL


# --- the gripper reference waits for a held base ---------------------------------------------------


def test_base_hold_stalls_the_gripper_reference_and_it_resumes():
    sc, r = _run("base_stuck", "guarded")
    (hold,) = [d for d in sc.disturbances if isinstance(d, BaseHold)]
    tm, t, g = r.telemetry, r.t, sc.gains
    held = (t >= hold.start + HOLD_TRANSIENT_S) & (t < hold.end)
    assert np.mean(np.abs(tm["s_A_dot"][held]) < STALL_RATE) >= STALL_SHARE
    assert np.all(tm["governor_active"][held] == 1.0)
    # After the hold: back at the paper's rate S_AB c_A exp(-alpha_A rho_A) v_A0 / |r_A'| (|r_A'| = 1, a line).
    after = (t >= hold.end + RESUME_TRANSIENT_S) & (tm["s_A"] < r.path_s_end)
    nominal = tm["S_AB"] * g.c_A_value * np.exp(-g.alpha_A * tm["rho_A"]) * g.v_A0
    np.testing.assert_allclose(tm["s_A_dot"][after], nominal[after], rtol=RESUMED_REL_TOL)
    assert np.min(tm["s_A_dot"][after]) > 0.9 * g.v_A0
    assert r.completed and r.completed_at > hold.end


def test_gripper_reference_never_runs_backwards(robot):
    """Inside R_min with the gripper reference heading at the base's, the corrected S_AB is negative: the
    paper's reference runs backwards along its path (the printed livelock, docs/paper.md section 4); the guarded
    one waits (S_AB taken as 0)."""
    pe = np.array([[*HOME_WRIST], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    S_AB = -0.4
    assert _reference_rate(_guarded(robot), S_AB, pe) == 0.0
    assert _reference_rate(PaperController(make_setup(robot)), S_AB, pe) < 0.0


def test_heading_loop_fades_out_at_the_base_reference(robot):
    """omega_B = fade (k_B dtheta_B + theta_Bd_dot), fade = rho_B^2 / (rho_B^2 + HEADING_FADE_M^2): with the
    base on its (still) reference the direction to it is meaningless and the base does not spin."""
    g = Gains()
    for rho_B in (1e-5, 1e-4, 1e-3, 0.01, 0.1, 1.0):
        ctl = _guarded(robot)
        dx, dy = rho_B * math.cos(0.6), rho_B * math.sin(0.6)  # 0.6 rad to the left of the heading
        ctl.base_law.reset(0.0)
        v, omega, _, dtheta = ctl.base_law.command(coordination(x_Bd=dx, y_Bd=dy, rho_B=rho_B), 0.0, 0.0)
        fade = rho_B**2 / (rho_B**2 + HEADING_FADE_M**2)
        theta_Bd_dot = dy * v / (rho_B**2 + THETA_BD_RATE_EPS_M**2)  # reference still, base moving at v
        assert dtheta == pytest.approx(0.6, abs=1e-12)
        assert omega == pytest.approx(fade * (g.k_B * 0.6 + theta_Bd_dot), rel=1e-12, abs=1e-15)
    assert abs(omega) > 0.5 * g.k_B * 0.6  # far from the reference the heading loop is the paper's


def test_base_reverses_toward_a_reference_behind_it(robot):
    """The base reference behind the base, the gripper path ahead: the guarded base backs up facing the
    path instead of turning round (joint 1 cannot reach behind the base); the paper's base turns."""
    wrist = kin.wrist_in_world(robot.geometry, np.zeros(3), HOME_Q)
    path = Line(tuple(wrist), (wrist[0] + 3.0, wrist[1], wrist[2]))
    obs = observe(np.zeros(3), HOME_Q)
    heading_error = {}
    for cls in (GuardedController, PaperController):
        ctl = cls(make_setup(robot, path, start=Start(base_reference=(-0.3, 0.02))))
        ctl.reset(obs)
        for _ in range(20):  # the robot is still: 0.2 s of commands
            tick = ctl.step(obs)
            assert tick.command.v_B < 0.0
        heading_error["guarded" if cls is GuardedController else "paper"] = telemetry(ctl, tick)["dtheta_B"]
    # The reference is 0.067 rad off straight behind: the guarded base steers its back onto it.
    assert abs(heading_error["guarded"]) < 0.1 and abs(heading_error["paper"]) > 0.5 * math.pi + 0.3


# --- the filter in closed loop: the reference out of reach -----------------------------------------


OUT_OF_REACH = {
    # The path starts 1.08 m from the shoulder (beyond P_max) and runs away: pulled out against the shell.
    "start_beyond_P_max": ((1.0, -0.15, 0.95), (4.0, -0.15, 0.95)),
    # The path starts 0.40 m from the shoulder, 0.14 m from axis 1, and runs behind the base: pulled in.
    "start_inside_P_min": ((0.1, -0.1, 0.95), (-2.9, -0.1, 0.95)),
}
SETTLE_ON_SHELL_M = 2e-3  # [m] the wrist comes to rest this close to the filter's boundary
SHELL_OVERSHOOT_M = 1e-3  # [m] and overshoots it by less than this (servo lag, sampling)


@pytest.mark.parametrize("ends", OUT_OF_REACH.values(), ids=OUT_OF_REACH.keys())
def test_filter_holds_the_wrist_on_the_shell_when_the_reference_is_out_of_reach(ends, robot):
    """The base held for the whole run and the gripper reference out of reach: the wrist is pulled to the
    filter's boundary (P_max - margin outside, P_min + margin or the cylinder inside) and stops there; the
    paper's controller, with the same start, leaves the workspace."""
    sc = Scenario(name="out_of_reach", source="", path=Line(*ends), duration=6.0,
                  disturbances=(BaseHold(0.0, 1000.0),))
    runner = Runner(sc, controller="guarded")
    r = runner.run()
    _assert_workspace_held(r)
    b = runner.parts.controller.bounds
    if ends == OUT_OF_REACH["start_beyond_P_max"]:
        assert b.P_out - SETTLE_ON_SHELL_M <= np.max(r.P_step) <= b.P_out + SHELL_OVERSHOOT_M
    else:
        assert np.min(r.P_step) >= b.P_in - SHELL_OVERSHOOT_M
        assert np.min(r.horizontal_step) >= b.r_cyl - SHELL_OVERSHOOT_M
        assert min(np.min(r.P_step) - b.P_in, np.min(r.horizontal_step) - b.r_cyl) <= SETTLE_ON_SHELL_M
    assert np.any(r.telemetry["guard_active"] == 1.0)
    assert Runner(sc, controller="paper").run().violations > 0


# --- the reference governor ------------------------------------------------------------------------


def test_governor_bound_keeps_the_reference_barriers(robot, rng):
    """At s_A_dot = bound the reference's barrier rates (shoulder taken still) are >= -kappa h for the
    outer shell, the inner shell and the cylinder, and one of them is tight."""
    ctl = _guarded(robot)
    kappa, zs, b = Guard().kappa, robot.geometry.shoulder_height_m, ctl.bounds
    for _ in range(N_STATES):
        x_B, y_B = rng.uniform(-3, 3, 2)
        direction = rng.normal(size=3)
        e = rng.uniform(0.25, 0.95) * direction / np.linalg.norm(direction)  # inside and outside the shell
        d = np.r_[rng.normal(size=2), 0.3 * rng.normal()]
        c = coordination(x_B=x_B, y_B=y_B, x_Ad=x_B + e[0], y_Ad=y_B + e[1], z_Ad=zs + e[2],
                         dp_A=d[0], dq_A=d[1], dh_A=d[2])
        bound = ctl.governor.bound(c)
        assert 0.0 <= bound < math.inf
        g, gh = e @ d, e[:2] @ d[:2]
        h = np.array([b.P_out**2 - e @ e, e @ e - b.P_in**2, e[:2] @ e[:2] - b.r_cyl**2])
        grad = np.array([-2 * g, 2 * g, 2 * gh])  # dh/ds
        slack = grad * bound + kappa * np.maximum(h, 0.0)
        assert np.all(slack >= -1e-12 * (1.0 + bound))
        assert np.min(slack) <= 1e-9 * (1.0 + bound)


PATHS_FROM_HOME = {
    "outward": (HOME_WRIST[0] + 3.0, HOME_WRIST[1]),
    "over_the_base": (HOME_WRIST[0] - 3.0, HOME_WRIST[1]),
}


@pytest.mark.parametrize("end", PATHS_FROM_HOME.values(), ids=PATHS_FROM_HOME.keys())
def test_governor_stops_the_reference_at_the_shell_of_a_still_shoulder(robot, end):
    """The base never moves: the gripper reference advances by min(eq. 9, governor) and comes to rest at
    the shell's boundary (outer when running away, inner when running over the base), never beyond."""
    path = Line(HOME_WRIST, (end[0], end[1], HOME_WRIST[2]))
    ctl = _guarded(robot, path)
    zs = robot.geometry.shoulder_height_m
    pe = np.zeros((3, 3))
    s, dist, horiz = 0.0, [], []
    for _ in range(3000):
        path.eval_into(s, pe)
        e = pe[0] - np.array([0.0, 0.0, zs])
        dist.append(np.linalg.norm(e))
        horiz.append(math.hypot(e[0], e[1]))
        s = s + CTRL_DT * _reference_rate(ctl, 1.0, pe)
    dist, horiz = np.array(dist), np.array(horiz)
    b = ctl.bounds
    assert np.all(dist <= b.P_out) and np.all(dist >= b.P_in) and np.all(horiz >= b.r_cyl)
    boundary = b.P_out if end[0] > 0 else b.P_in
    assert dist[-1] == pytest.approx(boundary, abs=1e-3)
    assert s < path.s_end


# --- the separation regulation ---------------------------------------------------------------------


def test_separation_is_regulated_toward_R_d_in_both_directions(robot):
    """s_B_dot = clip(v_A / v_B0 + (rho_r - R_d) / w, +-phi_max) c_B exp(-alpha_B rho_B), S_BA unused."""
    g, gd = Gains(), Guard()
    ctl = _guarded(robot)
    R_d = 0.5 * (g.R_min + g.R_max)
    rho_B = 0.07
    law = ctl.reference_law
    scale = g.c_B_value * math.exp(-g.alpha_B * rho_B)

    def rate(S_BA, rho_r, v_A):  # the base reference's rate, the gripper reference moving at v_A along it
        c = coordination(S_BA=S_BA, rho_B=rho_B, rho_r=rho_r, dp_A=1.0, dp_B=g.v_B0)
        return law.base_rate(c, v_A)

    rho_r = np.linspace(0.1, 1.2, 1101)
    for v_A in (0.0, 0.1, -0.1):
        rates = np.array([rate(7.0, r, v_A) for r in rho_r])
        assert np.all(np.diff(rates) >= 0.0)
        assert np.max(np.abs(rates)) == pytest.approx(gd.phi_max * scale, rel=1e-12)  # saturates
        expected = np.clip(v_A / g.v_B0 + (rho_r - R_d) / gd.phi_width, -gd.phi_max, gd.phi_max) * scale
        np.testing.assert_allclose(rates, expected, atol=1e-15)
        for S_BA in (-2.0, 0.0, 1.0):
            assert rate(S_BA, 0.7, v_A) == rate(7.0, 0.7, v_A)
    # Without feed-forward the base reference backs off inside R_d and closes in beyond it.
    assert rate(1.0, R_d, 0.0) == 0.0
    assert rate(1.0, R_d - 0.05, 0.0) < 0.0
    assert rate(1.0, R_d + 0.05, 0.0) > 0.0


# --- the failure is real: paper mode leaves the workspace, guarded mode holds it -------------------


def test_paper_controller_leaves_the_workspace_when_the_base_is_held():
    """docs/paper.md section 4: with the base held (10-18 s) the paper's gripper reference does not wait, and the
    arm is stretched beyond P_max; the guarded controller holds the workspace and completes after the hold."""
    _, paper = _run("base_stuck", "paper", duration=25.0)
    assert paper.violations > 0 and np.max(paper.P_step) > paper.P_max
    sc, guarded = _run("base_stuck", "guarded")
    _assert_workspace_held(guarded)
    (hold,) = [d for d in sc.disturbances if isinstance(d, BaseHold)]
    assert guarded.completed and guarded.completed_at > hold.end
    # During the hold the paper's reference moved on by more than the guarded one.
    def advance(r):
        k0, k1 = np.searchsorted(r.t, [hold.start, hold.end])
        return r.telemetry["s_A"][k1] - r.telemetry["s_A"][k0]
    assert advance(paper) > 3.0 * advance(guarded)


def test_paper_controller_leaves_the_workspace_on_the_u_turn():
    """docs/paper.md section 4: on a U-turn the coordination of the reference points alone lets the wrist come too
    close to the shoulder (below P_min); the guarded controller holds the workspace, completes the path,
    and keeps the reference points' separation in [R_min, R_max]."""
    _, paper = _run("u_turn", "paper", duration=25.0)
    assert paper.violations > 0 and np.min(paper.P_step) < paper.P_min
    sc, guarded = _run("u_turn", "guarded")
    _assert_workspace_held(guarded)
    assert guarded.completed
    settled = guarded.t > 5.0
    rho_r = guarded.telemetry["rho_r"][settled]
    assert np.all((rho_r >= sc.gains.R_min) & (rho_r <= sc.gains.R_max))
    assert np.min(paper.telemetry["rho_r"][paper.t > 5.0]) < sc.gains.R_min
