"""`Transformed`: any gripper path moved by a rigid motion of the floor plane (a turn about a vertical axis,
optionally after a mirror image), heights unchanged; `TransformedOrientation`: a tool task's orientation
moved with it. Conventions: `mmsim.paths.base`, `mmsim.paths.orientation`.

The motion maps a point (x, y) to Q (x, y) + b with Q orthogonal: Q = R(angle) M, M = diag(1, -1) when
mirrored (y -> -y about the pivot) and the identity otherwise, b = pivot - Q pivot. Derivatives d/ds are
vectors: they take Q alone. s, s_end and |(p', q')| are those of the original path.

In space the motion is r -> T r + (b, 0) with T = [[Q, 0], [0, 1]] (det T = -1 when mirrored). A tool frame
R (its columns the tool's axes) moves to T R S, S = diag(1, -1, 1) when mirrored and I otherwise: the tool's
x and z axes move with the world, and y is flipped to keep the frame right-handed (det T R S = +1). Its
rates move as axial vectors, w -> det(T) T w (since T [w]x T^T = [det(T) T w]x), and a tool offset o (in the
tool frame) becomes S o, so the tool point T R S S o = T R o moves with the world too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mmsim.paths.base import Path, Point2, init_fields, point, real
from mmsim.paths.orientation import Orientation


@dataclass(frozen=True)
class PlanarMotion:
    """(x, y) -> R(angle_rad) M ((x, y) - pivot) + pivot, M the mirror y -> -y when `mirror`; z unchanged.

    A pose's yaw theta [rad] becomes angle_rad - theta when mirrored, angle_rad + theta otherwise.
    """

    angle_rad: float = 0.0
    mirror: bool = False
    pivot: Point2 = (0.0, 0.0)

    def __post_init__(self) -> None:
        init_fields(self, angle_rad=real("angle_rad", self.angle_rad), mirror=bool(self.mirror),
                    pivot=point("pivot", self.pivot, 2))

    @property
    def matrix(self) -> tuple[float, float, float, float]:
        """Q as (q00, q01, q10, q11)."""
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        return (c, -s, s, c) if not self.mirror else (c, s, s, -c)

    def vector(self, vx: float, vy: float) -> tuple[float, float]:
        """Q (vx, vy): a direction, a velocity or a force."""
        q00, q01, q10, q11 = self.matrix
        return (q00 * vx + q01 * vy, q10 * vx + q11 * vy)

    def point(self, x: float, y: float) -> tuple[float, float]:
        """Q ((x, y) - pivot) + pivot [m]."""
        px, py = self.pivot
        dx, dy = self.vector(x - px, y - py)
        return (px + dx, py + dy)

    def yaw(self, theta: float) -> float:
        """The heading [rad] of the direction theta after the motion."""
        return self.angle_rad - theta if self.mirror else self.angle_rad + theta

    @property
    def offset(self) -> tuple[float, float]:
        """b = pivot - Q pivot [m]: the motion is (x, y) -> Q (x, y) + b."""
        q00, q01, q10, q11 = self.matrix
        px, py = self.pivot
        return (px - q00 * px - q01 * py, py - q10 * px - q11 * py)

    @property
    def space_matrix(self) -> np.ndarray:
        """T = [[Q, 0], [0, 1]], the motion's linear part in space, (3, 3)."""
        q00, q01, q10, q11 = self.matrix
        return np.array([[q00, q01, 0.0], [q10, q11, 0.0], [0.0, 0.0, 1.0]])

    @property
    def frame_flip(self) -> np.ndarray:
        """S = diag(1, -1, 1) when mirrored, else I: a tool frame R moves to T R S (the module docstring), (3, 3)."""
        return np.diag([1.0, -1.0 if self.mirror else 1.0, 1.0])


@dataclass(frozen=True)
class Transformed(Path):
    """`path` moved by `motion` (a `PlanarMotion`); heights and the parameter s unchanged."""

    path: Path
    motion: PlanarMotion
    _q: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)
    _b: tuple[float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        init_fields(self, _q=self.motion.matrix, _b=self.motion.offset)

    @property
    def s_end(self) -> float:
        return self.path.s_end

    def eval_into(self, s: float, out: np.ndarray) -> None:
        self.path.eval_into(s, out)
        q00, q01, q10, q11 = self._q
        for row in range(3):
            x, y = out[row, 0], out[row, 1]
            out[row, 0] = q00 * x + q01 * y
            out[row, 1] = q10 * x + q11 * y
        out[0, 0] += self._b[0]
        out[0, 1] += self._b[1]

    def third_derivative(self, s: float) -> np.ndarray:
        q00, q01, q10, q11 = self._q
        x, y, z = self.path.third_derivative(s).tolist()
        return np.array((q00 * x + q01 * y, q10 * x + q11 * y, z))


class TransformedOrientation(Orientation):
    """The orientation `inner` moved by `motion` (a `PlanarMotion`): R'(s) = T R(s) S, w' = det(T) T w,
    w1' = det(T) T w1 (the module docstring). When `inner` follows the path, it is handed the rows of the
    path it was made for: the moved path's rows moved back, r = Q^T (r' - b) and Q^T d for the derivatives
    (heights unchanged)."""

    def __init__(self, inner: Orientation, motion: PlanarMotion):
        self.inner, self.motion = inner, motion
        self.uses_path = inner.uses_path
        self._q, self._b = motion.matrix, motion.offset
        self._det = -1.0 if motion.mirror else 1.0

    def __repr__(self) -> str:
        return f"TransformedOrientation({self.inner!r}, {self.motion!r})"

    def _inner_rows(self, d):
        """The rows of the path `inner` was made for: Q^T (r - b), Q^T d (Q's columns dotted with the row)."""
        if not self.uses_path:
            return d
        q00, q01, q10, q11 = self._q
        (x, y, z), rows = d[0], d[1:]
        x, y = x - self._b[0], y - self._b[1]
        return [(q00 * x + q10 * y, q01 * x + q11 * y, z),
                *((q00 * a + q10 * b, q01 * a + q11 * b, c) for a, b, c in rows)]

    def _moved(self, R) -> tuple:
        """T R S as three rows."""
        q00, q01, q10, q11 = self._q
        (r0, r1, r2), flip = R, self._det  # S's middle entry: -1 when mirrored, the same sign as det T
        return ((q00 * r0[0] + q01 * r1[0], flip * (q00 * r0[1] + q01 * r1[1]), q00 * r0[2] + q01 * r1[2]),
                (q10 * r0[0] + q11 * r1[0], flip * (q10 * r0[1] + q11 * r1[1]), q10 * r0[2] + q11 * r1[2]),
                (r2[0], flip * r2[1], r2[2]))

    def rotation(self, s, d):
        return self._moved(self.inner.rotation(s, self._inner_rows(d)))

    def frame(self, s, d):
        q00, q01, q10, q11 = self._q
        R, w0, w1 = self.inner.frame(s, self._inner_rows(d))
        k = self._det
        return (self._moved(R), (k * (q00 * w0[0] + q01 * w0[1]), k * (q10 * w0[0] + q11 * w0[1]), k * w0[2]),
                (k * (q00 * w1[0] + q01 * w1[1]), k * (q10 * w1[0] + q11 * w1[1]), k * w1[2]))
