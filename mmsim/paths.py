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

`Path.eval_into` is the hot-loop entry point: it writes into a caller-owned (3, 3) array and
allocates no numpy arrays. s outside [0, s_end] is clamped; the derivatives returned there are the
ones at the end point (not zero), so the horizontal speed stays nonzero.
"""

from __future__ import annotations

import abc
import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

Point2 = tuple[float, float]
Point3 = tuple[float, float, float]

_EPS_LENGTH = 1e-9  # [m] horizontal distances below this count as zero.
_EPS_TURN = 1e-6  # [rad] Polyline turns within this of 0 (collinear) or pi (reversal) are rejected.


# --- validation -----------------------------------------------------------------------------------


def _real(name: str, value: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


def _positive(name: str, value: float) -> float:
    x = _real(name, value)
    if x <= 0.0:
        raise ValueError(f"{name} must be > 0, got {x}")
    return x


def _point(name: str, value: Sequence[float], dim: int) -> tuple[float, ...]:
    try:
        p = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {dim} numbers, got {value!r}") from None
    if len(p) != dim:
        raise ValueError(f"{name} must have {dim} coordinates, got {len(p)}")
    if not all(math.isfinite(v) for v in p):
        raise ValueError(f"{name} must be finite, got {p}")
    return p


def _points(name: str, value: Sequence[Sequence[float]], min_count: int) -> tuple[Point3, ...]:
    pts = tuple(_point(f"{name}[{i}]", p, 3) for i, p in enumerate(value))
    if len(pts) < min_count:
        raise ValueError(f"{name} must have at least {min_count} points, got {len(pts)}")
    for i in range(len(pts) - 1):
        (x0, y0, _), (x1, y1, _) = pts[i], pts[i + 1]
        if math.hypot(x1 - x0, y1 - y0) < _EPS_LENGTH:
            raise ValueError(f"{name}[{i}] and {name}[{i + 1}] coincide horizontally")
    return pts


def _init(obj: object, **values: object) -> None:
    """Set fields of a frozen dataclass from __post_init__."""
    for name, value in values.items():
        object.__setattr__(obj, name, value)


# --- hot-loop writers: scalar math, element-wise stores into out (3, 3) ---------------------------
# (no min()/max() in the hot loop: they build an argument tuple on every call)


def _clamp(s: float, s_end: float) -> float:
    return 0.0 if s < 0.0 else (s_end if s > s_end else s)


def _write_xy(out, ox, oy, c, s, x, y, x1, y1, x2, y2) -> None:
    """Local planar curve (x, y) and its derivatives, rotated by (c, s) = (cos, sin) and shifted."""
    out[0, 0] = ox + c * x - s * y
    out[0, 1] = oy + s * x + c * y
    out[1, 0] = c * x1 - s * y1
    out[1, 1] = s * x1 + c * y1
    out[2, 0] = c * x2 - s * y2
    out[2, 1] = s * x2 + c * y2


def _write_arc_xy(out, cx, cy, radius, theta0, sign, u) -> None:
    """Circle about (cx, cy) from angle theta0, u = arc length [m], sign = +1 ccw / -1 cw."""
    theta = theta0 + sign * u / radius
    c, s = math.cos(theta), math.sin(theta)
    out[0, 0] = cx + radius * c
    out[0, 1] = cy + radius * s
    out[1, 0] = -sign * s
    out[1, 1] = sign * c
    out[2, 0] = -c / radius
    out[2, 1] = -s / radius


def _write_z(out, z0, grade, bend, u) -> None:
    """Height z0 + grade u + bend u^2 / 2."""
    out[0, 2] = z0 + u * (grade + 0.5 * bend * u)
    out[1, 2] = grade + bend * u
    out[2, 2] = bend


def _write_cubic(out, j, coefs, t) -> None:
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

    def _evaluate_samples(self, n: int) -> np.ndarray:
        if n < 2:
            raise ValueError(f"n must be >= 2, got {n}")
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

    def z_range(self, n: int = 2001) -> tuple[float, float]:
        """(z_min, z_max) [m] over n samples."""
        z = self._evaluate_samples(n)[:, 0, 2]
        return float(z.min()), float(z.max())

    def horizontal_length(self, n: int = 2001) -> float:
        """Length [m] of the path's projection on the (x, y) plane, as a sum of n - 1 chords."""
        xy = self._evaluate_samples(n)[:, 0, :2]
        return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


