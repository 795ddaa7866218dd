"""Gripper reference paths r_Ad(s) = (p_A(s), q_A(s), h_A(s)) in the world frame.

Every path maps a parameter s in [0, s_end] to a point (x, y, z) [m] in the world frame (z up), with
exact first and second derivatives d/ds and d2/ds2 (closed form, no finite differences).

The arm's virtual vehicle (paper section 3.2, Algorithm 3.2) advances s at
    s_dot = S_AB c_A exp(-alpha_A rho_A) v_A0 / sqrt(p_A'^2 + q_A'^2),
so s need not be arc length, but the horizontal speed sqrt(p'^2 + q'^2) must never vanish; the
coordination terms (section 3.3) use the heading atan2(q_A', p_A'). Units of s:

- `Line`, `Arc`, `Polyline`: horizontal arc length [m], so sqrt(p'^2 + q'^2) == 1.
- `Spline`: cumulative horizontal chord length between waypoints [m] (speed near, not exactly, 1).
- `Sine`: distance along the sine's axis [m] (not arc length; speed >= 1).
- `FigureEight`: the curve's angle parameter [rad] (speed varies, bounded away from zero).

Invalid parameters raise `mmsim.errors.PathError`, which names the constructor parameter.

`Path.third_derivative` (d3/ds3, in closed form too) is what an orientation that follows the path's tangent
needs for the exact second derivative of the wrist's path (`mmsim.paths.tool`).

`Path.eval_into` is the hot-loop entry point: it writes into a caller-owned (3, 3) array and
allocates no numpy arrays. s outside [0, s_end] is clamped; the derivatives returned there are the
ones at the end point (not zero), so the horizontal speed stays nonzero.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence

import numpy as np

from mmsim.errors import PathError

Point2 = tuple[float, float]
Point3 = tuple[float, float, float]

EPS_LENGTH = 1e-9  # [m] horizontal distances below this count as zero.
# [m] a path's lengths (radii, wavelengths, half widths, ...): shorter ones make curvatures that no wrist can
# follow and, near the smallest floats, that are not even finite; longer ones leave the world's bounds.
MIN_LENGTH_M, MAX_LENGTH_M = 1e-6, 1e5
EPS_TURN = 1e-6  # [rad] Polyline turns within this of 0 (collinear) or pi (reversal) are rejected.


# --- validation -----------------------------------------------------------------------------------


def real(name: str, value: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise PathError(name, f"must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise PathError(name, f"must be finite, got {value!r}")
    return x


def positive(name: str, value: float) -> float:
    x = real(name, value)
    if x <= 0.0:
        raise PathError(name, f"must be > 0, got {x}")
    return x


def length_m(name: str, value: float) -> float:
    """A length [m] in [MIN_LENGTH_M, MAX_LENGTH_M]: everything derived from it (curvature) stays finite."""
    x = positive(name, value)
    if not MIN_LENGTH_M <= x <= MAX_LENGTH_M:
        raise PathError(name, f"must be in [{MIN_LENGTH_M:g}, {MAX_LENGTH_M:g}] m, got {x}")
    return x


def point(name: str, value: Sequence[float], dim: int, index: int | None = None) -> tuple[float, ...]:
    try:
        p = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise PathError(name, f"must be {dim} numbers, got {value!r}", index) from None
    if len(p) != dim:
        raise PathError(name, f"must have {dim} coordinates, got {len(p)}", index)
    if not all(math.isfinite(v) for v in p):
        raise PathError(name, f"must be finite, got {p}", index)
    return p


def points(name: str, value: Sequence[Sequence[float]], min_count: int) -> tuple[Point3, ...]:
    pts = tuple(point(name, p, 3, i) for i, p in enumerate(value))
    if len(pts) < min_count:
        raise PathError(name, f"must have at least {min_count} points, got {len(pts)}")
    for i in range(len(pts) - 1):
        (x0, y0, _), (x1, y1, _) = pts[i], pts[i + 1]
        if math.hypot(x1 - x0, y1 - y0) < EPS_LENGTH:
            raise PathError(name, f"and {name}[{i + 1}] coincide horizontally", i)
    return pts


def init_fields(obj: object, **values: object) -> None:
    """Set fields of a frozen dataclass from __post_init__."""
    for name, value in values.items():
        object.__setattr__(obj, name, value)


# --- hot-loop writers: scalar math, element-wise stores into out (3, 3) ---------------------------
# (no min()/max() in the hot loop: they build an argument tuple on every call)


def clamp(s: float, s_end: float) -> float:
    return 0.0 if s < 0.0 else (s_end if s > s_end else s)


def write_xy(out, ox, oy, c, s, x, y, x1, y1, x2, y2) -> None:
    """Local planar curve (x, y) and its derivatives, rotated by (c, s) = (cos, sin) and shifted."""
    out[0, 0] = ox + c * x - s * y
    out[0, 1] = oy + s * x + c * y
    out[1, 0] = c * x1 - s * y1
    out[1, 1] = s * x1 + c * y1
    out[2, 0] = c * x2 - s * y2
    out[2, 1] = s * x2 + c * y2


def write_arc_xy(out, cx, cy, radius, theta0, sign, u) -> None:
    """Circle about (cx, cy) from angle theta0, u = arc length [m], sign = +1 ccw / -1 cw."""
    theta = theta0 + sign * u / radius
    c, s = math.cos(theta), math.sin(theta)
    out[0, 0] = cx + radius * c
    out[0, 1] = cy + radius * s
    out[1, 0] = -sign * s
    out[1, 1] = sign * c
    out[2, 0] = -c / radius
    out[2, 1] = -s / radius


def arc_third_xy(radius, theta0, sign, u) -> tuple[float, float]:
    """d3/du3 of `write_arc_xy`'s circle: (sign sin(theta) / r^2, -sign cos(theta) / r^2)."""
    theta = theta0 + sign * u / radius
    return sign * math.sin(theta) / (radius * radius), -sign * math.cos(theta) / (radius * radius)


