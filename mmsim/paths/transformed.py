"""`Transformed`: any gripper path moved by a rigid motion of the floor plane (a turn about a vertical axis,
optionally after a mirror image), heights unchanged. Conventions: `mmsim.paths.base`.

The motion maps a point (x, y) to Q (x, y) + b with Q orthogonal: Q = R(angle) M, M = diag(1, -1) when
mirrored (y -> -y about the pivot) and the identity otherwise, b = pivot - Q pivot. Derivatives d/ds are
vectors: they take Q alone. s, s_end and |(p', q')| are those of the original path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mmsim.paths.base import Path, Point2, init_fields, point, real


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


@dataclass(frozen=True)
class Transformed(Path):
    """`path` moved by `motion` (a `PlanarMotion`); heights and the parameter s unchanged."""

    path: Path
    motion: PlanarMotion
    _q: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)
    _b: tuple[float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        q = self.motion.matrix
        px, py = self.motion.pivot
        b = (px - q[0] * px - q[1] * py, py - q[2] * px - q[3] * py)
        init_fields(self, _q=q, _b=b)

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
