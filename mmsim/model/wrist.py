"""The Puma560's spherical wrist: the tool's orientation, the rotational Jacobian of j4..j6 and its analytic
inverse, the wrist angles of an orientation, and the arm's angles for a wrist centre (docs/orientation.md).

Pure functions (no MuJoCo). Standard DH as in the model: link i+1 sits in link i at Tz(d_i) Tx(a_i)
Rx(alpha_i), alpha = (90, 0, -90, 90, -90, 0) deg. With phi = theta_B + q1 and q23 = q2 + q3, and since
Rx(90) Rz(a) Rx(-90) = Ry(-a), the frames in the world are

    R_w^3 = Rz(phi) Ry(-q23),     R_3^6 = Rz(q4) Ry(-q5) Rz(q6),     R_w^6 = R_w^3 R_3^6,

R_w^6 the tool frame (the `gripper` site's, z6 the tool axis). The joint axes: e_z (base yaw and j1),
z1 = z2 = Rz(phi) (0, -1, 0) (j2, j3), and in frame 3

    z3 = (0, 0, 1),   z4 = (s4, -c4, 0),   z5 = (-c4 s5, -s4 s5, c5).

The tool's angular velocity is omega = e_z (omega_B + q1_dot) + z1 (q2_dot + q3_dot) + J_w (q4..q6)_dot with
J_w = [z3 z4 z5]; det J_w = z3 . (z4 x z5) = -s5: singular at q5 = 0, where z3 and z5 align. Its inverse
has the cross products of the axes for rows, (z4 x z5, z5 x z3, z3 x z4) / det, which in frame 3 is

    q5_dot = s4 w_x - c4 w_y,   q6_dot = -(c4 w_x + s4 w_y) / s5,   q4_dot = w_z - c5 q6_dot

for the wrist's share w of the angular velocity, in frame 3. Within WRIST_SINGULARITY_DEG of q5 = 0 it is
damped least squares (`wrist_rates`).
"""

from __future__ import annotations

import math

import numpy as np

from mmsim.model.spec import ArmGeometry

# The wrist singularity: within this of q5 = 0 the inverse is damped least squares [deg].
WRIST_SINGULARITY_DEG = 10.0
WRIST_SINGULARITY_TOL = math.sin(math.radians(WRIST_SINGULARITY_DEG))  # on |sin q5|
# lambda on the singularity itself [rad/rad]: the wrist's rates stay below |w| / (2 lambda) there.
WRIST_DAMPING_MAX = 0.25


def frame3(theta_B: float, q) -> np.ndarray:
    """R_w^3 = Rz(theta_B + q1) Ry(-(q2 + q3)): the forearm's frame (z3 along j4's axis) in the world, (3, 3)."""
    cp, sp = math.cos(theta_B + q[0]), math.sin(theta_B + q[0])
    c, s = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    return np.array([[cp * c, -sp, -cp * s], [sp * c, cp, -sp * s], [s, 0.0, c]])


def wrist_rotation(q) -> np.ndarray:
    """R_3^6 = Rz(q4) Ry(-q5) Rz(q6), (3, 3)."""
    c4, s4 = math.cos(q[3]), math.sin(q[3])
    c5, s5 = math.cos(q[4]), math.sin(q[4])
    c6, s6 = math.cos(q[5]), math.sin(q[5])
    return np.array([
        [c4 * c5 * c6 - s4 * s6, -c4 * c5 * s6 - s4 * c6, -c4 * s5],
        [s4 * c5 * c6 + c4 * s6, -s4 * c5 * s6 + c4 * c6, -s4 * s5],
        [s5 * c6, -s5 * s6, c5],
    ])


def tool_rotation(theta_B: float, q) -> np.ndarray:
    """R_w^6: the tool frame (the `gripper` site's axes) in the world, (3, 3)."""
    return frame3(theta_B, q) @ wrist_rotation(q)


def tool_point(geom: ArmGeometry, base_pose, q, offset) -> np.ndarray:
    """The tool point [m], world: the wrist centre plus R_w^6 offset (offset [m] in the tool frame), (3,)."""
    from mmsim.model.kinematics import wrist_in_world

    return wrist_in_world(geom, base_pose, q) + tool_rotation(base_pose[2], q) @ np.asarray(offset, dtype=float)


def wrist_axes(theta_B: float, q) -> np.ndarray:
    """J_w = [z3 z4 z5], the world axes of j4, j5, j6 as columns: the wrist's rotational Jacobian, (3, 3)."""
    c4, s4 = math.cos(q[3]), math.sin(q[3])
    c5, s5 = math.cos(q[4]), math.sin(q[4])
    local = np.array([[0.0, s4, -c4 * s5], [0.0, -c4, -s4 * s5], [1.0, 0.0, c5]])
    return frame3(theta_B, q) @ local


def rotational_jacobian(theta_B: float, q) -> np.ndarray:
    """d omega / d(omega_B, q1_dot .. q6_dot): the tool's world angular velocity per unit of each rate, (3, 7)."""
    J = np.zeros((3, 7))
    J[2, 0] = J[2, 1] = 1.0  # the base's yaw and j1 turn about the world's z
    phi = theta_B + q[0]
    J[:, 2] = J[:, 3] = (math.sin(phi), -math.cos(phi), 0.0)  # z1 = z2
    J[:, 4:] = wrist_axes(theta_B, q)
    return J


