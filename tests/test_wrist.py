"""The spherical wrist's kinematics against MuJoCo's own (the gripper site's frame, mj_jacSite's rotational
part), finite differences, and its own inverse; the rotations' exp and log."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mmsim.model import rotations as rot
from mmsim.model import wrist

from conftest import random_arm_q, random_base_pose

N_CONFIGS = 200
ROT_TOL = 1e-9  # rotations against the sites' frames
JAC_TOL = 1e-9  # against mj_jacSite [rad/rad]
FD_STEP = 1e-6
FD_TOL = 1e-8  # central differences of the rotation: h^2 error ~ 1e-12, round-off ~ 1e-10
REGULAR_RAD = math.radians(20.0)  # |q5| at least this: regular for the inverse tests


def _states(robot, rng, n=N_CONFIGS):
    return random_base_pose(rng, n), random_arm_q(rng, robot, n)


def test_tool_rotation_matches_the_gripper_site_and_the_tool_point_its_position(model, robot, rng):
    data = mujoco.MjData(model)
    offset = model.site_pos[robot.site_gripper] - 0.0  # the gripper site in link6 (its frame is link6's)
    for base, q in zip(*_states(robot, rng)):
        robot.set_state(data, base, q)
        R = wrist.tool_rotation(base[2], q)
        np.testing.assert_allclose(R, data.site_xmat[robot.site_gripper].reshape(3, 3), atol=ROT_TOL)
        np.testing.assert_allclose(wrist.tool_point(robot.geometry, base, q, offset),
                                   data.site_xpos[robot.site_gripper], atol=ROT_TOL)
        assert rot.is_rotation(R)


def test_rotational_jacobian_matches_mj_jac_site(model, robot, rng):
    """All seven rates (base yaw, j1..j6) against MuJoCo's rotational Jacobian of the gripper site; the
    base's slides do not turn the tool."""
    data = mujoco.MjData(model)
    jacr = np.zeros((3, model.nv))
    for base, q in zip(*_states(robot, rng)):
        robot.set_state(data, base, q)
        mujoco.mj_jacSite(model, data, None, jacr, robot.site_gripper)
        J = wrist.rotational_jacobian(base[2], q)
        np.testing.assert_allclose(J, jacr[:, robot.dof_adr[2:]], atol=JAC_TOL)
        np.testing.assert_allclose(jacr[:, robot.dof_adr[:2]], 0.0, atol=JAC_TOL)
        np.testing.assert_allclose(wrist.wrist_axes(base[2], q), jacr[:, robot.dof_adr[6:]], atol=JAC_TOL)


def test_rotational_jacobian_matches_finite_differences(robot, rng):
    """Column i is the axis w with dR/dq_i = [w]x R, from central differences of the tool's rotation."""
    for base, q in zip(*_states(robot, rng, 50)):
        J = wrist.rotational_jacobian(base[2], q)
        R = wrist.tool_rotation(base[2], q)
        for i in range(7):
            dq, dtheta = np.zeros(6), 0.0
            if i == 0:
                dtheta = FD_STEP
            else:
                dq[i - 1] = FD_STEP
            dR = (wrist.tool_rotation(base[2] + dtheta, q + dq) - wrist.tool_rotation(base[2] - dtheta, q - dq))
            W = dR / (2 * FD_STEP) @ R.T  # [w]x
            np.testing.assert_allclose(W, -W.T, atol=FD_TOL)
            np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], J[:, i], atol=FD_TOL)


def test_arm_share_of_the_angular_velocity_is_the_jacobians_first_four_columns(robot, rng):
    for base, q in zip(*_states(robot, rng, 50)):
        u = rng.normal(size=4)  # omega_B, q1..q3 rates
        J = wrist.rotational_jacobian(base[2], q)
        np.testing.assert_allclose(wrist.arm_angular_velocity(base[2], q, u[1:], u[0]), J[:, :4] @ u, atol=1e-12)


def test_wrist_determinant_is_minus_sin_q5_and_the_triple_product_of_the_axes(robot, rng):
    for base, q in zip(*_states(robot, rng)):
        Jw = wrist.wrist_axes(base[2], q)
        z3, z4, z5 = Jw.T
        assert wrist.wrist_determinant(q) == pytest.approx(np.linalg.det(Jw), abs=1e-12)
        assert wrist.wrist_determinant(q) == pytest.approx(z3 @ np.cross(z4, z5), abs=1e-12)
        assert wrist.wrist_determinant(q) == pytest.approx(-math.sin(q[4]), abs=1e-15)


def test_analytic_wrist_inverse_is_the_inverse_away_from_the_singularity(robot, rng):
    n = 0
    for base, q in zip(*_states(robot, rng)):
        if abs(q[4]) < REGULAR_RAD or abs(abs(q[4]) - math.pi) < REGULAR_RAD:
            continue
        omega = rng.normal(size=3)
        x, singular = wrist.wrist_rates(base[2], q, omega)
        assert not singular
        np.testing.assert_allclose(wrist.wrist_axes(base[2], q) @ x, omega, atol=1e-10)
        np.testing.assert_allclose(x, np.linalg.solve(wrist.wrist_axes(base[2], q), omega), atol=1e-10)
        n += 1
    assert n > N_CONFIGS // 2


