"""Analytic kinematics against MuJoCo's own (sites, mj_jacSite), finite differences and the paper."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.errors import SingularJacobianError

from conftest import random_arm_q, random_base_pose

N_CONFIGS = 200
FK_TOL_M = 1e-9
JAC_TOL = 1e-8  # analytic against mj_jacSite, [m/rad] and [m/s]
FD_STEP = 1e-6
FD_TOL = 1e-8  # central differences: error ~ h^2 |p'''| < 1e-12, round-off ~ eps / h ~ 1e-10
# Configurations this far from both singularities count as regular for the inverse tests [m].
REGULAR_M = 0.05


def _states(robot, rng, n=N_CONFIGS):
    return random_base_pose(rng, n), random_arm_q(rng, robot, n)


def test_forward_kinematics_matches_the_sites(model, robot, rng):
    data = mujoco.MjData(model)
    g = robot.geometry
    for base, q in zip(*_states(robot, rng)):
        robot.set_state(data, base, q)
        np.testing.assert_allclose(kin.wrist_in_world(g, base, q), data.site_xpos[robot.site_wrist], atol=FK_TOL_M)
        np.testing.assert_allclose(kin.shoulder_in_world(g, base), data.site_xpos[robot.site_shoulder], atol=FK_TOL_M)
        # The same point in the arm frame: the base frame's axes, origin at the shoulder.
        c, s = math.cos(base[2]), math.sin(base[2])
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        rel = data.site_xpos[robot.site_wrist] - data.site_xpos[robot.site_shoulder]
        np.testing.assert_allclose(kin.wrist_in_shoulder(g, q), R.T @ rel, atol=FK_TOL_M)


def _mujoco_jacobian(model, data, robot) -> np.ndarray:
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, None, robot.site_wrist)
    return jacp


def test_position_jacobian_matches_mj_jac_site(model, robot, rng):
    data = mujoco.MjData(model)
    for base, q in zip(*_states(robot, rng)):
        robot.set_state(data, base, q)
        jacp = _mujoco_jacobian(model, data, robot)
        J_world = kin.world_jacobian(robot.geometry, base[2], q)
        np.testing.assert_allclose(J_world, jacp[:, robot.dof_adr[3:6]], atol=JAC_TOL)
        np.testing.assert_allclose(jacp[:, robot.dof_adr[6:]], 0.0, atol=JAC_TOL)  # the wrist joints
        c, s = math.cos(base[2]), math.sin(base[2])
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        np.testing.assert_allclose(kin.position_jacobian(robot.geometry, q), R.T @ J_world, atol=JAC_TOL)


def test_position_jacobian_matches_finite_differences(robot, rng):
    g = robot.geometry
    for q in random_arm_q(rng, robot, N_CONFIGS):
        J = kin.position_jacobian(g, q)
        for j in range(3):
            dq = np.zeros(6)
            dq[j] = FD_STEP
            fd = (kin.wrist_in_shoulder(g, q + dq) - kin.wrist_in_shoulder(g, q - dq)) / (2 * FD_STEP)
            np.testing.assert_allclose(J[:, j], fd, atol=FD_TOL)


def test_world_jacobian_and_base_term_match_the_full_mujoco_jacobian(model, robot, rng):
    """r_A_dot = F + J q_dot, with MuJoCo's full Jacobian driven by the unicycle's planar velocities."""
    data = mujoco.MjData(model)
    g = robot.geometry
    for base, q in zip(*_states(robot, rng)):
        robot.set_state(data, base, q)
        jacp = _mujoco_jacobian(model, data, robot)
        v, omega = rng.uniform(-1, 1), rng.uniform(-1.5, 1.5)
        q_dot = rng.uniform(-1, 1, 3)
        qvel = np.zeros(model.nv)
        qvel[robot.dof_adr[:3]] = kin.unicycle_to_planar(base[2], v, omega)
        qvel[robot.dof_adr[3:6]] = q_dot
        F = kin.base_motion_term(g, base[2], q, v, omega)
        np.testing.assert_allclose(F, jacp[:, robot.dof_adr[:3]] @ qvel[robot.dof_adr[:3]], atol=JAC_TOL)
        np.testing.assert_allclose(F + kin.world_jacobian(g, base[2], q) @ q_dot, jacp @ qvel, atol=JAC_TOL)


def test_determinant_formula_matches_numpy(robot, rng):
    for q in random_arm_q(rng, robot, N_CONFIGS):
        det = kin.jacobian_determinant(robot.geometry, q)
        assert det == pytest.approx(np.linalg.det(kin.position_jacobian(robot.geometry, q)), abs=1e-12)
        theta = rng.uniform(-math.pi, math.pi)
        assert det == pytest.approx(np.linalg.det(kin.world_jacobian(robot.geometry, theta, q)), abs=1e-12)


def _regular(robot, rng, n):
    qs = [q for q in random_arm_q(rng, robot, 4 * n) if min(kin.singularity_measures(robot.geometry, q)) > REGULAR_M]
    assert len(qs) >= n
    return qs[:n]


def test_inverse_is_the_inverse_away_from_singularities(robot, rng):
    g = robot.geometry
    for q in _regular(robot, rng, N_CONFIGS):
        np.testing.assert_allclose(kin.position_jacobian(g, q) @ kin.inverse_position_jacobian(g, q), np.eye(3), atol=1e-9)
        theta = rng.uniform(-math.pi, math.pi)
        J = kin.world_jacobian(g, theta, q)
        np.testing.assert_allclose(J @ kin.inverse_world_jacobian(g, theta, q), np.eye(3), atol=1e-9)


def test_joint_velocities_reproduce_the_commanded_wrist_velocity(robot, rng):
    """Paper eq. (4): J q_dot + F = r_A_dot, and the out argument is written in place."""
    g = robot.geometry
    out = np.empty(3)
    for q in _regular(robot, rng, N_CONFIGS):
        theta, v, omega = rng.uniform(-math.pi, math.pi), rng.uniform(-1, 1), rng.uniform(-1.5, 1.5)
        r_dot = rng.uniform(-0.5, 0.5, 3)
        q_dot = kin.arm_joint_velocities(g, theta, q, r_dot, v, omega, out)
        assert q_dot is out
        F = kin.base_motion_term(g, theta, q, v, omega)
        np.testing.assert_allclose(kin.world_jacobian(g, theta, q) @ q_dot + F, r_dot, atol=1e-9)


def _q_with_rho_zero(robot, q3: float) -> np.ndarray:
    """A configuration with rho = a2 c2 + a3 c23 - d4 s23 = 0 (bisection on q2)."""
    g = robot.geometry

    def rho(q2):
        return kin.singularity_measures(g, np.array([0.0, q2, q3]))[0] * np.sign(
            g.a2 * math.cos(q2) + g.a3 * math.cos(q2 + q3) - g.d4 * math.sin(q2 + q3)
        )

    lo, hi = 0.0, math.pi
    assert rho(lo) * rho(hi) < 0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(lo) * rho(mid) > 0 else (lo, mid)
    return np.array([0.3, 0.5 * (lo + hi), q3, 0, 0, 0])


def test_inverse_reports_the_shoulder_singularity(robot):
    q = _q_with_rho_zero(robot, math.radians(-150))
    # The wrist centre is straight above or below the d3 offset: horizontal distance exactly d3.
    p = kin.wrist_in_shoulder(robot.geometry, q)
    assert math.hypot(p[0], p[1]) == pytest.approx(robot.geometry.d3, abs=1e-12)
    for call in (
        lambda: kin.inverse_position_jacobian(robot.geometry, q),
        lambda: kin.arm_joint_velocities(robot.geometry, 0.0, q, np.zeros(3), 0.0, 0.0),
    ):
        with pytest.raises(SingularJacobianError) as err:
            call()
        assert err.value.kind == "shoulder"


def test_inverse_reports_the_elbow_singularity(robot):
    shell = wsp.dextrous_shell(robot.geometry)
    assert math.degrees(shell.q3_straight) == pytest.approx(-87.31, abs=0.005)
    q = np.array([0.2, 0.4, shell.q3_straight, 0, 0, 0])
    assert abs(kin.jacobian_determinant(robot.geometry, q)) < 1e-15
    with pytest.raises(SingularJacobianError) as err:
        kin.inverse_world_jacobian(robot.geometry, 0.7, q)
    assert err.value.kind == "elbow"
    # Just outside the threshold the inverse is returned.
    q[2] += math.radians(2.0)
    kin.inverse_position_jacobian(robot.geometry, q)


def test_shell_distance_matches_the_sites(model, robot, rng):
    data = mujoco.MjData(model)
    for base, q in zip(*_states(robot, rng)):
        robot.set_state(data, base, q)
        assert wsp.shell_distance(robot.geometry, q[2]) == pytest.approx(robot.shoulder_wrist_distance(data), abs=FK_TOL_M)


def test_shell_bounds(robot):
    g = robot.geometry
    shell = wsp.dextrous_shell(g)
    assert shell.P_max == pytest.approx(0.877, abs=5e-4)
    assert shell.P_min == pytest.approx(0.346, abs=5e-4)
    assert shell.P_max == pytest.approx(wsp.shell_distance(g, shell.q3_straight), abs=1e-12)
    q3 = np.linspace(g.q_min[2], g.q_max[2], 20001)
    P = [wsp.shell_distance(g, x) for x in q3]
    assert min(P) == pytest.approx(shell.P_min, abs=1e-9)
    assert max(P) == pytest.approx(shell.P_max, abs=1e-7)
    assert wsp.shoulder_singularity_radius(g) == g.d3


def test_projected_bounds(robot):
    r_sing = wsp.shoulder_singularity_radius(robot.geometry, 0.05)
    R_min, R_max = wsp.projected_bounds(0.45, 0.84, -0.3, r_sing)
    assert R_max == pytest.approx(math.sqrt(0.84**2 - 0.3**2))
    assert R_min == pytest.approx(math.sqrt(0.45**2 - 0.3**2))
    # Far below the shoulder the singular cylinder, not P_min, bounds the projection from inside.
    R_min, _ = wsp.projected_bounds(0.45, 0.84, -0.44, r_sing)
    assert R_min == pytest.approx(r_sing)
    # Out of reach: no bounds (NaN), elementwise over an array of heights.
    lo, hi = wsp.projected_bounds(0.45, 0.84, np.array([0.84, -0.3, -0.83]), r_sing)
    assert np.isnan(lo[0]) and np.isnan(hi[0]) and np.isnan(hi[2])
    assert hi[1] == pytest.approx(math.sqrt(0.84**2 - 0.3**2))
    assert wsp.height_reach(0.84, r_sing) == pytest.approx(math.sqrt(0.84**2 - r_sing**2))


def test_paper_special_case_determinant(robot, rng):
    """With a3 = d3 = 0, det J_B = l2 l3 sin(alpha3) f_C(alpha) under the angle mapping of docs/paper.md section 1, sign included."""
    g = robot.geometry._replace(a3=0.0, d3=0.0)
    for q in random_arm_q(rng, robot, N_CONFIGS):
        ours = kin.jacobian_determinant(g, q)
        assert ours == pytest.approx(np.linalg.det(kin.position_jacobian(g, q)), abs=1e-12)
        assert ours == pytest.approx(kin.paper_determinant(g.a2, g.d4, kin.paper_angles(q)), abs=1e-12)


def test_paper_special_case_position(robot, rng):
    """With a3 = d3 = 0 the wrist is the paper's eq. (1): (cos(a1) f_C, sin(a1) f_C, -f_S) from the shoulder."""
    g = robot.geometry._replace(a3=0.0, d3=0.0)
    for q in random_arm_q(rng, robot, N_CONFIGS):
        a1, a2, a3 = kin.paper_angles(q)
        f_C = g.d4 * math.cos(a2 + a3) + g.a2 * math.cos(a2)
        f_S = g.d4 * math.sin(a2 + a3) + g.a2 * math.sin(a2)
        expected = [math.cos(a1) * f_C, math.sin(a1) * f_C, -f_S]
        np.testing.assert_allclose(kin.wrist_in_shoulder(g, q), expected, atol=1e-12)


