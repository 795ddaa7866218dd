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
from mmsim.control.guard import JOINT_STOP_RAD, project_shell_cylinder
from mmsim.control.guarded import HEADING_FADE_M, GuardedController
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
        assert np.max(np.abs(result.telemetry[name])) <= runner.robot.ctrl_max[3 + i] + SPEED_TOL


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


# --- the safety filter's QP ------------------------------------------------------------------------


def _qp_state(rng, generic_m: bool):
    """A random QP of the filter: unit n, unit horizontal m (the horizontal direction of the same e, or any
    when generic_m), lo <= hi, c, and u; resampled until 1 - (n.m)^2 >= QP_MIN_CONDITION."""
    while True:
        e = rng.normal(size=3)
        n = e / np.linalg.norm(e)
        if generic_m:
            a = rng.uniform(-math.pi, math.pi)
            m = np.array([math.cos(a), math.sin(a), 0.0])
        else:
            m = np.array([e[0], e[1], 0.0]) / math.hypot(e[0], e[1])
        if 1.0 - (n @ m) ** 2 >= QP_MIN_CONDITION:
            lo = rng.normal()
            return n, m, lo, lo + abs(rng.normal()), rng.normal(), 2.0 * rng.normal(size=3)


def _qp_by_enumeration(u, n, m, lo, hi, c):
    """argmin |v - u| over {lo <= n.v <= hi, m.v >= c}: the best feasible projection of u onto the affine
    hull of each candidate active set (none, each plane, each shell plane with the cylinder plane)."""
    cands = [u] + [u + (b - a @ u) * a for a, b in ((n, lo), (n, hi), (m, c))]
    for b in (lo, hi):
        A = np.stack([n, m])
        cands.append(u + A.T @ np.linalg.solve(A @ A.T, np.array([b, c]) - A @ u))
    feasible = [v for v in cands if lo - QP_TOL <= n @ v <= hi + QP_TOL and m @ v >= c - QP_TOL]
    return min(feasible, key=lambda v: np.linalg.norm(v - u))


@pytest.mark.parametrize("generic_m", [False, True], ids=["m_from_e", "any_horizontal_m"])
def test_projection_meets_its_constraints_and_is_the_closest_point(rng, generic_m):
    changed = 0
    for _ in range(N_STATES):
        n, m, lo, hi, c, u = _qp_state(rng, generic_m)
        v = np.array(project_shell_cylinder(*u, *n, lo, hi, m[0], m[1], c))
        tol = QP_TOL * (1.0 + np.linalg.norm(v - u))  # round-off grows with the size of the correction
        assert lo - tol <= n @ v <= hi + tol
        assert m @ v >= c - tol
        best = _qp_by_enumeration(u, n, m, lo, hi, c)
        assert np.linalg.norm(v - u) <= np.linalg.norm(best - u) + tol
        # KKT: v - u = a n + b m with b >= 0 (only if m.v = c), a >= 0 only at lo and a <= 0 only at hi.
        (a, b), *_ = np.linalg.lstsq(np.stack([n, m], axis=1), v - u, rcond=None)
        np.testing.assert_allclose(a * n + b * m, v - u, atol=tol)
        assert b >= -tol and (b <= tol or abs(m @ v - c) <= tol)
        assert (abs(a) <= tol) or (a > 0 and abs(n @ v - lo) <= tol) or (a < 0 and abs(n @ v - hi) <= tol)
        changed += np.any(v != u)
    assert changed > N_STATES // 4  # many states needed a correction: the checks are not vacuous


def test_projection_leaves_a_feasible_command_unchanged(rng):
    kept = 0
    for _ in range(N_STATES):
        n, m, lo, hi, c, u = _qp_state(rng, False)
        if lo <= n @ u <= hi and m @ u >= c:
            assert project_shell_cylinder(*u, *n, lo, hi, m[0], m[1], c) == tuple(u)
            kept += 1
    assert kept > N_STATES // 20