# --- paths ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Line(Path):
    """Straight line from start to end [m]; s = horizontal arc length [m], z linear in s."""

    start: Point3
    end: Point3
    _length: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        start, end = _point("start", self.start, 3), _point("end", self.end, 3)
        length = math.hypot(end[0] - start[0], end[1] - start[1])
        if length < _EPS_LENGTH:
            raise ValueError(f"end must differ horizontally from start, both at {start[:2]}")
        _init(self, start=start, end=end, _length=length)

    @property
    def s_end(self) -> float:
        return self._length

    def eval_into(self, s: float, out: np.ndarray) -> None:
        u = _clamp(s, self._length)
        (x0, y0, z0), (x1, y1, z1), length = self.start, self.end, self._length
        _write_xy(out, x0, y0, (x1 - x0) / length, (y1 - y0) / length, u, 0.0, 1.0, 0.0, 0.0, 0.0)
        _write_z(out, z0, (z1 - z0) / length, 0.0, u)


@dataclass(frozen=True)
class Arc(Path):
    """Circular arc about center (x, y) [m], with z linear from z_start to z_end [m] (a helix).

    Starts at angle start_angle_rad [rad] from the +x axis and sweeps sweep_rad [rad] (> 0
    counter-clockwise, < 0 clockwise, 2 pi a full circle). s = horizontal arc length [m].
    """

    center: Point2
    radius: float
    start_angle_rad: float
    sweep_rad: float
    z_start: float
    z_end: float | None = None

    def __post_init__(self) -> None:
        sweep = _real("sweep_rad", self.sweep_rad)
        if sweep == 0.0:
            raise ValueError("sweep_rad must be nonzero, got 0.0")
        z_start = _real("z_start", self.z_start)
        z_end = z_start if self.z_end is None else _real("z_end", self.z_end)
        _init(self, center=_point("center", self.center, 2), sweep_rad=sweep,
              radius=_positive("radius", self.radius),
              start_angle_rad=_real("start_angle_rad", self.start_angle_rad),
              z_start=z_start, z_end=z_end)

    @property
    def s_end(self) -> float:
        return self.radius * abs(self.sweep_rad)

    def eval_into(self, s: float, out: np.ndarray) -> None:
        s_end = self.radius * abs(self.sweep_rad)
        u = _clamp(s, s_end)
        cx, cy = self.center
        sign = 1.0 if self.sweep_rad > 0.0 else -1.0
        _write_arc_xy(out, cx, cy, self.radius, self.start_angle_rad, sign, u)
        _write_z(out, self.z_start, (self.z_end - self.z_start) / s_end, 0.0, u)


@dataclass(frozen=True)
class Sine(Path):
    """Sine wave about the axis from start (x, y) [m] along heading_rad [rad], at height z [m].

    Lateral offset (to the left of the axis) amplitude sin(2 pi u / wavelength) [m], u the distance
    along the axis. s = u [m], in [0, length]; not arc length (horizontal speed >= 1).
    """

    start: Point2
    heading_rad: float
    length: float
    amplitude: float
    wavelength: float
    z: float

    def __post_init__(self) -> None:
        if _real("amplitude", self.amplitude) < 0.0:
            raise ValueError(f"amplitude must be >= 0, got {self.amplitude}")
        _init(self, start=_point("start", self.start, 2), z=_real("z", self.z),
              heading_rad=_real("heading_rad", self.heading_rad), amplitude=float(self.amplitude),
              length=_positive("length", self.length),
              wavelength=_positive("wavelength", self.wavelength))

    @property
    def s_end(self) -> float:
        return self.length

    def eval_into(self, s: float, out: np.ndarray) -> None:
        u = _clamp(s, self.length)
        k = 2.0 * math.pi / self.wavelength  # [rad/m]
        a, sn, cs = self.amplitude, math.sin(k * u), math.cos(k * u)
        x0, y0 = self.start
        c, s_ = math.cos(self.heading_rad), math.sin(self.heading_rad)
        _write_xy(out, x0, y0, c, s_, u, a * sn, 1.0, a * k * cs, 0.0, -a * k * k * sn)
        _write_z(out, self.z, 0.0, 0.0, u)


