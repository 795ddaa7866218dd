"""The whole-body mink baseline: its constraint rows against finite differences of MuJoCo's own kinematics,
the unicycle's constraint met and nothing lateral lost between the QP and the command, the reference on the
paper's speed law, and the workspace held in closed loop (checked on the simulated state)."""

from __future__ import annotations

import dataclasses
import math

import mink
import mujoco
import numpy as np
import pytest

from mmsim.control.registry import controller_class, controller_name
from mmsim.control.whole_body_mink import (NonholonomicConstraint, ShoulderCylinderLimit, WholeBodyMinkController,
                                           WorkspaceBandLimit)
from mmsim.control.guard import WorkspaceBounds
from mmsim.paths import Line
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.scenario.types import Guard, Workspace
from mmsim.sim.runner import Runner

from conftest import random_arm_q, random_base_pose
from support import HOME_Q, make_setup, observe

FD_STEP = 1e-6  # [rad, m] central differences
ROW_TOL = 1e-7  # [m^2 per rad] a row against its finite difference
DT = 0.01  # [s]
N_STATES = 20


def _sites(robot, data, qpos) -> np.ndarray:
    """The wrist centre from the shoulder, world frame [m], by MuJoCo's kinematics at qpos."""
    data.qpos[:] = qpos
    mujoco.mj_kinematics(robot.model, data)
    return data.site_xpos[robot.site_wrist] - data.site_xpos[robot.site_shoulder]


def _gradient(robot, data, qpos, fn) -> np.ndarray:
    """(nv,) d fn(wrist - shoulder) / d(each dof), central differences (every dof here is a hinge or slide)."""
    grad = np.zeros(robot.model.nv)
    for dof in range(robot.model.nv):
        q = qpos.copy()
        adr = robot.model.jnt_qposadr[robot.model.dof_jntid[dof]]
        q[adr] += FD_STEP
        up = fn(_sites(robot, data, q))
        q[adr] -= 2 * FD_STEP
        grad[dof] = (up - fn(_sites(robot, data, q))) / (2 * FD_STEP)
    return grad


def test_the_band_and_cylinder_rows_are_the_barriers_of_the_simulated_distances(robot, rng):
    """G dq <= h is grad(h_b) dq >= -kappa dt h_b for h_out = P_out^2 - P^2, h_in = P^2 - P_in^2 and
    h_cyl = (horizontal distance)^2 - r_c^2, with P and the horizontal distance from MuJoCo's sites and the
    bounds from the scenario's numbers."""
    ws, guard = Workspace(), Guard(kappa=7.0, margin=0.02)
    P_out, P_in = ws.P_max - guard.margin, ws.P_min + guard.margin
    r_c = robot.geometry.d3 + ws.shoulder_margin + guard.margin
    bounds = WorkspaceBounds.of(robot.geometry, ws, guard)
    band = WorkspaceBandLimit(robot.model, robot, bounds, guard.kappa)
    cylinder = ShoulderCylinderLimit(robot.model, robot, bounds, guard.kappa)
    cfg, data = mink.Configuration(robot.model), mujoco.MjData(robot.model)
    for base, arm in zip(random_base_pose(rng, N_STATES), random_arm_q(rng, robot, N_STATES)):
        qpos = np.zeros(robot.model.nq)
        qpos[robot.qpos_adr[:3]], qpos[robot.qpos_adr[3:]] = base, arm
        cfg.update(qpos)
        e = _sites(robot, data, qpos)
        P2, H2 = float(e @ e), float(e[:2] @ e[:2])
        dP2 = _gradient(robot, data, qpos, lambda d: d @ d)
        dH2 = _gradient(robot, data, qpos, lambda d: d[:2] @ d[:2])
        G, h = band.compute_qp_inequalities(cfg, DT)
        np.testing.assert_allclose(G, [dP2, -dP2], atol=ROW_TOL)
        np.testing.assert_allclose(h, guard.kappa * DT * np.array([P_out**2 - P2, P2 - P_in**2]), atol=1e-12)
        G, h = cylinder.compute_qp_inequalities(cfg, DT)
        np.testing.assert_allclose(G, [-dH2], atol=ROW_TOL)
        np.testing.assert_allclose(h, [guard.kappa * DT * (H2 - r_c**2)], atol=1e-12)