def test_projection_with_parallel_normals(rng):
    """The wrist at shoulder height: n = m, the constraints combine to max(lo, c) <= n.v <= hi."""
    for _ in range(N_STATES):
        a = rng.uniform(-math.pi, math.pi)
        n = np.array([math.cos(a), math.sin(a), 0.0])
        lo = rng.normal()
        hi = lo + abs(rng.normal())
        c = rng.uniform(lo - 1.0, hi)  # feasible
        u = 2.0 * rng.normal(size=3)
        v = np.array(project_shell_cylinder(*u, *n, lo, hi, n[0], n[1], c))
        target = min(hi, max(lo, c, n @ u))
        np.testing.assert_allclose(v, u + (target - n @ u) * n, atol=QP_TOL)


# --- the safety filter in the robot's kinematics ---------------------------------------------------


def _safe_states(robot, rng, n):
    """(base pose, arm q): regular, the wrist inside the filter's shell and outside its cylinder."""
    g, ws, guard = robot.geometry, Workspace(), Guard()
    r_cyl = wsp.shoulder_singularity_radius(g, ws.shoulder_margin + guard.margin)
    out = []
    for base, q in zip(random_base_pose(rng, 8 * n), random_arm_q(rng, robot, 8 * n), strict=True):
        e = kin.wrist_in_shoulder(g, q)
        if (min(kin.singularity_measures(g, q)) > 0.05 and math.hypot(e[0], e[1]) > r_cyl
                and ws.P_min + guard.margin < np.linalg.norm(e) < ws.P_max - guard.margin):
            out.append((base, q))
    assert len(out) >= n
    return out[:n]


def _barriers(geom, base, q, P_out, P_in, r_cyl):
    """(h_out, h_in, h_cyl) of the actual wrist around the actual shoulder [m^2], from forward kinematics."""
    e = kin.wrist_in_world(geom, base, q) - kin.shoulder_in_world(geom, base)
    e2 = e @ e
    return np.array([P_out**2 - e2, e2 - P_in**2, e[0] ** 2 + e[1] ** 2 - r_cyl**2])


@pytest.mark.parametrize("base_moves", [True, False], ids=["base_as_commanded", "base_held"])
def test_filtered_command_keeps_every_barrier_rate(robot, rng, base_moves):
    """h_dot >= -kappa h for the shell's both sides and the shoulder cylinder, with h_dot taken by finite
    differences of the forward kinematics after q_dot = J^-1 (u - F) (eq. 4): whether the base moves as
    commanded or a safety behaviour holds it (the filter's claim: n . e_dot = n . (u - s_dot) either way)."""
    g = robot.geometry
    ctl = _guarded(robot)
    kappa, b = Guard().kappa, ctl.bounds
    (stage,) = ctl.task_stages
    unfiltered_violations = 0
    states = _safe_states(robot, rng, 500)
    for base, q in states:
        v_B, omega_B = rng.uniform(-0.6, 0.6), rng.uniform(-1.0, 1.0)
        wrist = kin.wrist_in_world(g, base, q)
        u_nom = rng.normal(size=3) * 0.6
        h0 = _barriers(g, base, q, b.P_out, b.P_in, b.r_cyl)
        base_dot = np.array(kin.unicycle_to_planar(base[2], v_B, omega_B)) if base_moves else np.zeros(3)
        rates = {}
        for label, filtered in (("filtered", True), ("nominal", False)):
            u = u_nom.copy()
            if filtered:
                c = coordination(x_B=base[0], y_B=base[1], theta_B=base[2], x_A=wrist[0], y_A=wrist[1], z_A=wrist[2])
                u = np.array(stage.apply(c, tuple(u), v_B, omega_B)[0])
            q_dot = kin.arm_joint_velocities(g, base[2], q, u, v_B, omega_B)
            q1 = q.copy()
            q1[:3] += FD_STEP_S * q_dot
            h1 = _barriers(g, base + FD_STEP_S * base_dot, q1, b.P_out, b.P_in, b.r_cyl)
            rates[label] = (h1 - h0) / FD_STEP_S
        assert np.all(rates["filtered"] >= -kappa * h0 - BARRIER_FD_TOL), (base, q, rates, h0)
        unfiltered_violations += np.any(rates["nominal"] < -kappa * h0 - BARRIER_FD_TOL)
    assert unfiltered_violations > len(states) // 10


