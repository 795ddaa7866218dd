"""The orientation law and the whole pose's IK: the law's sign and gain, the exact exponential decay of the
error on SO(3) with the feedforward, the wrist making up what the guard changes, the wrist's limits, the
analytic answer against MuJoCo's Jacobians and mink's; in closed loop, the decay at k_O measured on the
simulated tool, the shipped tool scenarios tracked within their stated bounds, j6's range in use, the
workspace under holds, pushes and noise, and all the controllers following the task."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from mmsim.control.api import ControllerSetup
from mmsim.control.ik import AnalyticIK, ComparedIK
from mmsim.control.orientation import WRIST_LIMIT_MARGIN_RAD, WRIST_STOP_RAD, OrientationLaw
from mmsim.model import kinematics as kin
from mmsim.model import wrist
from mmsim.model.rotations import exp_so3, log_so3, rotation_angle
from mmsim.paths import Line
from mmsim.paths.orientation import FixedOrientation, KeyframeOrientation
from mmsim.paths.tool import ToolPath
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.scenario.types import BaseHold, OdometryNoise, Push, Scenario, Start, ToolTask
from mmsim.sim.runner import Runner

from conftest import random_arm_q, random_base_pose
from support import observe
from test_scenarios import SCENARIO_DIR, _run

Q0 = np.array([0.1, 0.5, -2.9, 0.4, -0.7, 0.3])  # a regular arm pose [rad]
BASE0 = (0.2, -0.1, 0.3)
# The shipped tool scenarios' stated bounds after the first second (scenarios/*.toml, docs/orientation.md):
# (orientation [deg], tool point's path [m]).
BOUNDS = {"table_wipe": (2.0, 0.005), "wall_seam": (0.5, 0.005), "roll_keyframes": (0.5, 0.005)}
SETTLE_S = 1.0


def _setup(arm, orientation, q=Q0, base=BASE0, k_O=2.0, offset=(0.0, 0.0, 0.15), start=None, **scenario):
    """A tool task whose tool path starts where the arm's tool point is, 0.6 m along x."""
    tip = wrist.tool_point(arm.geometry, np.array(base), q, offset)
    path = ToolPath(Line(tuple(tip), tuple(tip + (0.6, 0.0, 0.0))), orientation, offset)
    sc = Scenario(name="law", source="", path=path, tool=ToolTask(path, k_O), start=start or Start(), **scenario)
    return ControllerSetup(sc, arm.geometry, arm.limits, AnalyticIK(arm.geometry))


def test_the_law_turns_the_tool_toward_the_task_at_k_O_times_the_error(arm, rng):
    """With the task's frame R_d = exp(theta n) R and nothing to feed forward, omega_T = k_O theta n."""
    R = wrist.tool_rotation(BASE0[2], Q0)
    for _ in range(20):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        theta = rng.uniform(0.01, 3.0)
        setup = _setup(arm, FixedOrientation(exp_so3(theta * n) @ R), k_O=3.0)
        law = OrientationLaw(setup)
        law.reset(observe(BASE0, Q0))
        r = setup.scenario.path.position(0.0)
        omega = law.target(observe(BASE0, Q0), tuple(r), 0.0, 0.2, tuple(r), (1.0, 0.0, 0.0))
        np.testing.assert_allclose(omega, 3.0 * theta * n, atol=1e-9)
    R_d = exp_so3(0.4 * np.array([0.0, 0.0, 1.0])) @ R  # at rest on the task: nothing to do
    law = OrientationLaw(_setup(arm, FixedOrientation(R)))
    law.reset(observe(BASE0, Q0))
    assert law.target(observe(BASE0, Q0), (0, 0, 0), 0.0, 0.3, (0, 0, 0), (1, 0, 0)) == pytest.approx((0, 0, 0),
                                                                                                    abs=1e-12)
    assert rotation_angle(R_d.T @ R) == pytest.approx(0.4)