def arm_angular_velocity(theta_B: float, q, q_dot123, omega_B: float) -> tuple[float, float, float]:
    """The tool's world angular velocity [rad/s] from the base's yaw and j1..j3 alone:
    e_z (omega_B + q1_dot) + z1 (q2_dot + q3_dot)."""
    phi = theta_B + q[0]
    r = q_dot123[1] + q_dot123[2]
    return math.sin(phi) * r, -math.cos(phi) * r, omega_B + q_dot123[0]


def wrist_determinant(q) -> float:
    """det J_w = z3 . (z4 x z5) = -sin q5."""
    return -math.sin(q[4])


def wrist_rates(theta_B: float, q, omega) -> tuple[tuple[float, float, float], bool]:
    """((q4, q5, q6)_dot [rad/s], singular): the wrist rates that turn the tool at the world angular velocity
    omega [rad/s] (the wrist's share: the arm's and the base's already taken off), the analytic inverse of
    the module docstring. Within WRIST_SINGULARITY_TOL of s5 = 0 (singular is True) damped least squares,
    x = J^T (J J^T + lambda^2 I)^-1 omega with lambda^2 = WRIST_DAMPING_MAX^2 (1 - (|s5| / tol)^2): 0 at the
    tolerance (continuous there), WRIST_DAMPING_MAX on the singularity."""
    cp, sp = math.cos(theta_B + q[0]), math.sin(theta_B + q[0])
    c, s = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    # omega in frame 3: (R_w^3)^T omega
    wx = c * (cp * omega[0] + sp * omega[1]) + s * omega[2]
    wy = -sp * omega[0] + cp * omega[1]
    wz = -s * (cp * omega[0] + sp * omega[1]) + c * omega[2]
    c4, s4 = math.cos(q[3]), math.sin(q[3])
    c5, s5 = math.cos(q[4]), math.sin(q[4])
    m = abs(s5)
    if m >= WRIST_SINGULARITY_TOL:
        q6 = -(c4 * wx + s4 * wy) / s5
        return (wz - c5 * q6, s4 * wx - c4 * wy, q6), False
    share = m / WRIST_SINGULARITY_TOL
    lam2 = WRIST_DAMPING_MAX**2 * (1.0 - share * share)
    J = np.array([[0.0, s4, -c4 * s5], [0.0, -c4, -s4 * s5], [1.0, 0.0, c5]])  # J_w in frame 3
    x = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(3), np.array((wx, wy, wz)))
    return (float(x[0]), float(x[1]), float(x[2])), True


def wrist_angles(R36: np.ndarray) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The two wrist solutions (q4, q5, q6) [rad] of R_3^6 = Rz(q4) Ry(-q5) Rz(q6): q5 >= 0 first, then its
    mirror (q4 + pi, -q5, q6 + pi), angles in (-pi, pi]. On the singularity (q5 = 0) only q4 + q6 is
    determined: q4 = 0 is taken."""
    c5 = max(-1.0, min(1.0, float(R36[2, 2])))
    s5 = math.hypot(R36[0, 2], R36[1, 2])  # >= 0: the first branch
    q5 = math.atan2(s5, c5)
    if s5 < 1e-12:
        q4, q6 = 0.0, math.atan2(R36[1, 0], R36[0, 0]) * (1.0 if c5 > 0 else -1.0)
    else:
        q4 = math.atan2(-R36[1, 2], -R36[0, 2])
        q6 = math.atan2(-R36[2, 1], R36[2, 0])
    mirror = (math.remainder(q4 + math.pi, 2 * math.pi), -q5, math.remainder(q6 + math.pi, 2 * math.pi))
    return (q4, q5, q6), mirror


def arm_angles(geom: ArmGeometry, p, shoulder: float, elbow: float) -> tuple[float, float, float] | None:
    """(q1, q2, q3) [rad] that put the wrist centre at p [m] (from the shoulder, base axes) on the branch
    (sign of rho, sign of sin(q3 + beta)) = (shoulder, elbow), with q2 and q3 wrapped up from their lower
    limits; None when p is out of reach (closer than d3 to axis 1, or beyond the straight arm)."""
    r2 = p[0] * p[0] + p[1] * p[1]
    if r2 <= geom.d3 * geom.d3:
        return None
    rho = math.copysign(math.sqrt(r2 - geom.d3 * geom.d3), shoulder)
    q1 = math.atan2(p[1], p[0]) - math.atan2(-geom.d3, rho)
    L = math.hypot(geom.a3, geom.d4)
    beta = math.atan2(geom.d4, geom.a3)  # a3 c23 - d4 s23 = L cos(q23 + beta)
    cos_rel = (rho * rho + p[2] * p[2] - geom.a2**2 - L * L) / (2.0 * geom.a2 * L)
    if abs(cos_rel) > 1.0:
        return None
    rel = math.copysign(math.acos(cos_rel), elbow)  # q3 + beta
    q2 = math.atan2(p[2], rho) - math.atan2(L * math.sin(rel), geom.a2 + L * math.cos(rel))
    wrap = lambda a, lo: lo + (a - lo) % (2.0 * math.pi)  # noqa: E731
    return (math.remainder(q1, 2.0 * math.pi), wrap(q2, geom.q_min[1]), wrap(rel - beta, geom.q_min[2]))
