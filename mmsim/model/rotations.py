"""Rotations as 3x3 matrices: the exponential and logarithm of SO(3), elementary rotations and roll-pitch-yaw.

Pure numpy (the layers up to control never import MuJoCo, whose mju_* helpers the simulation side uses).
A rotation R maps a frame's coordinates to the world's; rotation vectors v = theta n [rad] (axis n, angle
theta in [0, pi]) are its logarithm, R = exp([v]x) (Rodrigues).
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
    theta = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    K = skew(v)
    if theta < _SMALL_ANGLE:
        return np.eye(3) + K
    return np.eye(3) + (math.sin(theta) / theta) * K + ((1.0 - math.cos(theta)) / (theta * theta)) * (K @ K)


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