def test_near_the_wrist_singularity_the_inverse_is_damped_bounded_and_continuous(robot):
    """Within 10 deg of q5 = 0: damped least squares, flagged singular; rates below |w| / (2 lambda_max) on the
    singularity; at the tolerance it meets the exact inverse."""
    base, q = (0.3, -0.2, 0.4), np.array([0.2, 0.3, -2.8, 0.7, 0.0, -0.4])
    omega = np.array([0.3, -0.4, 0.2])
    x, singular = wrist.wrist_rates(base[2], q, omega)
    assert singular and np.linalg.norm(x) <= np.linalg.norm(omega) / (2 * wrist.WRIST_DAMPING_MAX) + 1e-12
    tol_q5 = math.asin(wrist.WRIST_SINGULARITY_TOL)
    inside, outside = q.copy(), q.copy()
    inside[4], outside[4] = tol_q5 - 1e-9, tol_q5 + 1e-9
    (xi, si), (xo, so) = wrist.wrist_rates(base[2], inside, omega), wrist.wrist_rates(base[2], outside, omega)
    assert si and not so
    np.testing.assert_allclose(xi, xo, atol=1e-6)
    # Rates along the path into the singularity stay bounded (the exact inverse would grow as 1 / s5).
    peaks = [np.max(np.abs(wrist.wrist_rates(base[2], np.r_[q[:4], a, q[5]], omega)[0]))
             for a in np.linspace(-tol_q5, tol_q5, 101)]
    assert max(peaks) < np.linalg.norm(omega) / wrist.WRIST_SINGULARITY_TOL * 1.5


def test_wrist_angles_are_the_two_solutions_of_the_wrist_rotation(robot, rng):
    for q in random_arm_q(rng, robot, N_CONFIGS):
        R36 = wrist.wrist_rotation(q)
        first, mirror = wrist.wrist_angles(R36)
        assert first[1] >= 0.0 and mirror[1] <= 0.0
        for sol in (first, mirror):
            np.testing.assert_allclose(wrist.wrist_rotation((0, 0, 0, *sol)), R36, atol=1e-12)
        mine = first if q[4] >= 0 else mirror
        np.testing.assert_allclose(np.remainder(np.subtract(mine, q[3:]) + math.pi, 2 * math.pi) - math.pi, 0.0,
                                   atol=1e-9)


def test_arm_angles_put_the_wrist_where_asked_on_the_asked_branch(robot, rng):
    from mmsim.model import kinematics as kin

    g = robot.geometry
    beta = math.atan2(g.d4, g.a3)
    n = 0
    for q in random_arm_q(rng, robot, N_CONFIGS):
        p = kin.wrist_in_shoulder(g, q)
        rho = kin.planar_terms(g, q[1], q[2])[0]
        elbow = math.sin(q[2] + beta)
        if abs(rho) < 0.02 or abs(elbow) < 0.02:
            continue
        sol = wrist.arm_angles(g, p, math.copysign(1.0, rho), math.copysign(1.0, elbow))
        assert sol is not None
        np.testing.assert_allclose(kin.wrist_in_shoulder(g, np.r_[sol, 0, 0, 0]), p, atol=1e-9)
        np.testing.assert_allclose(np.remainder(np.subtract(sol, q[:3]) + math.pi, 2 * math.pi) - math.pi, 0.0,
                                   atol=1e-9)
        n += 1
    assert n > N_CONFIGS // 2
    assert wrist.arm_angles(g, (0.1, 0.0, 0.3), 1.0, 1.0) is None  # inside the singular cylinder


@pytest.mark.parametrize("angle", [0.0, 1e-10, 1e-5, 0.3, 2.0, math.pi - 1e-3, math.pi - 1e-7, math.pi])
def test_log_is_the_inverse_of_exp_up_to_pi(rng, angle):
    for _ in range(20):
        n = rng.normal(size=3)
        v = angle * n / np.linalg.norm(n)
        R = rot.exp_so3(v)
        assert rot.is_rotation(R)
        w = rot.log_so3(R)
        np.testing.assert_allclose(rot.exp_so3(w), R, atol=1e-12)
        assert rot.rotation_angle(R) == pytest.approx(angle, abs=1e-9)
        if angle < math.pi - 1e-6:
            np.testing.assert_allclose(w, v, atol=1e-9)


def test_exp_matches_the_elementary_rotations_and_rpy():
    a = 0.7
    np.testing.assert_allclose(rot.exp_so3((a, 0, 0)), rot.rot_x(a), atol=1e-15)
    np.testing.assert_allclose(rot.exp_so3((0, a, 0)), rot.rot_y(a), atol=1e-15)
    np.testing.assert_allclose(rot.exp_so3((0, 0, a)), rot.rot_z(a), atol=1e-15)
    np.testing.assert_allclose(rot.rpy_matrix(math.pi, 0, 0) @ (0, 0, 1), (0, 0, -1), atol=1e-15)  # pointing down