def test_the_error_angle_decays_exactly_as_exp_minus_k_O_t_while_the_task_turns(arm):
    """Kinematically, with the wrist centre carried along its path and the six rates of the law and the
    analytic IK integrated: the angle between the tool and the task (turning at up to 0.5 rad/s) falls at the
    rate k_O, its logarithm a line of slope -k_O, and the error keeps its axis in the world, because the
    feedforward is carried into the tool's frame (a plain omega_d would turn the axis with the task)."""
    R0 = wrist.tool_rotation(BASE0[2], Q0)
    turn = exp_so3((0.3, -0.9, 0.5))  # about 1.1 rad along the first 0.6 m
    key = KeyframeOrientation((0.0, 0.6), (R0, turn @ R0))
    k_O, s_dot, dt = 2.0, 0.25, 1e-3
    setup = _setup(arm, key, k_O=k_O)
    path, law, ik = setup.scenario.path, OrientationLaw(setup), setup.ik
    q = Q0.copy()
    q[3:] += (0.2, -0.25, 0.3)  # the wrist turned off the task; the wrist centre is where it was
    law.reset(observe(BASE0, q))
    times, angles, axes, s = [], [], [], 0.0
    for k in range(int(0.9 / dt)):
        obs = observe(BASE0, q)
        rows = path.evaluate(s)
        r_A = kin.wrist_in_world(arm.geometry, np.array(BASE0), q)
        r_dot = rows[1] * s_dot + 50.0 * (rows[0] - r_A)  # the wrist centre held on its path
        omega = law.target(obs, tuple(r_A), s, s_dot, tuple(rows[0]), tuple(rows[1]))
        sol = ik.solve_pose(obs, tuple(r_dot), omega, 0.0, 0.0)
        w, _ = law.rates(obs, sol.q_dot, sol.q_dot[:3], 0.0)
        times.append(k * dt)
        e = log_so3(path.rotation(s) @ wrist.tool_rotation(BASE0[2], q).T)  # the error, world
        angles.append(np.linalg.norm(e))
        axes.append(e / np.linalg.norm(e))
        q = q + dt * np.array((*sol.q_dot[:3], *w))
        s += s_dot * dt
    t, a = np.array(times), np.array(angles)
    assert a[0] > 0.3 and s > 0.2
    fit = (t > 0.05) & (a > 1e-3)
    slope = np.polyfit(t[fit], np.log(a[fit]), 1)[0]
    assert slope == pytest.approx(-k_O, rel=0.005)
    np.testing.assert_allclose(np.log(a[fit]), np.log(a[0]) - k_O * t[fit], atol=0.005)
    turned = np.degrees(np.arccos(np.clip(np.array(axes)[fit] @ axes[0], -1.0, 1.0)))
    assert np.max(turned) < 0.5  # the axis stays (a plain feedforward turns it by about 17 deg here)


def test_the_wrist_makes_up_the_turn_the_guard_takes_from_j1_to_j3(arm, rng):
    """Whatever a joint stage did to j1..j3, the base's yaw and all six rates turn the tool at omega_T."""
    R = wrist.tool_rotation(BASE0[2], Q0)
    setup = _setup(arm, FixedOrientation(exp_so3((0.1, 0.2, -0.1)) @ R))
    law = OrientationLaw(setup)
    obs = observe(BASE0, Q0)
    law.reset(obs)
    r = setup.scenario.path.position(0.0)
    omega_B = 0.3
    omega_T = np.array(law.target(obs, tuple(r), 0.0, 0.0, tuple(r), (1.0, 0.0, 0.0)))
    sol = setup.ik.solve_pose(obs, (0.05, -0.02, 0.01), tuple(omega_T), 0.1, omega_B)
    for _ in range(10):
        changed = tuple(np.array(sol.q_dot[:3]) + rng.normal(scale=0.1, size=3))  # what a guard might leave
        w, _ = law.rates(obs, sol.q_dot, changed, omega_B)
        rates = np.array((omega_B, *changed, *w))
        np.testing.assert_allclose(wrist.rotational_jacobian(BASE0[2], Q0) @ rates, omega_T, atol=1e-12)


def test_the_wrist_rates_keep_their_speed_limits_together_and_slow_to_their_stops(arm):
    law = OrientationLaw(_setup(arm, FixedOrientation(np.eye(3))))
    v_max = np.array(arm.limits.q_dot_max[3:])
    x = np.array((3.0, -1.0, 5.0))
    out, limited = law.limit(Q0, x)
    assert limited and np.max(np.abs(out) / v_max) == pytest.approx(1.0)
    np.testing.assert_allclose(np.cross(out, x), 0.0, atol=1e-12)  # the same direction: scaled together
    assert law.limit(Q0, (0.1, -0.2, 0.3)) == ((0.1, -0.2, 0.3), False)
    hi = arm.geometry.q_max[5] - WRIST_STOP_RAD
    for room, share in ((0.5 * WRIST_LIMIT_MARGIN_RAD, 0.5), (0.0, 0.0), (-0.01, 0.0)):
        q = Q0.copy()
        q[5] = hi - room
        out, limited = law.limit(q, (0.0, 0.0, 1.5))
        assert limited and out[2] == pytest.approx(v_max[2] * share)
        assert law.limit(q, (0.0, 0.0, -1.5))[0][2] == -1.5  # away from the stop: free