def test_named_poses_of_the_joint_convention(robot):
    """docs/paper.md section 1: qz has the upper arm horizontal and the forearm up; qr = (0, 90, -90, 0, 0, 0) deg
    is the arm straight up (the wrist above the shoulder but for the a3 and d3 offsets)."""
    g = robot.geometry
    qz = np.zeros(6)
    elbow_rel = np.array([g.a2, 0.0, 0.0])  # DH frame 2's origin at qz, from the shoulder
    wrist = kin.wrist_in_shoulder(g, qz)
    np.testing.assert_allclose(wrist[[0, 2]], [g.a2 + g.a3, g.d4], atol=1e-12)  # forearm straight up from the elbow
    assert wrist[2] - elbow_rel[2] == pytest.approx(g.d4)
    qr = np.radians([0.0, 90.0, -90.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(kin.wrist_in_shoulder(g, qr), [g.a3, -g.d3, g.a2 + g.d4], atol=1e-12)


def test_horizontal_distance_is_never_below_d3(robot, rng):
    g = robot.geometry
    for q in random_arm_q(rng, robot, N_CONFIGS):
        p = kin.wrist_in_shoulder(g, q)
        rho = kin.singularity_measures(g, q)[0]
        assert math.hypot(p[0], p[1]) == pytest.approx(math.hypot(rho, g.d3), abs=1e-12)
        assert math.hypot(p[0], p[1]) >= g.d3 - 1e-12


def test_the_printed_workspace_formulas_are_wrong(model, robot, rng):
    """Sec. 3's shell formula is garbled in the text we have, its height term reading (z_A - y_B)^2 (the test
    tries that reading); whatever was printed, the height must be z_A - z_S, from the shoulder. Its
    projection is printed as [(z_A - h)^2 - P_min^2, P_max^2 - (z_A - h)^2]: at the shoulder's height its
    lower end is -P_min^2, no inner bound at all. The corrected forms are what the simulated sites give
    (docs/paper.md, corrections C4 and C5)."""
    data = mujoco.MjData(model)
    zs = robot.geometry.shoulder_height_m
    for base, q in zip(random_base_pose(rng, 50), random_arm_q(rng, robot, 50)):
        robot.set_state(data, base, q)
        w = data.site_xpos[robot.site_wrist]
        true = robot.shoulder_wrist_distance(data) ** 2
        corrected = (w[0] - base[0]) ** 2 + (w[1] - base[1]) ** 2 + (w[2] - zs) ** 2
        printed = (w[0] - base[0]) ** 2 + (w[1] - base[1]) ** 2 + (w[2] - base[1]) ** 2
        assert corrected == pytest.approx(true, abs=1e-9)
        assert abs(printed - true) > 1e-3 or abs(base[1] - zs) < 0.05
    P_min, P_max = 0.42, 0.84
    for dz in (-0.3, 0.0, 0.2):
        printed_lo = dz * dz - P_min**2
        lo, _ = wsp.projected_bounds(P_min, P_max, dz, 0.0)
        assert printed_lo < 0.0 < float(lo) ** 2  # the printed interval loses the inner shell
        assert float(lo) ** 2 == pytest.approx(P_min**2 - dz * dz)
