"""mink's differential IK (`mmsim.mink_ik`) against the analytic inverse Jacobian of eq. 4.

Where the Jacobian is regular and no limit binds the two are the same map, to round-off; near a joint
limit or the elbow singularity they differ, and the tests say how. Closed loop, `--ik mink` and
`--ik both` keep the workspace and agree with the analytic run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.errors import SingularJacobianError
from mmsim.control.ik_mink import CONFIGURATION_LIMIT_GAIN, MinkArmIK
from mmsim.paths import FigureEight, Line

from conftest import random_arm_q, random_base_pose

CTRL_DT = 0.01  # [s], the runner's default control period
N_STATES = 200
# Agreement with the analytic inverse, |q_dot_mink - q_dot_analytic| / |q_dot_analytic|. Measured: < 2e-9.
AGREEMENT_REL = 1e-6
REGULAR_M = 0.05  # both singularity measures above this [m]
LIMIT_MARGIN_RAD = 0.05  # q + q_dot dt this far inside the joint limits: the ConfigurationLimit is inactive
SPEED_SHARE = 0.9  # |q_dot| below this share of the actuator range: the VelocityLimit is inactive
LIMIT_TOL = 1e-9  # QP round-off on a bound [rad, rad/s]
# Closed loop, --ik both: mink minus analytic [rad/s]. Measured on these scenarios: max 1.3e-11, rms 1.1e-12.
IK_DIFF_MAX_RAD_S = 1e-8
IK_DIFF_RMS_RAD_S = 1e-9
WRIST_AGREEMENT_M = 1e-8  # the --ik mink run's wrist against the analytic run's. Measured: 3e-13.


@pytest.fixture(scope="module")
def mink_ik(model, robot) -> MinkArmIK:
    return MinkArmIK(model, robot)


def _v_max(robot) -> np.ndarray:
    return np.minimum(-robot.ctrl_min, robot.ctrl_max)[3:6]  # (3,) j1..j3 [rad/s]


def _regular_states(robot, rng, n):
    """(base_pose, arm_q, r_A_dot, v_B, omega_B, q_dot analytic) with no singularity and no limit near."""
    g = robot.geometry
    lo, hi = np.array(g.q_min[:3]) + LIMIT_MARGIN_RAD, np.array(g.q_max[:3]) - LIMIT_MARGIN_RAD
    v_max = _v_max(robot)
    found = 0
    while found < n:
        base, q = random_base_pose(rng, 1)[0], random_arm_q(rng, robot, 1)[0]
        if min(kin.singularity_measures(g, q)) <= REGULAR_M:
            continue
        r_A_dot = rng.uniform(-0.3, 0.3, 3)
        v_B, omega_B = rng.uniform(-0.5, 0.5), rng.uniform(-0.8, 0.8)
        q_dot = kin.arm_joint_velocities(g, base[2], q, r_A_dot, v_B, omega_B)
        step = q[:3] + q_dot * CTRL_DT
        if np.any(np.abs(q_dot) > SPEED_SHARE * v_max) or np.any(step < lo) or np.any(step > hi):
            continue
        found += 1
        yield base, q, r_A_dot, v_B, omega_B, q_dot


def test_mink_agrees_with_the_analytic_inverse_away_from_singularities(robot, mink_ik, rng):
    worst = 0.0
    out = np.empty(3)
    for base, q, r_A_dot, v_B, omega_B, analytic in _regular_states(robot, rng, N_STATES):
        got = mink_ik.solve(base, q, r_A_dot, v_B, omega_B, CTRL_DT, out=out)
        assert got is out
        rel = np.linalg.norm(got - analytic) / np.linalg.norm(analytic)
        worst = max(worst, rel)
        assert rel < AGREEMENT_REL, (base, q, r_A_dot, v_B, omega_B)
    print(f"worst relative difference mink vs analytic: {worst:.2e}")


def test_the_base_motion_alone_needs_no_arm_motion(robot, mink_ik, rng):
    """r_A_dot = F: the base carries the wrist exactly as wanted, so the arm holds still (eq. 4's F term)."""
    g = robot.geometry
    for base, q, _, v_B, omega_B, _ in _regular_states(robot, rng, 20):
        F = kin.base_motion_term(g, base[2], q, v_B, omega_B)
        np.testing.assert_allclose(mink_ik.solve(base, q, F, v_B, omega_B, CTRL_DT), 0.0, atol=1e-12)
        np.testing.assert_allclose(mink_ik.solve(base, q, np.zeros(3), 0.0, 0.0, CTRL_DT), 0.0, atol=1e-12)


def test_near_a_joint_limit_mink_stops_at_the_limit_and_the_analytic_inverse_does_not(robot, mink_ik):
    """j2 three milliradians below its upper limit, commanded at 0.8 rad/s into it.

    The analytic inverse knows no limits: it returns the commanded 0.8 rad/s, which carries j2 past q_max
    within one control period. mink's ConfigurationLimit bounds the step by gain (q_max - q), so q + q_dot dt
    stays inside; with the bound active, j2 sits exactly on it and j1, j3 take the least-squares rest.
    """
    g = robot.geometry
    base = np.array([1.0, -2.0, 0.4])
    q2_max = g.q_max[1]
    q = np.array([0.3, q2_max - 0.003, -0.5, 0.1, 0.2, 0.3])
    assert min(kin.singularity_measures(g, q)) > REGULAR_M  # the difference is the limit's, not a singularity's
    v_B, omega_B = 0.3, -0.2
    wanted = np.array([0.1, 0.8, -0.2])  # [rad/s]
    r_A_dot = kin.world_jacobian(g, base[2], q) @ wanted + kin.base_motion_term(g, base[2], q, v_B, omega_B)

    analytic = kin.arm_joint_velocities(g, base[2], q, r_A_dot, v_B, omega_B)
    np.testing.assert_allclose(analytic, wanted, atol=1e-12)
    assert q[1] + analytic[1] * CTRL_DT > q2_max  # the analytic command leaves the joint range

    got = mink_ik.solve(base, q, r_A_dot, v_B, omega_B, CTRL_DT)
    bound = CONFIGURATION_LIMIT_GAIN * (q2_max - q[1]) / CTRL_DT  # [rad/s]
    assert got[1] == pytest.approx(bound, abs=LIMIT_TOL)
    assert q[1] + got[1] * CTRL_DT <= q2_max
    steps = q[:3] + got * CTRL_DT
    assert np.all(steps >= np.array(g.q_min[:3])) and np.all(steps <= np.array(g.q_max[:3]))
    assert np.all(np.abs(got) <= _v_max(robot) + LIMIT_TOL)


@pytest.mark.parametrize("short_of_straight_rad", [1e-2, 1e-3, 1e-4], ids=lambda d: f"dq3={d:g}")
def test_near_the_elbow_singularity_mink_stays_bounded_and_the_analytic_inverse_explodes(
    robot, mink_ik, short_of_straight_rad
):
    """q3 just short of the straight arm (q3_straight = -87.31 deg), the edge of the dextrous shell.

    det J = -a2 (d4 c3 + a3 s3) rho vanishes there: a wrist velocity with a component along the arm (here,
    outward, which the straight arm cannot produce) needs joint speeds growing like 1 / (q3 - q3_straight).
    The analytic inverse refuses below its tolerance (SingularJacobianError) and, with the tolerance off,
    its norm explodes. mink solves a QP with box constraints, so its answer is the best wrist motion the
    velocity limits (the actuators' ctrlrange) allow, and its step stays inside the joint limits.
    """
    g = robot.geometry
    shell = wsp.dextrous_shell(g)
    base = np.array([0.5, 0.5, -0.7])
    q = np.array([0.2, 0.3, shell.q3_straight + short_of_straight_rad, 0.0, 0.1, 0.0])
    elbow = kin.singularity_measures(g, q)[1]
    assert elbow < kin.ELBOW_SINGULARITY_TOL_M
    v_B, omega_B = 0.2, 0.3
    radial = kin.wrist_in_world(g, base, q) - kin.shoulder_in_world(g, base)
    r_A_dot = 0.2 * radial / np.linalg.norm(radial) + np.array([0.05, -0.05, 0.02])  # [m/s]

    with pytest.raises(SingularJacobianError):
        kin.arm_joint_velocities(g, base[2], q, r_A_dot, v_B, omega_B)
    analytic = kin.arm_joint_velocities(g, base[2], q, r_A_dot, v_B, omega_B, elbow_tol_m=0.0)
    v_max = _v_max(robot)
    # ~ |r_A_dot| / (a2 * elbow measure): far beyond what the actuators can do.
    assert np.linalg.norm(analytic) > 0.1 * np.linalg.norm(r_A_dot) / (g.a2 * elbow)
    assert np.any(np.abs(analytic) > v_max)

    got = mink_ik.solve(base, q, r_A_dot, v_B, omega_B, CTRL_DT)
    assert np.all(np.isfinite(got))
    assert np.all(np.abs(got) <= v_max + LIMIT_TOL)
    steps = q[:3] + got * CTRL_DT
    assert np.all(steps >= np.array(g.q_min[:3])) and np.all(steps <= np.array(g.q_max[:3]))


def test_a_measured_angle_past_its_limit_still_has_a_solution(robot, mink_ik):
    """MuJoCo's joint limits are soft; a wrist joint measured past its range must not make the QP infeasible."""
    g = robot.geometry
    q = np.array([0.3, 0.4, -0.6, g.q_max[3] + 1e-3, g.q_min[4] - 1e-3, 0.0])
    got = mink_ik.solve(np.zeros(3), q, np.array([0.1, 0.0, 0.0]), 0.0, 0.0, CTRL_DT)
    assert np.all(np.isfinite(got))


# --------------------------------------------------------------------------------------------------
# Closed loop

CLOSED_LOOP = {
    "line": (Line((0.55, -0.15, 0.95), (6.0, 1.0, 0.95)), 8.0),
    "figure_eight": (FigureEight((0.6, -0.15), 2.0, 1.2, 0.95), 8.0),
}


@pytest.fixture(scope="module")
def closed_loop_runs():
    from mmsim.sim.runner import Runner
    from mmsim.scenario.types import Scenario

    runs = {}
    for name, (path, duration) in CLOSED_LOOP.items():
        sc = Scenario(name=name, source="", path=path, duration=duration)
        runs[name] = {ik: Runner(sc, controller="paper", ik=ik).run() for ik in ("analytic", "mink", "both")}
    return runs


@pytest.mark.parametrize("scenario", sorted(CLOSED_LOOP))
def test_closed_loop_with_mink_keeps_the_workspace_and_follows_the_analytic_run(closed_loop_runs, scenario):
    runs = closed_loop_runs[scenario]
    mink_run, analytic_run = runs["mink"], runs["analytic"]
    assert mink_run.fault is None
    assert mink_run.violations == 0
    assert mink_run.summary()["progress"]["fraction"] > 0.1  # it moved along the path
    assert mink_run.wrist.shape == analytic_run.wrist.shape
    assert np.max(np.abs(mink_run.wrist - analytic_run.wrist)) < WRIST_AGREEMENT_M


@pytest.mark.parametrize("scenario", sorted(CLOSED_LOOP))
def test_closed_loop_both_reports_a_small_ik_difference(closed_loop_runs, scenario):
    """--ik both drives with the analytic command and logs mink minus analytic every tick.

    Without singular ticks (where the analytic path stops the arm) or binding limits, the difference is
    round-off: the bounds hold three orders of magnitude above what was measured.
    """
    res = closed_loop_runs[scenario]["both"]
    summary = res.summary()
    assert res.fault is None
    assert res.violations == 0
    assert summary["commands"]["singular_ticks"] == 0
    assert res.ik_difference is not None and np.all(np.isfinite(res.ik_difference))
    diff = summary["ik_difference"]
    assert diff["max_rad_s"] < IK_DIFF_MAX_RAD_S
    assert diff["rms_rad_s"] < IK_DIFF_RMS_RAD_S
    assert math.isfinite(diff["rms_rad_s"])