def _lateral_speed(robot, data, qpos, qvel) -> float:
    """The base body's velocity along its own y axis [m/s], from MuJoCo (mj_objectVelocity, local frame)."""
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(robot.model, data)
    res = np.zeros(6)  # (rotational, linear)
    mujoco.mj_objectVelocity(robot.model, data, mujoco.mjtObj.mjOBJ_BODY, robot.base_body, res, 1)
    return float(res[4])


def test_the_nonholonomic_row_is_the_bases_lateral_velocity(robot, rng):
    task = NonholonomicConstraint(robot.model, int(robot.qpos_adr[2]), int(robot.dof_adr[0]), int(robot.dof_adr[1]))
    cfg, data = mink.Configuration(robot.model), mujoco.MjData(robot.model)
    for base, arm in zip(random_base_pose(rng, N_STATES), random_arm_q(rng, robot, N_STATES)):
        qpos = np.zeros(robot.model.nq)
        qpos[robot.qpos_adr[:3]], qpos[robot.qpos_adr[3:]] = base, arm
        cfg.update(qpos)
        v = rng.uniform(-1.0, 1.0, robot.model.nv)
        assert task.compute_jacobian(cfg) @ v == pytest.approx(_lateral_speed(robot, data, qpos, v), abs=1e-12)
        assert not task.compute_error(cfg).any()


def test_the_short_name_is_the_class():
    assert controller_class("whole_body_mink") is WholeBodyMinkController
    assert controller_name(WholeBodyMinkController) == "whole_body_mink"


def test_the_command_is_the_solved_motion_with_nothing_lateral(robot):
    """With the path running sideways from the wrist (a holonomic base would slide), the solved base velocity
    has no lateral part, the unicycle command reproduces it exactly, and the reference moves by eq. (9)."""
    obs = observe((0.3, -0.2, 0.4), HOME_Q)
    data = mujoco.MjData(robot.model)
    qpos = np.zeros(robot.model.nq)
    qpos[robot.qpos_adr[:3]], qpos[robot.qpos_adr[3:]] = obs.base_pose, obs.arm_q
    wrist = _sites(robot, data, qpos) + data.site_xpos[robot.site_shoulder]
    c, s = math.cos(0.4), math.sin(0.4)
    start = wrist + 0.05 * np.array([c, s, 0.0])  # 5 cm ahead of the wrist along the heading
    path = Line(tuple(start), tuple(start + np.array([-s, c, 0.0])))  # then 1 m to the base's left
    setup = make_setup(robot, path)
    ctl = WholeBodyMinkController(setup)
    ctl.reset(obs)
    sol = ctl.solve_at(obs)
    g = setup.scenario.gains
    assert sol.s_A_dot == pytest.approx(math.exp(g.alpha_A * g.v_A0 / g.k_A) * math.exp(-g.alpha_A * 0.05) * g.v_A0,
                                        rel=1e-9)
    assert abs(_lateral_speed(robot, data, qpos, sol.v)) < 1e-9
    cmd, v_lat = ctl.command_of(obs, sol.v)
    qvel = np.array(robot.actuator_commands(obs.base_pose[2], cmd.v_B, cmd.omega_B, cmd.q_dot))
    np.testing.assert_allclose(qvel[:6], sol.v[robot.dof_adr[:6]], atol=1e-9)
    assert abs(v_lat) < 1e-9
    jac = np.zeros((3, robot.model.nv))
    data.qpos[:] = qpos
    mujoco.mj_forward(robot.model, data)
    mujoco.mj_jacSite(robot.model, data, jac, None, robot.site_wrist)
    wrist_velocity = jac @ sol.v
    assert wrist_velocity @ np.array([-s, c, 0.0]) > 0.1 * g.v_A0  # the wrist does move sideways


