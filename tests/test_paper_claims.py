"""Every claim of the paper, checked in closed loop on the simulated telemetry (docs/paper.md, section 4),
and every erratum's effect (docs/paper.md, section 3). Where a claim is false, the test pins the
counterexample; where it holds, the test is two-sided, so that a controller that stopped matching the
equations (a calibration dropped, the exponential dropped, cos(dtheta_B) dropped) fails it."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from mmsim.control.coordinated import CoordinatedController, Errata
from mmsim.control.paper import PaperBaseLaw, PaperController, PaperReferenceLaw
from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.scenario.types import Gains, Scenario, Start
from mmsim.paths import Arc, Line
from mmsim.sim.runner import Runner

from support import shipped_run

BENIGN = ("line", "circle", "sine", "figure_eight", "waypoints", "push", "noisy_odometry", "start_offset",
          "paper_figures")
STEADY = (12.0, 24.0)  # [s] the middle of `line`: references and robot at their steady state


def erratum(**kept) -> type:
    """The corrected controller with the given printed errors kept (Errata fields)."""
    return type("Erratum_" + "_".join(kept), (PaperController,), {"errata_kept": Errata(**kept)})


run = shipped_run  # (scenario, result), once per session


def _steady(r):
    return (r.t > STEADY[0]) & (r.t < STEADY[1])


def _root(f, lo: float = 0.0, hi: float = 2.0) -> float:
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return lo


# --- the corrections: each printed error in closed loop -------------------------------------------


def test_C1_the_printed_heading_law_leaves_the_base_turned_away():
    """omega_B = k_B dtheta_B + theta_Bd: on the circle the heading error grows to over 1 rad and the
    wrist leaves the workspace; the corrected law (theta_Bd_dot) keeps it under 0.03 rad, no violation."""
    _, printed = run("circle", erratum(heading_law=True))
    _, paper = run("circle")
    late = printed.t > 5.0
    assert np.max(np.abs(printed.telemetry["dtheta_B"][late])) > 1.0 and printed.violations > 0
    assert np.max(np.abs(paper.telemetry["dtheta_B"][paper.t > 5.0])) < 0.03 and paper.violations == 0


@pytest.mark.parametrize("kept", ["theta_Ar", "S_AB_sign"])
def test_C2_C3_the_printed_coordination_runs_the_gripper_reference_away(kept):
    """theta_Ar = atan2(p', q') or S_AB with its printed + sign, alone: on the straight bench the gripper
    reference races to the end of the path, the separation becomes the path's length, the arm is torn out
    of the workspace. (The two errors cancel on a path heading along +x: `printed` with both completes it.)"""
    sc, r = run("line", erratum(**{kept: True}))
    assert r.violations > 1000 and r.verdict.status == "violated"
    assert np.max(r.telemetry["rho_r"]) > 0.9 * sc.path.s_end
    _, both = run("line", "printed")
    assert both.violations == 0


def test_C7_without_the_arm_calibration_coordination_makes_up_for_it_with_the_separation():
    """c_A = 1 (the paper gives none): the arm's law alone would run its reference e^{-alpha_A rho_A} slow
    (7 %). In closed loop the steady rho_A still solves k_A rho = S_AB c_A e^{-alpha_A rho} v_A0, now with
    c_A = 1, and S_AB makes up the speed: the reference points settle 2 cm closer than with the calibration."""
    sc, r = run("line", erratum(calibration=True))
    g, s = sc.gains, _steady(r)
    S_AB, rho_A = float(np.mean(r.telemetry["S_AB"][s])), float(np.mean(r.telemetry["rho_A"][s]))
    assert rho_A == pytest.approx(_root(lambda x: g.k_A * x - S_AB * math.exp(-g.alpha_A * x) * g.v_A0), abs=1e-4)
    _, paper = run("line")
    separation = {k: float(np.mean(x.telemetry["rho_r"][_steady(x)])) for k, x in (("c_A = 1", r), ("paper", paper))}
    assert separation["paper"] - separation["c_A = 1"] > 0.02, separation


@pytest.mark.parametrize("name", ["circle", "sine"])
def test_the_printed_algorithm_leaves_the_workspace_on_curved_paths(name):
    _, r = run(name, "printed")
    assert r.verdict.status == "violated" and r.violations > 1000


# --- the paper's controller on benign paths --------------------------------------------------------


@pytest.mark.parametrize("name", BENIGN)
def test_the_paper_controller_holds_the_workspace_on_benign_paths(name):
    sc, r = run(name)
    assert r.violations == 0 and r.verdict.status == "ok", r.verdict
    settled = r.t > 5.0
    assert np.max(r.telemetry["rho_A"][settled]) < 0.12 and np.max(r.telemetry["rho_B"][settled]) < 0.15
    assert r.singular_ticks == 0


# --- Sec. 4.1: the base law (eqs. 10-12) and the calibration --------------------------------------


@pytest.mark.parametrize("k_B", [1.0, 2.0])
@pytest.mark.parametrize("yaw", [0.5, -0.4], ids=["left", "right"])
def test_eq_10_the_heading_error_decays_at_k_B_where_omega_is_not_saturated(k_B, yaw):
    """The base starts turned away from its reference 0.4 m ahead. In closed loop eq. (10) picks up what the
    base's servos add: with dtheta_B = theta_Bd - theta_B measured on the simulated state,
        dtheta_B_dot = -k_B dtheta_B + (omega_B - omega) - (theta_Bd_dot at the commanded velocity
                                                           - theta_Bd_dot at the actual one),
    omega the base's actual yaw rate. A log-slope of |dtheta_B| alone sits up to 11 % from k_B (the lag
    terms); fitted with them taken out, on the ticks where the command is neither ramped nor clipped, the
    rate is k_B within 2 %. (At k_B = 4 the heading loop asks 8 rad/s^2 of a base that ramps at 3.)"""
    path = Line((0.55, -0.15, 0.95), (6.0, -0.15, 0.95))
    sc = Scenario(name="heading", source="", path=path, duration=3.5, gains=Gains(k_B=k_B),
                  start=Start(base_pose=(0.0, 0.0, yaw), base_reference=(0.4, 0.0)))
    r = Runner(sc, controller="paper").run()
    tm, dt = r.telemetry, sc.rates.ctrl_dt
    pose = r.base_pose.astype(float)  # the simulated base at each tick
    ref = np.column_stack([tm["x_Bd"], tm["y_Bd"]]).astype(float)
    d = ref - pose[:, :2]
    dtheta = np.unwrap(np.arctan2(d[:, 1], d[:, 0])) - pose[:, 2]

    def rate(x):  # central differences over the ticks
        return (x[2:] - x[:-2]) / (2.0 * dt)

    mid = slice(1, -1)
    theta, v_B, omega_B = pose[mid, 2], tm["v_B"][mid].astype(float), tm["omega_B"][mid].astype(float)
    ref_v, base_v = np.column_stack([rate(ref[:, 0]), rate(ref[:, 1])]), np.column_stack([rate(pose[:, 0]),
                                                                                          rate(pose[:, 1])])
    dm, rho2 = d[mid], np.sum(d[mid] ** 2, axis=1)

    def theta_Bd_rate(vx, vy):  # (dx dy_dot - dy dx_dot) / rho_B^2 with the base moving at (vx, vy)
        return (dm[:, 0] * (ref_v[:, 1] - vy) - dm[:, 1] * (ref_v[:, 0] - vx)) / rho2

    lag = (omega_B - rate(pose[:, 2])) - (theta_Bd_rate(v_B * np.cos(theta), v_B * np.sin(theta))
                                          - theta_Bd_rate(base_v[:, 0], base_v[:, 1]))
    x = dtheta[mid]
    use = (tm["base_limited"][mid] == 0.0) & (np.abs(x) > 1e-3) & (r.t[mid] < 3.0)
    k_fit = -np.sum((rate(dtheta) - lag)[use] * x[use]) / np.sum(x[use] ** 2)
    assert use.sum() > 100 and k_fit == pytest.approx(k_B, rel=0.02)


RESTART_S = 5.0  # [s] eq. (12) restarted here, after the first transient
TIGHT_SLACK_M = 5e-4  # [m] rho_B above the restarted comparison bound (observed: none; on it to 4e-6 m)


def _sup_rate(g: Gains, tm, upto: np.ndarray) -> np.ndarray:
    """sup over [0, t] of |S_BA c_B e^{-alpha_B rho_B} v_B0| from the telemetry, per tick."""
    rate = np.abs(tm["S_BA"].astype(float)) * g.c_B_value * np.exp(-g.alpha_B * tm["rho_B"].astype(float)) * g.v_B0
    return np.maximum.accumulate(rate)[upto]


def test_eq_12_bounds_rho_B_with_the_observed_S_BA_and_the_halved_constant():
    """rho_B(t) <= e^{gamma (c dth0^2 - t)} rho_B(0) + sup|S_BA c_B e^{-alpha_B rho_B} v_B0| / gamma e^{gamma c dth0^2}
    with c = 1 / (2 k_B) (eq. 11's 1 / k_B halved: the integral of dth0^2 e^{-2 k_B t} is dth0^2 / (2 k_B))."""
    for name in ("start_offset", "line"):
        sc, r = run(name)
        g, tm = sc.gains, r.telemetry
        rho, dth0 = tm["rho_B"].astype(float), float(tm["dtheta_B"][0])
        grow = math.exp(g.gamma * dth0**2 / (2.0 * g.k_B))
        sup = _sup_rate(g, tm, slice(None))
        bound = np.exp(g.gamma * (dth0**2 / (2.0 * g.k_B) - r.t)) * rho[0] + sup / g.gamma * grow
        assert np.all(rho <= bound + 1e-6), name
        # Eq. (12) holds from any start s, and its tightest form is the comparison ODE behind it:
        # b_dot = -gamma cos^2(dtheta_B) b + |S_BA c_B e^{-alpha_B rho_B} v_B0|, b(s) = rho_B(s), the exact
        # transition |Phi| = exp(-gamma int cos^2) of eq. (11)'s first line. Started at RESTART_S, after the
        # base's ramps and servo lag (which eq. (12)'s kinematics do not have), rho_B stays below b, and on
        # the bench, where cos(theta_Bd - theta_Br) = 1, it meets it: a base slower than gamma rho_B
        # cos(dtheta_B) (a gain 10 % low: 9 mm above) fails.
        k0 = int(np.searchsorted(r.t, RESTART_S))
        a = g.gamma * np.cos(tm["dtheta_B"].astype(float)) ** 2
        rate = np.abs(tm["S_BA"].astype(float)) * g.c_B_value * np.exp(-g.alpha_B * rho) * g.v_B0
        b, decay = rho.copy(), np.exp(-a * sc.rates.ctrl_dt)
        for k in range(k0, rho.size - 1):
            b[k + 1] = decay[k] * b[k] + rate[k] * (1.0 - decay[k]) / a[k]
        assert np.max((rho - b)[k0:]) < TIGHT_SLACK_M, name
    assert np.max(np.abs(rho - b)[_steady(r)]) < TIGHT_SLACK_M  # the bench's steady lag is on the bound
    # The bound (12) itself is within 2 cm of the steady lag: not a loose one.
    assert np.min((bound - rho)[_steady(r)]) < 0.02


def _steady_rho_B(sc: Scenario, r) -> tuple[float, float]:
    """(observed steady rho_B, the equilibrium gamma rho = S_BA c_B e^{-alpha_B rho} v_B0 of eq. (12)'s ODE)."""
    g, s = sc.gains, _steady(r)
    S_BA = float(np.mean(r.telemetry["S_BA"][s]))
    eq = _root(lambda x: g.gamma * x - S_BA * g.c_B_value * math.exp(-g.alpha_B * x) * g.v_B0)
    return float(np.mean(r.telemetry["rho_B"][s])), eq


class NoExponential(PaperReferenceLaw):
    def eq7(self, phi: float, rho_B: float) -> float:
        return phi * self.c_B


class NoCos(PaperBaseLaw):
    def command(self, c, x_Bd_dot, y_Bd_dot):
        v, omega, theta_Bd, dtheta = super().command(c, x_Bd_dot, y_Bd_dot)
        return self.gains.gamma * c.rho_B, omega, theta_Bd, dtheta


def _variant(reference=PaperReferenceLaw, base=PaperBaseLaw):
    class Variant(CoordinatedController):
        def __init__(self, setup):
            g = setup.scenario.gains
            super().__init__(setup, reference_law=reference(g), base_law=base(g))
    return Variant


def test_the_steady_base_lag_is_the_equilibrium_of_eq_12s_ode_and_the_test_has_teeth():
    """On the straight bench the observed rho_B equals the root of gamma rho = S_BA c_B e^{-alpha_B rho} v_B0
    (to 0.1 mm); a base reference without c_B, or without its exponential, settles elsewhere."""
    sc, r = run("line")
    observed, eq = _steady_rho_B(sc, r)
    assert observed == pytest.approx(eq, abs=1e-4)
    uncalibrated = Runner(sc.__class__(**{**sc.__dict__, "gains": Gains(c_B=1.0)}), controller="paper").run()
    no_exp = Runner(sc, controller=_variant(reference=NoExponential)).run()
    for mutant in (uncalibrated, no_exp):
        assert abs(_steady_rho_B(sc, mutant)[0] - eq) > 0.005


def test_cos_dtheta_makes_the_base_back_up_to_a_reference_behind_it():
    """v_B = gamma rho_B cos(dtheta_B): with its reference behind, the base closes in backwards, rho_B never
    above its start (within the servos' lag); without the cosine it drives away first."""
    path = Line((0.55, -0.15, 0.95), (4.0, -0.15, 0.95))
    sc = Scenario(name="behind", source="", path=path, duration=1.5,  # the references at the end: they stand still
                  start=Start(base_pose=(0.0, 0.0, 0.0), base_reference=(-0.3, 0.02), s_A=path.s_end))
    paper = Runner(sc, controller="paper").run().telemetry["rho_B"]
    no_cos = Runner(sc, controller=_variant(base=NoCos)).run().telemetry["rho_B"]
    assert np.max(paper) <= paper[0] + 0.002
    assert np.max(no_cos) > no_cos[0] + 0.02


@pytest.mark.parametrize("name", ["line", "paper_figures"])
def test_the_calibrations_give_v_0_only_with_S_1_and_the_planner_makes_both_run_fast(name):
    """c_B = e^{alpha_B v_B0 / gamma} gives v_B -> v_B0 when S_BA = 1 (the kinematic tests check that). With
    the planner of Sec. 5.1, cos(Delta_r - theta_Br) = -1, so S_BA = 1 + e^{-mu_B} and the base runs
    (1 + e^{-mu_B}) e^{...} fast: 11.6 % on the straight bench; the gripper reference, whose S_AB is not 1
    either, runs at the base's speed."""
    sc, r = run(name)
    g, s = sc.gains, _steady(r)
    assert np.allclose(r.telemetry["S_BA"][s], 1.0 + math.exp(-g.mu_B), atol=1e-6)
    rho_B = float(np.mean(r.telemetry["rho_B"][s]))
    assert np.mean(r.telemetry["v_B"][s]) == pytest.approx(g.gamma * rho_B, rel=1e-4)
    if name == "line":
        assert np.mean(r.telemetry["v_B"][s]) / g.v_B0 == pytest.approx(1.116, abs=0.002)
        assert np.mean(r.telemetry["s_A_dot"][s]) / g.v_A0 == pytest.approx(1.116, abs=0.002)  # |r_A'| = 1


# --- Sec. 4.2: the arm ------------------------------------------------------------------------------


def test_sec_4_2_the_arm_error_is_bounded_and_settles_at_its_equilibrium():
    """rho_A(t) <= e^{-k_A t} rho_A(0) + sup|S_AB c_A e^{-alpha_A rho_A} v_A0| / k_A (the arm's law has no
    heading), and on the bench the steady rho_A is the root of k_A rho = S_AB c_A e^{-alpha_A rho} v_A0."""
    sc, r = run("start_offset")
    g, tm = sc.gains, r.telemetry
    rho = tm["rho_A"].astype(float)
    rate = np.abs(tm["S_AB"].astype(float)) * math.exp(g.alpha_A * g.v_A0 / g.k_A) * np.exp(-g.alpha_A * rho) * g.v_A0
    # The runner clips the arm's commands to the joints' speed limits while it catches up from 0.4 m away:
    # the bound is taken from t0 = 3 s on, when no joint command is clipped any more.
    t0 = int(np.searchsorted(r.t, 3.0))
    t = r.t[t0:] - r.t[t0]
    bound = np.exp(-g.k_A * t) * rho[t0] + np.maximum.accumulate(rate[t0:]) / g.k_A
    assert np.all(rho[t0:] <= bound + 1e-6)
    sc, r = run("line")
    s = _steady(r)
    S_AB = float(np.mean(r.telemetry["S_AB"][s]))
    c_A = math.exp(g.alpha_A * g.v_A0 / g.k_A)
    eq = _root(lambda x: g.k_A * x - S_AB * c_A * math.exp(-g.alpha_A * x) * g.v_A0)
    assert np.mean(r.telemetry["rho_A"][s]) == pytest.approx(eq, abs=1e-4)


# --- Sec. 3.3 and Sec. 5: coordination and the planner --------------------------------------------


def test_under_the_planner_cos_Delta_r_minus_theta_Br_is_minus_one():
    """The base reference always heads at the gripper reference (eq. 13), so cos(Delta_r - theta_Br) = -1
    and the base's term of rho_r_dot is -v_B0 s_B_dot at every tick: the paper's 'cannot be stationary'
    argument has nothing to act on. Checked on the recorded reference points themselves (each tick's step
    of the base reference points at the gripper reference; the change of rho_r that step makes is the
    telemetry's base term), not only on the controller's own telemetry."""
    sc, r = run("u_turn")
    tm, dt = r.telemetry, sc.rates.ctrl_dt
    np.testing.assert_allclose(tm["rho_r_dot_base"], -sc.gains.v_B0 * tm["s_B_dot"], atol=1e-6)
    B = np.column_stack([tm["x_Bd"], tm["y_Bd"]]).astype(float)
    A = np.column_stack([tm["x_Ad"], tm["y_Ad"]]).astype(float)
    step, toward = B[1:] - B[:-1], A[:-1] - B[:-1]
    moving = np.linalg.norm(step, axis=1) > 1e-4  # [m] per tick; the reference stops at the path's end
    step, toward_m = step[moving], toward[moving]
    cos = np.sum(step * toward_m, axis=1) / (np.linalg.norm(step, axis=1) * np.linalg.norm(toward_m, axis=1))
    assert moving.sum() > 0.9 * moving.size and np.all(cos > 1.0 - 1e-6)
    by_the_base = (np.linalg.norm(B[1:] - A[:-1], axis=1) - np.linalg.norm(toward, axis=1)) / dt
    np.testing.assert_allclose(tm["rho_r_dot_base"][:-1][moving], by_the_base[moving], atol=1e-4)


def test_the_R_min_side_fails_like_the_R_max_side():
    """On the U-turn the reference points come to 0.157 m, far inside R_min, and there rho_r keeps falling on
    41 % of the ticks: the base's term (about -0.167 m/s: the planner always pulls in) outweighs the arm's."""
    sc, r = run("u_turn")
    tm = r.telemetry
    inside = tm["rho_r"] < sc.gains.R_min
    total = tm["rho_r_dot_base"] + tm["rho_r_dot_arm"]
    assert inside.sum() > 100 and float(np.min(tm["rho_r"])) == pytest.approx(0.157, abs=0.001)
    assert float(np.mean(total[inside] < 0.0)) == pytest.approx(0.41, abs=0.01)
    assert np.median(tm["rho_r_dot_base"][inside]) == pytest.approx(-0.167, abs=0.005)


def test_coordination_constrains_the_reference_points_not_the_robot():
    """With the base held (10-18 s) the planner's base reference keeps pace with the gripper reference, so
    their separation stays in [R_min, R_max] throughout, while the actual wrist is torn beyond P_max."""
    sc, r = run("base_stuck")
    hold = (r.t >= 10.0) & (r.t < 18.0)
    rho_r = r.telemetry["rho_r"][hold]
    assert np.all((rho_r >= sc.gains.R_min) & (rho_r <= sc.gains.R_max))
    steps = (r.t_step >= 10.0) & (r.t_step < 18.0)
    assert np.max(r.P_step[steps]) > r.P_max


def test_coordination_of_the_references_does_not_keep_the_workspace():
    """The paper's central claim as printed, and corrected, is about the reference points; the actual wrist
    leaves the workspace on the 120-degree turn and the U-turn (the wrist over the shoulder's cylinder)."""
    _, sharp = run("sharp_turn")
    _, u = run("u_turn")
    assert sharp.violations > 0 and np.min(sharp.P_step) < sharp.P_min
    assert u.violations > 0 and u.min_horizontal < 0.16  # d3 = 0.150 m: the shoulder singularity


def test_S_AB_pushes_the_references_apart_near_R_min_and_does_not_make_the_gripper_reference_wait():
    """Corrected, S_AB = 1 - sgn{cos(Delta_r - theta_Ar)} e^{mu_A (R_min - rho_r)}. Under the planner the
    base reference follows behind, cos < 0, so S_AB = 1 + e^{mu_A (R_min - rho_r)} >= 1: it speeds the
    gripper reference up, away from the base reference, and only near or inside R_min (15 cm beyond R_min it
    is within e^{-3} = 5 % of 1). It never makes the gripper reference wait: on `base_stuck`, with the base
    held (10-18 s), S_AB stays between 1.04 and 1.13 and the gripper reference runs on faster than nominal."""
    sc, r = run("base_stuck")
    g, tm = sc.gains, r.telemetry
    np.testing.assert_allclose(tm["S_AB"], 1.0 + np.exp(g.mu_A * (g.R_min - tm["rho_r"].astype(float))), rtol=1e-5)
    hold = (r.t >= 10.0) & (r.t < 18.0)
    assert float(np.min(tm["S_AB"][hold])) == pytest.approx(1.04, abs=0.005)
    assert float(np.max(tm["S_AB"][hold])) == pytest.approx(1.13, abs=0.005)


def test_the_arm_does_not_wait_for_a_stuck_base():
    """Conclusions: 'the dynamics of the virtual vehicles cause the arm to wait for the base'. As printed,
    s_A_dot depends neither on the actual base nor on rho_r beyond R_max: held from 10 s to 18 s, the base
    stays, the gripper reference runs on, and the arm is stretched beyond P_max."""
    sc, r = run("base_stuck")
    hold = (r.t >= 10.0) & (r.t < 18.0)
    assert np.mean(r.telemetry["s_A_dot"][hold]) > 0.5 * sc.gains.v_A0
    assert r.first_violation_s is not None and 10.0 < r.first_violation_s < 18.0


# --- Sec. 2: the Jacobian in the dextrous workspace ------------------------------------------------


@pytest.mark.parametrize("arm_kind", ["puma560", "papers_arm"])
def test_J_B_is_singular_inside_the_3d_dextrous_shell(arm, arm_kind):
    """'det J_B ... non-singular as long as the gripper remains in the dextrous workspace' is false for the
    Puma560 and for the paper's own arm (a3 = d3 = 0) alike: the shell [P_min, P_max] reaches over the
    shoulder, where rho = 0 and det J_B = -a2 (d4 c3 + a3 s3) rho = 0 (the paper's f_C(alpha) = 0). At
    q = (0.3, q2, -2.6) rad with rho(q2) = 0: q2 = 2.109 rad, P = 0.757 m on the Puma560 (the wrist on the
    cylinder of radius d3 around axis 1), q2 = 2.085 rad, P = 0.752 m on the paper's arm (on axis 1)."""
    g = arm.geometry if arm_kind == "puma560" else arm.geometry._replace(a3=0.0, d3=0.0)
    q = np.array([0.3, 0.0, -2.6, 0.0, 0.0, 0.0])
    lo, hi = 1.4, 2.4  # q2 with rho = a2 c2 + a3 c23 - d4 s23 = 0, by bisection
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if kin.planar_terms(g, mid, q[2])[0] > 0 else (lo, mid)
    q[1] = lo
    e = kin.wrist_in_shoulder(g, q)
    P = float(np.linalg.norm(e))
    assert (q[1], P) == pytest.approx((2.109, 0.757) if arm_kind == "puma560" else (2.085, 0.752), abs=0.0005)
    assert 0.42 < P < 0.84  # inside the default workspace
    assert abs(kin.jacobian_determinant(g, q)) < 1e-9
    assert math.hypot(e[0], e[1]) == pytest.approx(g.d3, abs=1e-9)
    if arm_kind == "papers_arm":  # the paper's own determinant l2 l3 sin(alpha3) f_C(alpha)
        assert abs(kin.paper_determinant(g.a2, g.d4, kin.paper_angles(q))) < 1e-9


# --- Sec. 3: the band's height --------------------------------------------------------------------


def test_the_fixed_band_holds_on_a_path_whose_height_changes():
    """The paper lets R_min and R_max depend on the gripper's height; mmsim keeps them fixed by default and
    checks at load that [R_min, R_max] lies inside the projected bounds at every height of the path. On a helix
    rising 0.3 m, the paper's controller keeps the actual horizontal distance inside R_min(z), R_max(z)."""
    path = Arc((0.55, 0.6), 0.75, -math.pi / 2, 3 * math.pi, 0.85, 1.15)
    sc = Scenario(name="helix", source="", path=path, duration=60.0)
    r = Runner(sc, controller="paper").run()
    z = path.sample(200)[:, 2]
    lo, hi = wsp.projected_bounds(0.42, 0.84, z - 1.3218, 0.2)
    assert np.all(lo <= sc.gains.R_min) and np.all(sc.gains.R_max <= hi)
    proj, (blo, bhi) = r.projected_distance(), r.projected_bounds()
    assert r.violations == 0 and np.all((proj >= blo) & (proj <= bhi))
    assert np.ptp(r.wrist[:, 2]) > 0.25


# --- docs/paper.md, section 8: the defaults are mmsim's own ---------------------------------------


def test_the_documented_defaults_are_the_dataclasses_defaults():
    """The paper gives no numbers; docs/paper.md lists mmsim's defaults, each with its reason: the table
    names every gain, the workspace bounds and the rates, with the values the code uses."""
    from mmsim.scenario.types import Rates, Workspace

    doc = (Path(__file__).resolve().parent.parent / "docs" / "paper.md").read_text()
    section = doc.split("## 8. ", 1)[1]
    rows = dict(re.findall(r"^\| `(\w+\.\w+)` \| ([-\d.e]+) ", section, flags=re.MULTILINE))
    tables = {"gains": Gains(), "workspace": Workspace(), "rates": Rates()}
    expected = {f"gains.{k}" for k in ("v_A0", "v_B0", "alpha_A", "alpha_B", "gamma", "k_A", "k_B", "mu_A",
                                       "mu_B", "R_min", "R_max", "coordination_width")}
    expected |= {"workspace.P_min", "workspace.P_max", "workspace.shoulder_margin", "rates.sim_dt", "rates.ctrl_dt"}
    assert set(rows) == expected
    for key, value in rows.items():
        table, name = key.split(".")
        assert float(value) == getattr(tables[table], name), key
