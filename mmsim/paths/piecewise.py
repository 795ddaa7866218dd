"""The piecewise gripper paths: `Spline` (natural cubic, C2) and `Polyline` (straight segments with
filleted corners, G1). Conventions: `mmsim.paths.base`."""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from mmsim.errors import PathError
from mmsim.paths.base import (EPS_LENGTH, EPS_TURN, Path, Point3, arc_third_xy, clamp, init_fields, length_m,
                              points, positive, write_arc_xy, write_cubic, write_xy, write_z)


def solve_tridiagonal(sub, diag, sup, rhs) -> np.ndarray:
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
        pts = points("waypoints", self.waypoints, 2)
        y = np.array(pts)  # (n, 3)
        h = np.hypot(*np.diff(y[:, :2], axis=0).T)  # (n - 1,) horizontal chords
        knots = np.concatenate(([0.0], np.cumsum(h)))
        slope = np.diff(y, axis=0) / h[:, None]  # (n - 1, 3)
        m = np.zeros_like(y)  # second derivatives at the knots, zero at the ends
        if len(pts) > 2:
            m[1:-1] = solve_tridiagonal(h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:],
                                         6.0 * np.diff(slope, axis=0))
        b = slope - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0
        d = np.diff(m, axis=0) / (6.0 * h[:, None])
        coefs = np.stack([y[:-1], b, 0.5 * m[:-1], d], axis=-1)  # (n - 1, 3, 4)
        init_fields(self, waypoints=pts, knots=tuple(knots.tolist()),
              _coefs=tuple(tuple(map(tuple, seg)) for seg in coefs.tolist()))

    @property
    def s_end(self) -> float:
        return self.knots[-1]

    def eval_into(self, s: float, out: np.ndarray) -> None:
        u = clamp(s, self.knots[-1])
        i = bisect.bisect_right(self.knots, u, 1, len(self._coefs)) - 1  # segment, in [0, n - 2]
        t = u - self.knots[i]
        cx, cy, cz = self._coefs[i]
        write_cubic(out, 0, cx, t)
        write_cubic(out, 1, cy, t)
        write_cubic(out, 2, cz, t)

    def third_derivative(self, s: float) -> np.ndarray:
        u = clamp(s, self.knots[-1])
        i = bisect.bisect_right(self.knots, u, 1, len(self._coefs)) - 1
        return np.array([6.0 * axis[3] for axis in self._coefs[i]])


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
        if abs(turn[i]) < EPS_TURN:
            raise PathError("waypoints", "is collinear with its neighbours; remove it", i)
        if abs(turn[i]) > math.pi - EPS_TURN:
            raise PathError("waypoints", "reverses the path (180-degree turn); a fillet needs a turn < 180 "
                            "degrees, so make the U-turn from two corners", i)
    tangent = r * np.tan(0.5 * np.abs(turn))  # (n,) corner to fillet ends [m]
    straight = seg_len - tangent[:-1] - tangent[1:]  # (n - 1,) [m]
    for i in np.flatnonzero(straight < -EPS_LENGTH):
        need = tangent[i] + tangent[i + 1]
        raise PathError("corner_radius", f"{r} is too large: waypoints[{i}]->waypoints[{i + 1}] is "
                        f"{seg_len[i]:.6g} m long but its fillets need {need:.6g} m")
    straight[straight <= EPS_LENGTH] = 0.0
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
        pts = points("waypoints", self.waypoints, 2)
        r = length_m("corner_radius", self.corner_radius)
        joints, pieces = _polyline_pieces(pts, r)
        init_fields(self, waypoints=pts, corner_radius=r, joints=joints, _pieces=pieces)

    @property
    def s_end(self) -> float:
        return self.joints[-1]

    def eval_into(self, s: float, out: np.ndarray) -> None:
        u = clamp(s, self.joints[-1])
        i = bisect.bisect_right(self.joints, u, 1, len(self._pieces)) - 1  # piece index
        t = u - self.joints[i]
        kind, a, b, c, d, e, z0, grade, bend = self._pieces[i]
        if kind == 0:
            write_xy(out, a, b, c, d, t, 0.0, 1.0, 0.0, 0.0, 0.0)
        else:
            write_arc_xy(out, a, b, c, d, e, t)
        write_z(out, z0, grade, bend, t)

    def third_derivative(self, s: float) -> np.ndarray:
        u = clamp(s, self.joints[-1])
        i = bisect.bisect_right(self.joints, u, 1, len(self._pieces)) - 1
        kind, _, _, c, d, e, _, _, _ = self._pieces[i]
        return np.zeros(3) if kind == 0 else np.array([*arc_third_xy(c, d, e, u - self.joints[i]), 0.0])