def test_a_solution_past_the_window_by_the_solvers_tolerance_is_commanded_at_its_edge(robot):
    """The QP meets its rows only to the solver's tolerance (daqp 0.8 overshot v_max by 0.17 %): velocities
    just past the window give a command on its edge, and velocities inside it are passed through."""
    obs = observe((0.0, 0.0, 0.5), HOME_Q)
    ctl = WholeBodyMinkController(make_setup(robot, Line((0.85, -0.15, 0.95), (3.85, -0.15, 0.95))))
    ctl.reset(obs)
    lim, dt, rb = robot.limits, ctl.dt, robot
    v = np.zeros(robot.model.nv)
    for previous, v_B, omega_B, want in (((lim.v_max, lim.omega_max), 1.0017 * lim.v_max, 1.0017 * lim.omega_max,
                                          (lim.v_max, lim.omega_max)),
                                         ((0.0, 0.0), 0.5, -0.5, (lim.accel_max * dt, -lim.alpha_max * dt)),
                                         ((0.2, 0.1), 0.205, 0.08, (0.205, 0.08))):
        ctl.unicycle.previous = previous
        v[rb.dof_adr[0]], v[rb.dof_adr[1]], v[rb.dof_adr[2]] = v_B * math.cos(0.5), v_B * math.sin(0.5), omega_B
        cmd, _ = ctl.command_of(obs, v)
        assert (cmd.v_B, cmd.omega_B) == pytest.approx(want, abs=1e-12)


def test_the_base_speed_window_follows_the_last_command(robot):
    """v_B and omega_B solved within the acceleration limits of the previous tick's command, whatever the
    task asks (here a reference 0.3 m ahead of the wrist)."""
    obs = observe((0.0, 0.0, 0.0), HOME_Q)
    ctl = WholeBodyMinkController(make_setup(robot, Line((0.85, -0.15, 0.95), (3.85, -0.15, 0.95))))
    ctl.reset(obs)
    lim, dt = robot.limits, ctl.dt
    for previous in ((0.0, 0.0), (0.3, 0.2), (-0.2, -0.4)):
        ctl.unicycle.previous = previous
        cmd, _ = ctl.command_of(obs, ctl.solve_at(obs).v)
        assert abs(cmd.v_B - previous[0]) <= lim.accel_max * dt + 1e-9
        assert abs(cmd.omega_B - previous[1]) <= lim.alpha_max * dt + 1e-9


def test_outside_the_band_with_no_way_back_in_one_tick_it_gets_no_worse(robot):
    """The arm 0.02 rad short of straight (P beyond P_max - margin, where P hardly changes with q3): the
    barrier cannot be met within j3's speed limit, so it is relaxed, and the step does not lengthen P."""
    from mmsim.model.workspace import dextrous_shell

    q = HOME_Q.copy()
    q[2] = dextrous_shell(robot.geometry).q3_straight + 0.02
    obs = observe((0.0, 0.0, 0.0), q)
    data = mujoco.MjData(robot.model)
    qpos = np.zeros(robot.model.nq)
    qpos[robot.qpos_adr[:3]], qpos[robot.qpos_adr[3:]] = obs.base_pose, obs.arm_q
    e = _sites(robot, data, qpos)
    wrist = data.site_xpos[robot.site_wrist].copy()
    assert e @ e > (0.84 - Guard().margin) ** 2  # outside the guard's band
    ctl = WholeBodyMinkController(make_setup(robot, Line(tuple(wrist), tuple(wrist + (1.0, 0.0, 0.0)))))
    ctl.reset(obs)
    sol = ctl.solve_at(obs)
    assert sol.relaxed
    stepped = qpos.copy()
    stepped[robot.qpos_adr] += sol.v[robot.dof_adr] * ctl.dt
    after = _sites(robot, data, stepped)
    assert after @ after <= e @ e + 1e-9


@pytest.fixture(scope="module")
def held():
    """base_stuck with its 8 s hold moved to the start (from 1 s), 8 s: the arm stretches into the band's
    barrier while the base is held (without the band it leaves the workspace at 6.4 s)."""
    sc = load_scenario("base_stuck")
    hold = dataclasses.replace(sc.disturbances[0], start=1.0, end=9.0)
    return Runner(dataclasses.replace(sc, disturbances=(hold,), duration=8.0), controller="whole_body_mink").run()