def _filter_rates(sc, r, geometry):
    """Per tick: the slowest barrier rate margin kappa h / (2|e|) [m/s] (outer, inner, cylinder) and the
    largest radial speed the unfiltered command and the base can have, |u_nom| + |v_B| [m/s]."""
    tm, guard, ws = r.telemetry, sc.guard, sc.workspace
    P_out, P_in = ws.P_max - guard.margin, ws.P_min + guard.margin
    r_cyl = wsp.shoulder_singularity_radius(geometry, ws.shoulder_margin + guard.margin)
    ex, ey = tm["x_A"] - r.base_pose[:, 0], tm["y_A"] - r.base_pose[:, 1]
    ez = tm["z_A"] - geometry.shoulder_height_m
    e, eh = np.sqrt(ex**2 + ey**2 + ez**2), np.hypot(ex, ey)
    k = guard.kappa
    margin = np.minimum.reduce([k * (P_out**2 - e**2) / (2 * e), k * (e**2 - P_in**2) / (2 * e),
                                k * (eh**2 - r_cyl**2) / (2 * eh)])
    u_nom = sc.gains.k_A * np.sqrt((tm["x_Ad"] - tm["x_A"]) ** 2 + (tm["y_Ad"] - tm["y_A"]) ** 2
                                   + (tm["z_Ad"] - tm["z_A"]) ** 2)
    return margin, u_nom + np.abs(tm["v_B"])


@pytest.mark.parametrize("name", ["start_offset", "line", "base_stuck"])
def test_filter_acts_only_near_the_shell(robot, name):
    """guard_radial_mps != 0 only where the barrier's allowed radial rate kappa h / (2|e|) is below what the
    command can ask (|u_nom| + |v_B|): near the shell. start_offset starts 0.4 m off and does get filtered;
    line and base_stuck stay far from the shell (the governor keeps the reference in) and never do."""
    sc, r = _run(name, "guarded")
    radial = r.telemetry["guard_radial_mps"]
    active = radial != 0.0
    margin, demand = _filter_rates(sc, r, robot.geometry)
    assert np.all(margin[active] < demand[active])
    assert np.all((r.telemetry["guard_active"] == 1.0) == active)
    if name == "start_offset":
        assert active.sum() > 10 and np.all(radial[active] < 0.0)  # pulled in from the outer shell
    else:
        assert not active.any()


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
    b = runner.controller.bounds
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


# --- the joint-limit slow-down and the speed limits ------------------------------------------------


