"""Analytic kinematics of the Puma560 position chain (joints 1-3) on a unicycle base.

Pure functions: nothing here steps or even touches a simulation (no MuJoCo import). The geometric
constants come in an `ArmGeometry`, which `mmsim.model.robot` reads from the compiled MuJoCo model (they
are never typed twice). The dextrous shell and the projected bounds are `mmsim.model.workspace`.

Frames and conventions (docs/paper.md, sections 1 and 2):
- The arm frame is the base frame translated to the shoulder (the intersection of axes 1 and 2): x along
  the base heading, z up. Standard DH angles q = (q1, q2, q3) [rad].
- With c1 = cos q1, s23 = sin(q2 + q3) and so on, the wrist centre relative to the shoulder is
      rho = a2 c2 + a3 c23 - d4 s23            (the paper's f_C when a3 = d3 = 0)
      z   = a2 s2 + a3 s23 + d4 c23            (the paper's -f_S)
      p   = (c1 rho + d3 s1, s1 rho - d3 c1, z)
- World frame: base at (x_B, y_B) with heading theta_B, unicycle x_dot = v cos(theta), y_dot = v sin(theta),
  theta_dot = omega (paper eq. 3). Then r_A_dot - F = J q_dot with J = Rz(theta_B) J_B(q) and
  F = (x_B_dot, y_B_dot, 0) + omega e_z x (r_A - r_B), and q_dot = J^-1 (r_A_dot - F) (paper eq. 4).

In the rotated basis (e_r, e_t, e_z) of joint 1, e_r = (c1, s1, 0), the Jacobian is
      J' = [[d3, -z, -w], [rho, 0, 0], [0, rho, u]],   w = a3 s23 + d4 c23,  u = a3 c23 - d4 s23,
so J_B = Rz(q1) J' and det J_B = -a2 (d4 c3 + a3 s3) rho. The inverse below is this closed form.
"""

from __future__ import annotations

import math
import numpy as np

from mmsim.errors import SingularJacobianError
from mmsim.model.spec import ArmGeometry

__all__ = ["ArmGeometry"]  # re-exported: the geometry every function here takes

# Distances below which the inverse Jacobian is refused [m]. Shoulder: |rho|, the wrist centre's distance
# from the plane through axis 1 that contains the d3 offset (J_B's 1/rho terms). Elbow: |d4 c3 + a3 s3|,
# proportional to the sine of the angle by which the arm is short of straight (0.01 m is 1.3 degrees).
SHOULDER_SINGULARITY_TOL_M = 0.01
ELBOW_SINGULARITY_TOL_M = 0.01


# --------------------------------------------------------------------------------------------------
# Position kinematics


def wrist_in_shoulder(geom: ArmGeometry, q: np.ndarray) -> np.ndarray:
    """Wrist centre relative to the shoulder, arm frame [m], from q[0:3] [rad]. Shape (3,)."""
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    rho, z, _, _ = planar_terms(geom, q[1], q[2])
    return np.array([c1 * rho + geom.d3 * s1, s1 * rho - geom.d3 * c1, z])