def test_the_analytic_whole_pose_answers_mujocos_jacobians(model, robot, rng):
    """solve_pose's six rates give the wrist centre r_A_dot and the tool omega_T with the base moving, by
    MuJoCo's own Jacobians of the two sites (the base's planar velocities from the unicycle)."""
    data = mujoco.MjData(model)
    jacp, jacr, jacw = np.zeros((3, model.nv)), np.zeros((3, model.nv)), np.zeros((3, model.nv))
    ik, n = AnalyticIK(robot.geometry), 0
    for base, q in zip(random_base_pose(rng, 100), random_arm_q(rng, robot, 100)):
        if min(kin.singularity_measures(robot.geometry, q)) < 0.05 or abs(math.sin(q[4])) < 0.2:
            continue
        robot.set_state(data, base, q)
        mujoco.mj_jacSite(model, data, jacp, None, robot.site_wrist)
        mujoco.mj_jacSite(model, data, None, jacr, robot.site_gripper)
        r_dot, omega, v_B, omega_B = rng.normal(scale=0.2, size=3), rng.normal(scale=0.5, size=3), 0.3, -0.4
        sol = ik.solve_pose(observe(base, q), tuple(r_dot), tuple(omega), v_B, omega_B)
        qd = np.zeros(model.nv)
        qd[robot.dof_adr[:3]] = kin.unicycle_to_planar(base[2], v_B, omega_B)
        qd[robot.dof_adr[3:]] = sol.q_dot
        np.testing.assert_allclose(jacp @ qd, r_dot, atol=1e-10)
        np.testing.assert_allclose(jacr @ qd, omega, atol=1e-10)
        n += 1
    assert n > 30


def test_mink_solves_the_whole_pose_as_the_analytic_inverse_does(model, robot, rng):
    """Away from singularities and limits, mink's FrameTasks on the tool site give the analytic six rates
    (measured: 4e-9 relative); --ik both reports their per-joint difference for all six joints."""
    from mmsim.control.ik_mink import MinkIK

    mink_ik, analytic = MinkIK(model, robot, 0.01), AnalyticIK(robot.geometry)
    both = ComparedIK(analytic, mink_ik)
    g, worst, n = robot.geometry, 0.0, 0
    lo, hi = np.array(g.q_min) + 0.1, np.array(g.q_max) - 0.1
    while n < 40:
        base, q = random_base_pose(rng, 1)[0], random_arm_q(rng, robot, 1)[0]
        if min(kin.singularity_measures(g, q)) < 0.05 or abs(math.sin(q[4])) < 0.2 or np.any((q < lo) | (q > hi)):
            continue
        args = (observe(base, q), tuple(rng.uniform(-0.1, 0.1, 3)), tuple(rng.uniform(-0.3, 0.3, 3)), 0.2, -0.3)
        a = np.array(analytic.solve_pose(*args).q_dot)
        if np.any(np.abs(a) > 0.8 * np.array(robot.limits.q_dot_max)):
            continue
        m = np.array(mink_ik.solve_pose(*args).q_dot)
        worst = max(worst, float(np.linalg.norm(m - a) / np.linalg.norm(a)))
        sol = both.solve_pose(*args)
        assert sol.q_dot == tuple(a) and len(sol.telemetry) == 6 == len(both.pose_telemetry_fields)
        np.testing.assert_allclose(sol.telemetry, m - a, atol=1e-15)
        n += 1
    assert worst < 1e-6


# --- closed loop ---------------------------------------------------------------------------------


def test_closed_loop_the_measured_orientation_error_decays_at_k_O(arm):
    """The tool starts 0.5 rad off a fixed task: the angle measured on the simulated gripper site falls as
    exp(-k_O t), its log a line of slope -k_O within 10 % (the wrist's servos and the base's motion
    in it), down to 0.1 deg."""
    q = Q0.copy()
    q[3:] = (0.0, -0.6, 0.0)
    R = wrist.tool_rotation(0.0, q)
    q_start = q.copy()
    q_start[5] += 0.5  # turned about the tool axis
    setup = _setup(arm, FixedOrientation(R), q=q, base=(0.0, 0.0, 0.0), k_O=2.0,
                   start=Start(arm_q=tuple(q_start)), duration=2.5)
    r = Runner(setup.scenario, controller="paper").run()
    e = r.orientation_error_deg
    assert e[0] == pytest.approx(math.degrees(0.5), rel=1e-3)
    fit = (r.t > 0.1) & (e > 0.1)
    slope = np.polyfit(r.t[fit], np.log(e[fit]), 1)[0]
    assert slope == pytest.approx(-2.0, rel=0.1)
    assert r.violations == 0