@dataclass(frozen=True)
class FigureEight(Path):
    """Lemniscate of Gerono about center (x, y) [m] at height z [m].

    In axes rotated by heading_rad [rad]: x = half_width sin t, y = half_height sin t cos t, with
    t = start_angle_rad + s. s = t - start_angle_rad [rad], s_end = 2 pi laps. The horizontal
    derivatives (half_width cos t, half_height cos 2t) never vanish together.
    """

    center: Point2
    half_width: float
    half_height: float
    z: float
    heading_rad: float = 0.0
    start_angle_rad: float = 0.0
    laps: float = 1.0

    def __post_init__(self) -> None:
        _init(self, center=_point("center", self.center, 2), z=_real("z", self.z),
              half_width=_positive("half_width", self.half_width),
              half_height=_positive("half_height", self.half_height),
              heading_rad=_real("heading_rad", self.heading_rad),
              start_angle_rad=_real("start_angle_rad", self.start_angle_rad),
              laps=_positive("laps", self.laps))

    @property
    def s_end(self) -> float:
        return 2.0 * math.pi * self.laps

    def eval_into(self, s: float, out: np.ndarray) -> None:
        t = self.start_angle_rad + _clamp(s, 2.0 * math.pi * self.laps)
        a, b = self.half_width, self.half_height
        st, ct, s2t, c2t = math.sin(t), math.cos(t), math.sin(2.0 * t), math.cos(2.0 * t)
        cx, cy = self.center
        c, s_ = math.cos(self.heading_rad), math.sin(self.heading_rad)
        x, y = a * st, 0.5 * b * s2t
        _write_xy(out, cx, cy, c, s_, x, y, a * ct, b * c2t, -x, -4.0 * y)
        _write_z(out, self.z, 0.0, 0.0, 0.0)


def _solve_tridiagonal(sub, diag, sup, rhs) -> np.ndarray:
    """Thomas algorithm for a diagonally dominant system; sub[0] and sup[-1] are unused.

    sub, diag, sup (m,), rhs (m, k) -> solution (m, k).
    """
    m = len(diag)
    c = np.zeros(m)
    d = np.array(rhs, dtype=float)
    c[0], d[0] = sup[0] / diag[0], d[0] / diag[0]
    for i in range(1, m):
        denom = diag[i] - sub[i] * c[i - 1]
        c[i] = sup[i] / denom if i < m - 1 else 0.0
        d[i] = (d[i] - sub[i] * d[i - 1]) / denom
    for i in range(m - 2, -1, -1):
        d[i] -= c[i] * d[i + 1]
    return d


@dataclass(frozen=True)
class Spline(Path):
    """Natural cubic spline (C2) through 3-D waypoints [m], each coordinate a cubic in s.

    s = cumulative horizontal chord length [m]; waypoint i is at s = knots[i]. Natural ends (zero
    second derivative at s = 0 and s_end); two waypoints give a straight line.
    """

    waypoints: tuple[Point3, ...]
    knots: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _coefs: tuple = field(init=False, repr=False, compare=False)  # [segment][axis] = (a, b, c, d)

    def __post_init__(self) -> None:
        pts = _points("waypoints", self.waypoints, 2)
        y = np.array(pts)  # (n, 3)
        h = np.hypot(*np.diff(y[:, :2], axis=0).T)  # (n - 1,) horizontal chords
        knots = np.concatenate(([0.0], np.cumsum(h)))
        slope = np.diff(y, axis=0) / h[:, None]  # (n - 1, 3)
        m = np.zeros_like(y)  # second derivatives at the knots, zero at the ends
        if len(pts) > 2:
            m[1:-1] = _solve_tridiagonal(h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:],
                                         6.0 * np.diff(slope, axis=0))
        b = slope - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0
        d = np.diff(m, axis=0) / (6.0 * h[:, None])
        coefs = np.stack([y[:-1], b, 0.5 * m[:-1], d], axis=-1)  # (n - 1, 3, 4)
        _init(self, waypoints=pts, knots=tuple(knots.tolist()),
              _coefs=tuple(tuple(map(tuple, seg)) for seg in coefs.tolist()))

    @property
    def s_end(self) -> float:
        return self.knots[-1]

    def eval_into(self, s: float, out: np.ndarray) -> None:
        u = _clamp(s, self.knots[-1])
        i = bisect.bisect_right(self.knots, u, 1, len(self._coefs)) - 1  # segment, in [0, n - 2]
        t = u - self.knots[i]
        cx, cy, cz = self._coefs[i]
        _write_cubic(out, 0, cx, t)
        _write_cubic(out, 1, cy, t)
        _write_cubic(out, 2, cz, t)