def _stops(ctl) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q_lo, q_hi, q_dot_max) of joints 1-3 as arrays: the stops JOINT_STOP_RAD inside the limits [rad]
    and the speed limits [rad/s]."""
    (lim,) = ctl.joint_stages
    return np.asarray(lim.q_lo, dtype=float), np.asarray(lim.q_hi, dtype=float), np.asarray(lim.q_dot_max, dtype=float)


def _limit(ctl, q3: np.ndarray, qd: np.ndarray) -> np.ndarray:
    (lim,) = ctl.joint_stages
    return np.array(lim.apply(None, observe(np.zeros(3), np.r_[q3, 0.0, 0.0, 0.0]), tuple(qd), 0.0, 0.0)[0])


def test_limit_arm_slows_toward_a_limit_and_keeps_the_direction(robot, rng):
    ctl = _guarded(robot)
    q_lo, q_hi, vmax = _stops(ctl)
    np.testing.assert_array_equal(q_lo, np.array(robot.geometry.q_min[:3]) + JOINT_STOP_RAD)
    np.testing.assert_array_equal(q_hi, np.array(robot.geometry.q_max[:3]) - JOINT_STOP_RAD)
    np.testing.assert_array_equal(vmax, robot.ctrl_max[3:6])
    margin = Guard().joint_limit_margin
    toward_limited = 0
    for _ in range(N_STATES):
        # Each joint anywhere in its range, or within 1.5 margins of a stop (sometimes past it).
        near_hi = q_hi - rng.uniform(-0.01, 1.5 * margin, 3)
        near_lo = q_lo + rng.uniform(-0.01, 1.5 * margin, 3)
        anywhere = rng.uniform(q_lo, q_hi)
        pick = rng.integers(0, 3, 3)
        q = np.choose(pick, [anywhere, near_hi, near_lo])
        qd = rng.uniform(-2.0, 2.0, 3)
        out = _limit(ctl, q, qd)
        scale = np.max(np.abs(out) / np.abs(qd))
        np.testing.assert_allclose(out, scale * qd, atol=SPEED_TOL)  # one factor for all: direction kept
        assert 0.0 <= scale <= 1.0  # never pushes away from a limit, never speeds up
        assert np.all(np.abs(out) <= vmax + SPEED_TOL)
        room = np.where(qd > 0, q_hi - q, q - q_lo)  # to the stop the joint moves toward
        near = room < margin
        assert np.all(np.abs(out[near]) <= vmax[near] * np.maximum(room[near], 0.0) / margin + SPEED_TOL)
        # The largest factor that meets both limits: no joint is slowed more than needed.
        allowed = np.where(near, vmax * np.maximum(room, 0.0) / margin, vmax)
        assert scale == pytest.approx(min(1.0, np.min(allowed / np.abs(qd))), abs=1e-12)
        toward_limited += np.any(near & (np.abs(qd) * scale < np.abs(qd)))
    assert toward_limited > N_STATES // 10


@pytest.mark.parametrize("joint", [0, 1, 2], ids=["j1", "j2", "j3"])
def test_limit_arm_leaves_motion_away_from_a_limit_untouched(robot, joint):
    ctl = _guarded(robot)
    q_lo, q_hi, vmax = _stops(ctl)
    margin = Guard().joint_limit_margin
    for at_upper in (True, False):
        q = 0.5 * (q_lo + q_hi)
        q[joint] = q_hi[joint] - 0.01 if at_upper else q_lo[joint] + 0.01
        qd = np.array([0.4, -0.3, 0.2])
        qd[joint] = -0.9 if at_upper else 0.9  # away from the near stop, within the speed limit
        np.testing.assert_array_equal(_limit(ctl, q, qd), qd)
        qd[joint] = -qd[joint]  # toward it: at most vmax * room / margin, every joint scaled alike
        out = _limit(ctl, q, qd)
        assert abs(out[joint]) == pytest.approx(vmax[joint] * 0.01 / margin, rel=1e-9)
        np.testing.assert_allclose(out, qd * out[joint] / qd[joint], rtol=1e-12)


def test_limit_arm_brings_a_joint_to_rest_at_its_stop(robot):
    """Commanded at full speed toward its limit, joint 1 slows inside the margin and stops short of the
    limit by JOINT_STOP_RAD, never beyond."""
    ctl = _guarded(robot)
    _, q_hi, vmax = _stops(ctl)
    q = np.array([q_hi[0] - 0.5, 0.3, -2.5])
    speeds = []
    for _ in range(400):
        out = _limit(ctl, q, np.array([5.0, 0.0, 0.0]))
        q = q + CTRL_DT * out
        speeds.append(out[0])
        assert q[0] <= robot.geometry.q_max[0] - JOINT_STOP_RAD
    speeds = np.array(speeds)
    assert speeds[0] == pytest.approx(vmax[0])
    assert np.all(np.diff(speeds) <= 0.0) and speeds[-1] < 1e-6
    assert q[0] == pytest.approx(robot.geometry.q_max[0] - JOINT_STOP_RAD, abs=1e-6)


def test_limit_arm_with_zero_margin_stops_a_joint_past_its_stop(robot):
    ctl = _guarded(robot, guard=Guard(joint_limit_margin=0.0))
    q_lo, q_hi, _ = _stops(ctl)
    q = 0.5 * (q_lo + q_hi)
    q[0] = q_hi[0] + 0.005  # joint 1 past its stop (still inside its limit)
    out = _limit(ctl, q, np.array([0.5, 0.2, 0.1]))
    assert out[0] == 0.0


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