@pytest.mark.parametrize("stem", list(BOUNDS))
def test_the_shipped_tool_scenarios_track_the_orientation_within_their_bounds(stem):
    sc, _, r = _run(stem)
    bound_deg, bound_m = BOUNDS[stem]
    settled = r.t >= SETTLE_S
    assert r.violations == 0 and r.completed
    assert np.max(r.orientation_error_deg[settled]) < bound_deg
    assert np.max(r.tool_path_error[settled]) < bound_m
    assert not np.any(r.telemetry["wrist_singular"]) and not np.any(r.telemetry["wrist_limited"][settled])


def test_the_keyframes_turn_j6_through_more_than_half_a_turn_inside_its_range():
    sc, runner, r = _run("roll_keyframes")
    q6_start, q6_end = sc.start.arm_q[5], runner.parts.robot.arm_q(runner.parts.data)[5]
    assert math.degrees(q6_start - q6_end) > 200.0
    assert runner.parts.robot.geometry.q_min[5] < q6_end < runner.parts.robot.geometry.q_max[5]
    final = sc.tool.path.orientation.rotations[-1]
    assert math.degrees(rotation_angle(final.T @ r.tool_rotation[-1])) < 0.5  # the last keyframe's orientation


def test_the_shoulder_wrist_distance_does_not_depend_on_the_wrist_joints(model, robot, rng):
    """The spherical wrist: j4..j6 leave the workspace sensor's reading (the wrist centre) unchanged."""
    data = mujoco.MjData(model)
    adr = robot.sensor_wrist_adr
    for base, q in zip(random_base_pose(rng, 20), random_arm_q(rng, robot, 20)):
        robot.reset(data, base, q)
        before = data.sensordata[adr:adr + 3].copy()
        q[3:] = random_arm_q(rng, robot, 1)[0][3:]
        robot.reset(data, base, q)
        np.testing.assert_allclose(data.sensordata[adr:adr + 3], before, atol=1e-12)


DISTURBED = (BaseHold(1.5, 3.0), Push(3.3, 3.6, "link3", (0.0, 0.0, -60.0)), Push(4.0, 4.5, "base", (0.0, 150.0, 0.0)),
             OdometryNoise(0.0, 100.0, 0.005, math.radians(0.3), (0.01, -0.01, math.radians(0.5))))


@pytest.mark.parametrize("stem", list(BOUNDS))
def test_the_workspace_holds_on_the_tool_scenarios_under_holds_pushes_and_noise(stem):
    sc = with_overrides(load_scenario(SCENARIO_DIR / f"{stem}.toml"), duration=5.5)
    r = Runner(dataclasses.replace(sc, disturbances=DISTURBED)).run()
    assert r.fault is None and r.violations == 0, r.verdict.reason
    assert np.all((r.P_step >= sc.workspace.P_min) & (r.P_step <= sc.workspace.P_max))
    assert np.max(r.orientation_error_deg[r.t > 5.0]) < 10.0  # and the tool stays near its task (noise in it)


def test_ik_both_on_a_tool_task_reports_six_joints_and_mink_follows_the_analytic_run():
    sc = with_overrides(load_scenario(SCENARIO_DIR / "roll_keyframes.toml"), duration=1.0)
    both = Runner(sc, ik="both").run()
    diff = both.ik_difference
    assert diff.shape == (both.t.size, 6)
    assert np.max(np.abs(diff)) < 1e-9  # measured 4e-12 rad/s: the start is on the task, nothing saturates
    s = both.summary()["ik_difference"]
    assert s["max_rad_s"] == pytest.approx(float(np.max(np.abs(diff))))
    mink = Runner(sc, ik="mink").run()
    np.testing.assert_allclose(mink.wrist, both.wrist, atol=1e-8)
    np.testing.assert_allclose(mink.tool_rotation, both.tool_rotation, atol=1e-8)


@pytest.mark.parametrize("controller", ["paper", "printed", "mmsim.control.resolved_rate:ResolvedRateController"])
def test_every_controller_follows_the_orientation(controller):
    sc = with_overrides(load_scenario(SCENARIO_DIR / "wall_seam.toml"), duration=0.8)
    r = Runner(sc, controller=controller).run()
    assert {"s_O", "e_O_deg", "wrist_singular", "wrist_limited"} <= set(r.telemetry)
    assert r.violations == 0 and np.max(r.orientation_error_deg) < 0.5