def write_z(out, z0, grade, bend, u) -> None:
    """Height z0 + grade u + bend u^2 / 2."""
    out[0, 2] = z0 + u * (grade + 0.5 * bend * u)
    out[1, 2] = grade + bend * u
    out[2, 2] = bend


def write_cubic(out, j, coefs, t) -> None:
    """Column j from the cubic a + b t + c t^2 + d t^3, coefs = (a, b, c, d)."""
    a, b, c, d = coefs
    out[0, j] = a + t * (b + t * (c + t * d))
    out[1, j] = b + t * (2.0 * c + 3.0 * d * t)
    out[2, j] = 2.0 * c + 6.0 * d * t


# --- base -----------------------------------------------------------------------------------------


class Path(abc.ABC):
    """A gripper reference path s -> (x, y, z) [m] in the world frame, s in [0, s_end]."""

    @property
    @abc.abstractmethod
    def s_end(self) -> float:
        """Final parameter value (units per path type, see the module docstring)."""

    @abc.abstractmethod
    def eval_into(self, s: float, out: np.ndarray) -> None:
        """Write position [m], d/ds, d2/ds2 at clamp(s, 0, s_end) into rows 0, 1, 2 of out (3, 3).

        Allocates no numpy arrays: safe to call every control tick.
        """

    def evaluate(self, s: float) -> np.ndarray:
        """Rows: position, first and second derivative at s. (3, 3)"""
        out = np.empty((3, 3))
        self.eval_into(s, out)
        return out

    def position(self, s: float) -> np.ndarray:
        """(x, y, z) [m] at s. (3,)"""
        return self.evaluate(s)[0]

    def first_derivative(self, s: float) -> np.ndarray:
        """(p', q', h') at s. (3,)"""
        return self.evaluate(s)[1]

    def second_derivative(self, s: float) -> np.ndarray:
        """(p'', q'', h'') at s. (3,)"""
        return self.evaluate(s)[2]

    def third_derivative(self, s: float) -> np.ndarray:
        """(p''', q''', h''') at clamp(s, 0, s_end), closed form. (3,)"""
        raise PathError("path", f"{type(self).__name__} has no third derivative")

    def _evaluate_samples(self, n: int) -> np.ndarray:
        if n < 2:
            raise PathError("n", f"must be >= 2, got {n}")
        result = np.empty((n, 3, 3))
        for i, s in enumerate(np.linspace(0.0, self.s_end, n)):
            self.eval_into(float(s), result[i])
        return result  # (n, 3, 3)

    def sample(self, n: int) -> np.ndarray:
        """Positions [m] at n evenly spaced s in [0, s_end]. (n, 3)"""
        return self._evaluate_samples(n)[:, 0, :]

    def min_horizontal_speed(self, n: int = 2001) -> float:
        """Minimum of sqrt(p'^2 + q'^2) over n samples; the paper requires it to be nonzero."""
        d1 = self._evaluate_samples(n)[:, 1, :]
        return float(np.min(np.hypot(d1[:, 0], d1[:, 1])))

    def max_speed(self, n: int = 2001) -> float:
        """Maximum of the 3-D speed |dr/ds| over n samples; s_end times it bounds the path's length."""
        return float(np.max(np.linalg.norm(self._evaluate_samples(n)[:, 1, :], axis=1)))

    def z_range(self, n: int = 2001) -> tuple[float, float]:
        """(z_min, z_max) [m] over n samples."""
        z = self._evaluate_samples(n)[:, 0, 2]
        return float(z.min()), float(z.max())

    def horizontal_length(self, n: int = 2001) -> float:
        """Length [m] of the path's projection on the (x, y) plane, as a sum of n - 1 chords."""
        xy = self._evaluate_samples(n)[:, 0, :2]
        return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))