def _polyline_pieces(pts: tuple[Point3, ...], r: float) -> tuple[tuple, tuple]:
    """Pieces and joints of a filleted polyline of corner radius r [m] (see `Polyline`)."""
    p = np.array(pts)  # (n, 3)
    seg = np.diff(p[:, :2], axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])  # (n - 1,) [m]
    u = seg / seg_len[:, None]  # (n - 1, 2) unit directions
    turn = np.zeros(len(p))  # signed turn at each waypoint [rad], > 0 left
    turn[1:-1] = np.arctan2(u[:-1, 0] * u[1:, 1] - u[:-1, 1] * u[1:, 0],
                            np.sum(u[:-1] * u[1:], axis=1))
    for i in range(1, len(p) - 1):
        if abs(turn[i]) < _EPS_TURN:
            raise ValueError(f"waypoints[{i}] is collinear with its neighbours; remove it")
        if abs(turn[i]) > math.pi - _EPS_TURN:
            raise ValueError(f"waypoints[{i}] reverses the path (180-degree turn); a fillet needs "
                             "a turn < 180 degrees, so make the U-turn from two corners")
    tangent = r * np.tan(0.5 * np.abs(turn))  # (n,) corner to fillet ends [m]
    straight = seg_len - tangent[:-1] - tangent[1:]  # (n - 1,) [m]
    for i in np.flatnonzero(straight < -_EPS_LENGTH):
        need = tangent[i] + tangent[i + 1]
        raise ValueError(f"corner_radius {r} is too large: waypoints[{i}]->waypoints[{i + 1}] is "
                         f"{seg_len[i]:.6g} m long but its fillets need {need:.6g} m")
    straight[straight <= _EPS_LENGTH] = 0.0
    arc_len = r * np.abs(turn)  # (n,) [m]
    # Waypoint stations (fillet mid-points) and the grades of the z profile between them.
    station = np.concatenate(([0.0], np.cumsum(0.5 * (arc_len[:-1] + arc_len[1:]) + straight)))
    grade = np.diff(p[:, 2]) / np.diff(station)  # (n - 1,)

    joints, pieces, s = [], [], 0.0
    for i in range(len(p) - 1):
        if i > 0:  # fillet at waypoint i, blending grade[i - 1] into grade[i]
            sign = math.copysign(1.0, turn[i])
            ax, ay = p[i, :2] - tangent[i] * u[i - 1]  # fillet start
            cx, cy = ax - sign * r * u[i - 1, 1], ay + sign * r * u[i - 1, 0]
            z0 = p[i, 2] - 0.5 * grade[i - 1] * arc_len[i]
            bend = (grade[i] - grade[i - 1]) / arc_len[i]
            theta0 = math.atan2(ay - cy, ax - cx)
            pieces.append((1, cx, cy, r, theta0, sign, z0, grade[i - 1], bend))
            joints.append(s)
            s += arc_len[i]
        if straight[i] > 0.0:
            x0, y0 = p[i, :2] + tangent[i] * u[i]
            z0 = p[i, 2] + grade[i] * (s - station[i])
            pieces.append((0, x0, y0, u[i, 0], u[i, 1], 0.0, z0, grade[i], 0.0))
            joints.append(s)
            s += straight[i]
    joints.append(s)
    return tuple(map(float, joints)), tuple(tuple(map(float, piece)) for piece in pieces)


@dataclass(frozen=True)
class Polyline(Path):
    """Straight segments through 3-D waypoints [m], corners rounded by horizontal circular fillets.

    Each corner gets a fillet of corner_radius [m] tangent to both segments (G1), so the path cuts
    the interior waypoints' corners. Turns must be strictly between 0 and 180 degrees (a U-turn is
    two 90-degree corners). s = horizontal arc length [m]; piece k (a line or a fillet) spans
    joints[k] to joints[k + 1]. z follows the piecewise-linear profile through the waypoint heights
    (interior waypoints placed at their fillets' mid-points), blended by a parabola in s over each
    fillet, so z is C1 too.
    """

    waypoints: tuple[Point3, ...]
    corner_radius: float
    joints: tuple[float, ...] = field(init=False, repr=False, compare=False)
    # Per piece (kind, a, b, c, d, e, z0, grade, bend): kind 0 a line (x0, y0, cos, sin, unused),
    # kind 1 an arc (cx, cy, radius, theta0, sign); z = z0 + grade t + bend t^2 / 2.
    _pieces: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = _points("waypoints", self.waypoints, 2)
        r = _positive("corner_radius", self.corner_radius)
        joints, pieces = _polyline_pieces(pts, r)
        _init(self, waypoints=pts, corner_radius=r, joints=joints, _pieces=pieces)

    @property
    def s_end(self) -> float:
        return self.joints[-1]

    def eval_into(self, s: float, out: np.ndarray) -> None:
        u = _clamp(s, self.joints[-1])
        i = bisect.bisect_right(self.joints, u, 1, len(self._pieces)) - 1  # piece index
        t = u - self.joints[i]
        kind, a, b, c, d, e, z0, grade, bend = self._pieces[i]
        if kind == 0:
            _write_xy(out, a, b, c, d, t, 0.0, 1.0, 0.0, 0.0, 0.0)
        else:
            _write_arc_xy(out, a, b, c, d, e, t)
        _write_z(out, z0, grade, bend, t)
