"""Rotations as 3x3 matrices: the exponential and logarithm of SO(3), elementary rotations and roll-pitch-yaw.

Pure numpy (the layers up to control never import MuJoCo, whose mju_* helpers the simulation side uses).
A rotation R maps a frame's coordinates to the world's; rotation vectors v = theta n [rad] (axis n, angle
theta in [0, pi]) are its logarithm, R = exp([v]x) (Rodrigues).

The control loop's forms work on tuples of floats (vectors (x, y, z), matrices as three rows): numpy's
per-call overhead on 3-vectors (np.cross alone costs tens of microseconds) would dominate a control tick.
"""

from __future__ import annotations

import math

import numpy as np

_SMALL_ANGLE = 1e-8  # [rad] below this exp and log use their first-order forms
_NEAR_PI = 1e-4  # sin(theta) below this with cos(theta) < 0: the log's axis comes from the symmetric part


def skew(v) -> np.ndarray:
    """[v]x, the (3, 3) matrix with [v]x u = v x u."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def exp_so3(v) -> np.ndarray:
    """exp([v]x) for a rotation vector v [rad], (3, 3) (Rodrigues' formula)."""
    return np.array(exp_rows(v))


def exp_rows(v) -> tuple:
    """`exp_so3` as three row tuples: I + (sin t / t) K + ((1 - cos t) / t^2) K^2, K = [v]x, t = |v|."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    t2 = x * x + y * y + z * z
    if t2 < _SMALL_ANGLE * _SMALL_ANGLE:
        a, b = 1.0, 0.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    return ((1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y),
            (b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x),
            (b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)))


# --- tuple arithmetic (the control loop's forms) ---------------------------------------------------


def add(a, b) -> tuple:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b) -> tuple:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(k: float, a) -> tuple:
    return (k * a[0], k * a[1], k * a[2])


def dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b) -> tuple:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def mat_vec(A, v) -> tuple:
    """A v for A as three rows."""
    return (dot(A[0], v), dot(A[1], v), dot(A[2], v))


def mat_t_vec(A, v) -> tuple:
    """A^T v for A as three rows."""
    return (A[0][0] * v[0] + A[1][0] * v[1] + A[2][0] * v[2], A[0][1] * v[0] + A[1][1] * v[1] + A[2][1] * v[2],
            A[0][2] * v[0] + A[1][2] * v[1] + A[2][2] * v[2])


def mat_mul(A, B) -> tuple:
    """A B for matrices as three rows."""
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return tuple((a0 * b00 + a1 * b10 + a2 * b20, a0 * b01 + a1 * b11 + a2 * b21, a0 * b02 + a1 * b12 + a2 * b22)
                 for a0, a1, a2 in A)


def log_so3(R: np.ndarray) -> np.ndarray:
    """The rotation vector v (|v| in [0, pi] [rad]) with exp([v]x) = R, (3,). Accurate up to and at pi."""
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = 0.5 * math.sqrt(float(w @ w))  # sin(theta)
    c = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))  # cos(theta)
    theta = math.atan2(s, c)
    if s >= _NEAR_PI or c > 0.0:
        return (0.5 if s < _SMALL_ANGLE else theta / (2.0 * s)) * w
    # theta near pi: (R + R^T) / 2 = cos(theta) I + (1 - cos(theta)) n n^T gives n up to its sign.
    nn = (0.5 * (R + R.T) - c * np.eye(3)) / (1.0 - c)
    i = int(np.argmax(np.diag(nn)))
    n = nn[:, i] / math.sqrt(nn[i, i])
    if n @ w < 0.0:
        n = -n
    return theta * n


def rotation_angle(R: np.ndarray) -> float:
    """The angle [rad] in [0, pi] of the rotation R (the geodesic distance of R from the identity)."""
    w = (R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    s = 0.5 * math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    return math.atan2(s, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0))


def rotation_angles(R: np.ndarray) -> np.ndarray:
    """`rotation_angle` of each of the rotations R (n, 3, 3) [rad], (n,)."""
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    return np.arctan2(0.5 * np.linalg.norm(w, axis=1), 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll) [rad]: roll about x, then pitch about y, then yaw about z, all world axes."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def is_rotation(R: np.ndarray, tol: float = 1e-9) -> bool:
    """R is orthonormal with determinant +1, within tol."""
    return bool(np.allclose(R.T @ R, np.eye(3), atol=tol) and abs(np.linalg.det(R) - 1.0) < tol)