@pytest.mark.parametrize("name", ["base_stuck", "start_offset"])
def test_the_workspace_holds_in_closed_loop(held, name):
    """On the simulated state: not one physics step outside [P_min, P_max]; with the base held, the wrist
    rides the barrier at the guard's bound P_max - margin = 0.83 m."""
    result = held if name == "base_stuck" else Runner(with_overrides(load_scenario(name), duration=5.0),
                                                      controller="whole_body_mink").run()
    assert result.violations == 0 and result.min_margin > 0.0, (result.verdict, result.min_margin)
    assert np.max(np.abs(result.telemetry["v_lat"])) < 1e-9
    if name == "base_stuck":
        assert result.telemetry["band_active"].any()
        assert result.max_distance == pytest.approx(0.84 - 0.01, abs=1e-3)


def test_the_base_command_keeps_the_unicycles_speed_and_acceleration(held, robot):
    lim, dt = robot.limits, held.ctrl_dt
    v, w = held.telemetry["v_B"].astype(float), held.telemetry["omega_B"].astype(float)
    assert np.max(np.abs(v)) <= lim.v_max * (1 + 1e-6) and np.max(np.abs(w)) <= lim.omega_max * (1 + 1e-6)
    assert np.max(np.abs(np.diff(v))) <= lim.accel_max * dt * (1 + 1e-4)
    assert np.max(np.abs(np.diff(w))) <= lim.alpha_max * dt * (1 + 1e-4)
    assert np.max(np.abs(v)) > 0.99 * lim.v_max  # under the hold it commands the base to the limit


@pytest.mark.parametrize("name", ["wall_seam", "roll_keyframes"])
def test_a_tool_task_is_followed_with_the_wrist_released(name):
    """With a [tool] table j4..j6 are released and the tool frame follows the task (the orientation law's
    angular velocity as a FrameTask): the measured error stays within a fraction of a degree (with the wrist
    held it reaches tens of degrees), the wrist does turn, and the workspace holds."""
    result = Runner(with_overrides(load_scenario(name), duration=8.0), controller="whole_body_mink").run()
    assert result.violations == 0 and result.verdict[0] in ("ok", "incomplete"), result.verdict
    assert float(np.max(result.orientation_error_deg)) < 0.2
    assert max(float(np.max(np.abs(result.telemetry[f"qd{i}"]))) for i in (4, 5, 6)) > 0.05


def test_the_released_wrist_keeps_the_orientation_laws_stops(robot):
    """A solved wrist rate toward a stop the joint is at is commanded as 0; away from it, as solved."""
    from mmsim.control.orientation import WRIST_STOP_RAD

    sc = load_scenario("wall_seam")
    setup = make_setup(robot, sc.path)
    setup = dataclasses.replace(setup, scenario=sc)
    ctl = WholeBodyMinkController(setup)
    q = list(sc.start.arm_q)
    q[3] = robot.geometry.q_max[3] - WRIST_STOP_RAD  # j4 at its stop
    obs = observe(sc.start.base_pose, tuple(q))
    ctl.reset(obs)
    v = np.zeros(robot.model.nv)
    for rate, want in ((1.5, 0.0), (-1.5, -1.5)):
        v[robot.dof_adr[6]] = rate
        cmd, _ = ctl.command_of(obs, v)
        assert cmd.q_dot[3] == pytest.approx(want, abs=1e-12)


def test_it_leaves_minks_shared_identity_as_it_was():
    """mink 1.3's SE3.identity() hands out one shared array: the controller's targets, written every tick,
    must be arrays of their own (writing the shared one corrupts every later identity in the process)."""
    sc = with_overrides(load_scenario("wall_seam"), duration=0.3)
    Runner(sc, controller="whole_body_mink").run()
    Runner(with_overrides(load_scenario("line"), duration=0.3), controller="whole_body_mink").run()
    np.testing.assert_array_equal(mink.SE3.identity().wxyz_xyz, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