def wrist_in_world(geom: ArmGeometry, base_pose: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Wrist centre in the world frame [m]; base_pose = (x_B, y_B, theta_B). Shape (3,)."""
    return np.array(wrist_world_xyz(geom, base_pose[0], base_pose[1], base_pose[2], q[0], q[1], q[2]))


def wrist_world_xyz(
    geom: ArmGeometry, x_B: float, y_B: float, theta_B: float, q1: float, q2: float, q3: float
) -> tuple[float, float, float]:
    """Wrist centre in the world frame [m] as three floats (the control loop's allocation-free form)."""
    c1, s1 = math.cos(q1), math.sin(q1)
    rho, z, _, _ = planar_terms(geom, q2, q3)
    px, py = c1 * rho + geom.d3 * s1, s1 * rho - geom.d3 * c1
    c, s = math.cos(theta_B), math.sin(theta_B)
    return x_B + c * px - s * py, y_B + s * px + c * py, geom.shoulder_height_m + z


def shoulder_in_world(geom: ArmGeometry, base_pose: np.ndarray) -> np.ndarray:
    """The shoulder in the world frame [m]: straight above the base centre. Shape (3,)."""
    return np.array([base_pose[0], base_pose[1], geom.shoulder_height_m])


def planar_terms(geom: ArmGeometry, q2: float, q3: float) -> tuple[float, float, float, float]:
    """(rho, z, w, u) of the module docstring, for joints 2 and 3 [m]."""
    c2, s2 = math.cos(q2), math.sin(q2)
    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
    u = geom.a3 * c23 - geom.d4 * s23
    w = geom.a3 * s23 + geom.d4 * c23
    return geom.a2 * c2 + u, geom.a2 * s2 + w, w, u


# --------------------------------------------------------------------------------------------------
# Jacobians


def position_jacobian(geom: ArmGeometry, q: np.ndarray) -> np.ndarray:
    """J_B = d p / d(q1, q2, q3), arm frame [m/rad]. Shape (3, 3)."""
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    rho, z, w, u = planar_terms(geom, q[1], q[2])
    d3 = geom.d3
    return np.array(
        [
            [-(s1 * rho - d3 * c1), -c1 * z, -c1 * w],
            [c1 * rho + d3 * s1, -s1 * z, -s1 * w],
            [0.0, rho, u],
        ]
    )


def jacobian_determinant(geom: ArmGeometry, q: np.ndarray) -> float:
    """det J_B = -a2 (d4 c3 + a3 s3) rho [m^3]; d3 drops out. The world J has the same determinant."""
    rho = planar_terms(geom, q[1], q[2])[0]
    return -geom.a2 * (geom.d4 * math.cos(q[2]) + geom.a3 * math.sin(q[2])) * rho


def singularity_measures(geom: ArmGeometry, q: np.ndarray) -> tuple[float, float]:
    """(|rho|, |d4 c3 + a3 s3|) [m], the two factors of det J_B besides a2."""
    rho = planar_terms(geom, q[1], q[2])[0]
    return abs(rho), abs(geom.d4 * math.cos(q[2]) + geom.a3 * math.sin(q[2]))


def inverse_position_jacobian(
    geom: ArmGeometry,
    q: np.ndarray,
    *,
    shoulder_tol_m: float = SHOULDER_SINGULARITY_TOL_M,
    elbow_tol_m: float = ELBOW_SINGULARITY_TOL_M,
) -> np.ndarray:
    """Closed-form J_B^-1 [rad/m], shape (3, 3).

    Raises SingularJacobianError when |rho| < shoulder_tol_m (wrist above the shoulder, at horizontal
    distance d3 from axis 1) or |d4 c3 + a3 s3| < elbow_tol_m (arm straight, q3 near -87.31 degrees).
    """
    out = np.empty((3, 3))
    _inverse_into(geom, q[0], q[1], q[2], 0.0, shoulder_tol_m, elbow_tol_m, out)
    return out


def inverse_world_jacobian(
    geom: ArmGeometry,
    theta_B: float,
    q: np.ndarray,
    *,
    shoulder_tol_m: float = SHOULDER_SINGULARITY_TOL_M,
    elbow_tol_m: float = ELBOW_SINGULARITY_TOL_M,
) -> np.ndarray:
    """Closed-form J(theta_B, q)^-1 [rad/m], shape (3, 3); raises as `inverse_position_jacobian`."""
    out = np.empty((3, 3))
    _inverse_into(geom, q[0], q[1], q[2], theta_B, shoulder_tol_m, elbow_tol_m, out)
    return out


def world_jacobian(geom: ArmGeometry, theta_B: float, q: np.ndarray) -> np.ndarray:
    """J(theta_B, q) = Rz(theta_B) J_B(q), world frame [m/rad]. Shape (3, 3)."""
    return _rot_z(theta_B) @ position_jacobian(geom, q)


def base_motion_term(
    geom: ArmGeometry, theta_B: float, q: np.ndarray, v_B: float, omega_B: float
) -> np.ndarray:
    """F(theta_B, q, v_B, omega_B) [m/s]: the wrist's world velocity due to the base alone. Shape (3,).

    F = (v cos theta, v sin theta, 0) + omega e_z x (r_A - r_B); only the horizontal offset matters.
    """
    p = wrist_in_shoulder(geom, q)
    c, s = math.cos(theta_B), math.sin(theta_B)
    x_rel, y_rel = c * p[0] - s * p[1], s * p[0] + c * p[1]
    return np.array([v_B * c - omega_B * y_rel, v_B * s + omega_B * x_rel, 0.0])


def arm_joint_velocities(
    geom: ArmGeometry,
    theta_B: float,
    q: np.ndarray,
    r_A_dot: np.ndarray,
    v_B: float,
    omega_B: float,
    out: np.ndarray | None = None,
    *,
    shoulder_tol_m: float = SHOULDER_SINGULARITY_TOL_M,
    elbow_tol_m: float = ELBOW_SINGULARITY_TOL_M,
) -> np.ndarray:
    """Paper eq. (4): q_dot(1:3) = J^-1(theta_B, q) (r_A_dot - F) [rad/s], written into out (3,).

    r_A_dot is the desired world velocity of the wrist centre [m/s]. Allocates nothing when out is given.
    Raises SingularJacobianError as `inverse_position_jacobian` does.
    """
    if out is None:
        out = np.empty(3)
    out[0], out[1], out[2] = arm_joint_velocity_tuple(
        geom, theta_B, (q[0], q[1], q[2]), (r_A_dot[0], r_A_dot[1], r_A_dot[2]), v_B, omega_B,
        shoulder_tol_m=shoulder_tol_m, elbow_tol_m=elbow_tol_m)
    return out


def arm_joint_velocity_tuple(
    geom: ArmGeometry,
    theta_B: float,
    q,
    r_A_dot,
    v_B: float,
    omega_B: float,
    *,
    shoulder_tol_m: float = SHOULDER_SINGULARITY_TOL_M,
    elbow_tol_m: float = ELBOW_SINGULARITY_TOL_M,
) -> tuple[float, float, float]:
    """`arm_joint_velocities` on Python floats, returning (q1_dot, q2_dot, q3_dot) [rad/s]: the control
    loop's form (q and r_A_dot are sequences of floats; nothing but the tuple is allocated)."""
    q1, q2, q3 = float(q[0]), float(q[1]), float(q[2])
    c1, s1 = math.cos(q1), math.sin(q1)
    rho, z, w, u = planar_terms(geom, q2, q3)
    d3 = geom.d3
    _check_singular(geom, rho, q3, shoulder_tol_m, elbow_tol_m)
    # F, from the wrist's horizontal offset in the world frame.
    c, s = math.cos(theta_B), math.sin(theta_B)
    px, py = c1 * rho + d3 * s1, s1 * rho - d3 * c1
    x_rel, y_rel = c * px - s * py, s * px + c * py
    bx = r_A_dot[0] - (v_B * c - omega_B * y_rel)
    by = r_A_dot[1] - (v_B * s + omega_B * x_rel)
    bz = r_A_dot[2]
    # Into joint 1's rotated basis (e_r, e_t, e_z): angle theta_B + q1.
    ca, sa = math.cos(theta_B + q1), math.sin(theta_B + q1)
    b_r, b_t = ca * bx + sa * by, -sa * bx + ca * by
    D = geom.a2 * (geom.d4 * math.cos(q3) + geom.a3 * math.sin(q3))  # det of the (q2, q3) block
    x1 = b_t / rho
    rhs_r = b_r - d3 * x1
    return x1, (u * rhs_r + w * bz) / D, (-rho * rhs_r - z * bz) / D


def _check_singular(geom: ArmGeometry, rho: float, q3: float, shoulder_tol: float, elbow_tol: float) -> None:
    if abs(rho) < shoulder_tol:
        raise SingularJacobianError("shoulder", abs(rho), shoulder_tol)
    elbow = abs(geom.d4 * math.cos(q3) + geom.a3 * math.sin(q3))
    if elbow < elbow_tol:
        raise SingularJacobianError("elbow", elbow, elbow_tol)


def _inverse_into(
    geom: ArmGeometry, q1: float, q2: float, q3: float, theta_B: float,
    shoulder_tol: float, elbow_tol: float, out: np.ndarray,
) -> None:
    """(Rz(theta_B) J_B)^-1 into out (3, 3)."""
    rho, z, w, u = planar_terms(geom, q2, q3)
    _check_singular(geom, rho, q3, shoulder_tol, elbow_tol)
    d3 = geom.d3
    D = geom.a2 * (geom.d4 * math.cos(q3) + geom.a3 * math.sin(q3))
    # J'^-1 in the basis (e_r, e_t, e_z), then right-multiplied by Rz(theta_B + q1)^T.
    inv = (
        (0.0, 1.0 / rho, 0.0),
        (u / D, -d3 * u / (rho * D), w / D),
        (-rho / D, d3 / D, -z / D),
    )
    ca, sa = math.cos(theta_B + q1), math.sin(theta_B + q1)
    for i in range(3):
        r, t, zz = inv[i]
        out[i, 0] = r * ca - t * sa
        out[i, 1] = r * sa + t * ca
        out[i, 2] = zz


def _rot_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------------------------------
# Base


def unicycle_to_planar(theta_B: float, v_B: float, omega_B: float) -> tuple[float, float, float]:
    """Paper eq. (3): (v_B [m/s], omega_B [rad/s]) at heading theta_B [rad] to the planar joints'
    (x_dot [m/s], y_dot [m/s], yaw_dot [rad/s])."""
    return v_B * math.cos(theta_B), v_B * math.sin(theta_B), omega_B


# --------------------------------------------------------------------------------------------------
# The paper's special case (a3 = d3 = 0)


def paper_angles(q: np.ndarray) -> np.ndarray:
    """The paper's (alpha1, alpha2, alpha3) from standard DH q [rad] (zero offsets; docs/paper.md section 1)."""
    return np.array([q[0], -q[1], -(q[2] + math.pi / 2.0)])


def paper_determinant(l2: float, l3: float, alpha: np.ndarray) -> float:
    """The paper's det J_B = l2 l3 sin(alpha3) f_C(alpha), f_C = l3 cos(alpha2 + alpha3) + l2 cos(alpha2)."""
    f_C = l3 * math.cos(alpha[1] + alpha[2]) + l2 * math.cos(alpha[1])
    return l2 * l3 * math.sin(alpha[2]) * f_C
