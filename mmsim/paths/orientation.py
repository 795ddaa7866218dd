"""The tool's orientation along a path: R(s), the tool frame in the world (its z axis the tool axis), with its
rate per unit of the path parameter w(s) (R' = [w]x R, world) and w'(s), all exact (closed form).

- `FixedOrientation`: one R for the whole path.
- `TangentOrientation`: the tool axis along the path's unit tangent t; the tool's x axis as nearly straight
  down as that allows (-e_z projected on the plane normal to t: never zero, since paths are never vertical),
  then turned by `roll_rad` about the tool axis.
- `NormalOrientation`: the tool axis into a surface (along -n, n the surface's outward unit normal); the
  tool's x axis along the path's tangent projected on the surface, turned by `roll_rad` about the tool axis.
- `KeyframeOrientation`: orientations R_i at path parameters s_i, interpolated on SO(3) with a continuous
  angular velocity (see the class), held before the first and after the last.

An orientation that follows the path needs the path's derivatives up to the third (`Path.third_derivative`):
they come in as the rows d = (r, r', r'', r''') of the path at s. For an orthonormal frame with columns e_i,
w = 1/2 sum e_i x e_i' and w' = 1/2 sum e_i x e_i'' (`frame_rates`).

`Orientation.frame(s, d)` is the control loop's form, on tuples of floats (`mmsim.model.rotations`);
`frame_into` writes the same into numpy arrays.
"""

from __future__ import annotations

import abc
import bisect
import math

import numpy as np

from mmsim.errors import PathError
from mmsim.model.rotations import add, cross, dot, exp_rows, log_so3, mat_mul, mat_t_vec, mat_vec, rot_z, scale, sub

# Consecutive keyframes (and the interpolant's inner control rotations) must turn by less than this [rad]:
# the logarithm between them is then unique and well conditioned.
MAX_KEYFRAME_TURN_RAD = math.radians(170.0)
_ZERO = (0.0, 0.0, 0.0)


def unit(u) -> tuple:
    """u / |u| (the same floats as `unit_with_derivatives`'s first)."""
    return scale(1.0 / math.sqrt(dot(u, u)), u)


def unit_with_derivatives(u, u1, u2) -> tuple[tuple, tuple, tuple]:
    """n = u / |u| and its first two derivatives, from u's: with L = |u|, L' = n.u', L'' = n'.u' + n.u'',
    n' = (u' - n L') / L and n'' = (u'' - 2 n' L' - n L'') / L (from n L = u differentiated twice)."""
    k = 1.0 / math.sqrt(dot(u, u))
    n = scale(k, u)
    L1 = dot(n, u1)
    n1 = scale(k, sub(u1, scale(L1, n)))
    L2 = dot(n1, u1) + dot(n, u2)
    return n, n1, scale(k, sub(sub(u2, scale(2.0 * L1, n1)), scale(L2, n)))


def frame_rates(cols, cols1, cols2) -> tuple[tuple, tuple]:
    """(w, w') of an orthonormal frame whose columns e_i have derivatives e_i', e_i'' (triples of 3-tuples)."""
    w = scale(0.5, add(add(cross(cols[0], cols1[0]), cross(cols[1], cols1[1])), cross(cols[2], cols1[2])))
    w1 = scale(0.5, add(add(cross(cols[0], cols2[0]), cross(cols[1], cols2[1])), cross(cols[2], cols2[2])))
    return w, w1


class Orientation(abc.ABC):
    """R(s) along a path (see the module docstring)."""

    uses_path: bool = False  # frame reads the path's derivatives d (else d may be None)

    @abc.abstractmethod
    def frame(self, s: float, d) -> tuple[tuple, tuple, tuple]:
        """(R(s) as three rows, w(s) [rad per path unit], w'(s)); d: the rows r, r', r'', r''' of the path
        at s (four 3-sequences), or None when `uses_path` is False."""

    def rotation(self, s: float, d) -> tuple:
        """R(s) as three rows, the same floats as `frame`'s first, without the rates (less work: the run's
        tool errors ask for R alone); d: as for `frame`, the rows r and r' enough."""
        return self.frame(s, d)[0]

    def frame_into(self, s: float, d, R: np.ndarray, w: np.ndarray) -> None:
        """`frame` into numpy arrays: R (3, 3), w (2, 3) with the rows w, w'."""
        rows, w0, w1 = self.frame(s, d)
        R[:] = rows
        w[0], w[1] = w0, w1


class FixedOrientation(Orientation):
    """The tool frame R (3, 3) everywhere."""

    def __init__(self, R):
        self.R = np.array(R, dtype=float)
        self._rows = tuple(tuple(float(v) for v in row) for row in self.R)

    def frame(self, s, d):
        return self._rows, _ZERO, _ZERO


class _FollowsThePath(Orientation):
    """A frame built from the path's derivatives, then turned by roll_rad about its z axis."""

    uses_path = True

    def __init__(self, roll_rad: float):
        self.roll_rad = float(roll_rad)
        self._roll = tuple(tuple(row) for row in rot_z(self.roll_rad).tolist())

    @abc.abstractmethod
    def _axes(self, d) -> tuple:
        """((x, x', x''), (z, z', z'')) of the frame before the roll."""

    @abc.abstractmethod
    def _unit_axes(self, d) -> tuple:
        """(x, z) alone: the same floats as `_axes`'s."""

    def _rows(self, x, y, z) -> tuple:
        """The matrix whose columns are x, y, z, turned by the roll (a constant turn about z leaves w as it is)."""
        return mat_mul(tuple(zip(x, y, z)), self._roll)

    def frame(self, s, d):
        (x, x1, x2), (z, z1, z2) = self._axes(d)
        y, y1 = cross(z, x), add(cross(z1, x), cross(z, x1))
        y2 = add(add(cross(z2, x), scale(2.0, cross(z1, x1))), cross(z, x2))
        w, w1 = frame_rates((x, y, z), (x1, y1, z1), (x2, y2, z2))
        return self._rows(x, y, z), w, w1

    def rotation(self, s, d):
        x, z = self._unit_axes(d)
        return self._rows(x, cross(z, x), z)


class TangentOrientation(_FollowsThePath):
    """The tool axis along the path's tangent, x toward the floor, turned by roll_rad [rad] about the axis."""

    def _axes(self, d):
        t, t1, t2 = unit_with_derivatives(d[1], d[2], d[3])
        a1 = add(scale(t1[2], t), scale(t[2], t1))
        a2 = add(add(scale(t2[2], t), scale(2.0 * t1[2], t1)), scale(t[2], t2))
        return unit_with_derivatives(_down(t), a1, a2), (t, t1, t2)

    def _unit_axes(self, d):
        t = unit(d[1])
        return unit(_down(t)), t


def _down(t) -> tuple:
    """-e_z + t_z t: -e_z projected on the plane normal to the unit tangent t, times |..| (not unit)."""
    return (t[2] * t[0], t[2] * t[1], t[2] * t[2] - 1.0)


class NormalOrientation(_FollowsThePath):
    """The tool axis along -normal (into the surface whose outward unit normal is `normal`), x along the
    path's tangent projected on the surface, turned by roll_rad [rad] about the axis."""

    def __init__(self, normal, roll_rad: float):
        super().__init__(roll_rad)
        n = np.array(normal, dtype=float)
        big = float(np.max(np.abs(n)))  # scaled first: |n| of [1e300, 0, 0] would overflow, of [1e-300, ...] vanish
        if not (big > 0.0 and math.isfinite(big)):
            raise PathError("normal", "must not be the zero vector")
        n = n / big
        self.normal = n / float(np.linalg.norm(n))
        self._n = tuple(self.normal.tolist())
        self._z = (scale(-1.0, self._n), _ZERO, _ZERO)

    def in_plane_share(self, d1) -> float:
        """|tangent projected on the surface| / |tangent| at a path derivative d1 (1: along the surface)."""
        n = self._n
        a = sub(d1, scale(dot(d1, n), n))
        return math.sqrt(dot(a, a) / dot(d1, d1))

    def _in_plane(self, v) -> tuple:
        """v projected on the surface (its normal component taken away)."""
        n = self._n
        return sub(v, scale(dot(v, n), n))

    def _axes(self, d):
        return unit_with_derivatives(self._in_plane(d[1]), self._in_plane(d[2]), self._in_plane(d[3])), self._z

    def _unit_axes(self, d):
        return unit(self._in_plane(d[1])), self._z[0]


class KeyframeOrientation(Orientation):
    """R_i at s_0 < s_1 < ... (path units), interpolated on SO(3) with a continuous angular velocity.

    Each segment [s_i, s_i+1] (length h, u = (s - s_i) / h) is a cumulative cubic Bezier curve on SO(3),
        R(u) = R_i exp(b1(u) a1) exp(b2(u) a2) exp(b3(u) a3),
        b1 = 1 - (1 - u)^3,  b2 = 3 u^2 - 2 u^3,  b3 = u^3,
    with a1 = h W_i / 3, a3 = h W_i+1 / 3 and a2 = log of the rotation between the two inner control
    rotations R_i exp(a1) and R_i+1 exp(-a3). It passes through R_i and R_i+1, and its body angular velocity
    there is W_i and W_i+1 (per path unit): the knot velocities, W_i = (log(R_i-1^T R_i) / h_i-1 +
    log(R_i^T R_i+1) / h_i) / 2 inside, 0 at the first and the last keyframe. So w(s) is continuous everywhere
    (C1 on SO(3)); w'(s) may jump at the keyframes, as a Polyline's second derivative does at its joints.
    Each factor turns about a fixed axis, so the derivatives are closed form: with v1 = E3^T E2^T a1,
    v2 = E3^T a2, v3 = a3 (E_k = exp(b_k a_k)), the body rate is b1' v1 + b2' v2 + b3' v3.
    """

    def __init__(self, s, rotations):
        self.s = tuple(float(v) for v in s)
        self.rotations = tuple(np.array(R, dtype=float) for R in rotations)
        if len(self.s) < 2 or len(self.s) != len(self.rotations):
            raise PathError("keyframes", "needs at least 2 keyframes, each with an s and an orientation")
        h = np.diff(self.s)
        for i in np.flatnonzero(h <= 0.0):
            raise PathError("keyframes", f"s = {self.s[i + 1]} must be greater than the keyframe before's, "
                            f"{self.s[i]}", int(i) + 1)
        Rs = self.rotations
        delta = [log_so3(Rs[i].T @ Rs[i + 1]) for i in range(len(h))]
        for i, dv in enumerate(delta):
            if np.linalg.norm(dv) > MAX_KEYFRAME_TURN_RAD:
                raise PathError("keyframes", f"turns the tool by {math.degrees(np.linalg.norm(dv)):.0f} deg from "
                                f"the keyframe before; keep consecutive keyframes within "
                                f"{math.degrees(MAX_KEYFRAME_TURN_RAD):.0f} deg (add one between)", i + 1)
        W = ([np.zeros(3)] + [0.5 * (delta[i - 1] / h[i - 1] + delta[i] / h[i]) for i in range(1, len(h))]
             + [np.zeros(3)])
        self._segments = []
        for i in range(len(h)):
            a1, a3 = h[i] * W[i] / 3.0, h[i] * W[i + 1] / 3.0
            a2 = log_so3((Rs[i] @ np.array(exp_rows(a1))).T @ (Rs[i + 1] @ np.array(exp_rows(-a3))))
            if np.linalg.norm(a2) > MAX_KEYFRAME_TURN_RAD:
                raise PathError("keyframes", "is too far, for the spacing, from the keyframes around it: the "
                                "interpolation would turn by more than 170 deg; add a keyframe between", i + 1)
            self._segments.append((tuple(map(tuple, Rs[i].tolist())), tuple(a1.tolist()), tuple(a2.tolist()),
                                   tuple(a3.tolist()), float(h[i])))
        self._ends = tuple(tuple(map(tuple, R.tolist())) for R in (Rs[0], Rs[-1]))

    def _inside(self, s) -> tuple:
        """(R, u, E2, E3, the segment's a1, a2, a3, h) at s strictly between the first and the last keyframe."""
        i = bisect.bisect_right(self.s, s) - 1
        R0, a1, a2, a3, h = self._segments[i]
        u = (s - self.s[i]) / h
        v = 1.0 - u
        b = (1.0 - v * v * v, u * u * (3.0 - 2.0 * u), u * u * u)
        E1, E2, E3 = exp_rows(scale(b[0], a1)), exp_rows(scale(b[1], a2)), exp_rows(scale(b[2], a3))
        return mat_mul(mat_mul(mat_mul(R0, E1), E2), E3), u, E2, E3, a1, a2, a3, h

    def rotation(self, s, d):
        if s <= self.s[0] or s >= self.s[-1]:
            return self._ends[0] if s <= self.s[0] else self._ends[1]
        return self._inside(s)[0]

    def frame(self, s, d):
        if s <= self.s[0] or s >= self.s[-1]:
            return self._ends[0] if s <= self.s[0] else self._ends[1], _ZERO, _ZERO
        R, u, E2, E3, a1, a2, a3, h = self._inside(s)
        v = 1.0 - u
        b1 = (3.0 * v * v, 6.0 * u * v, 3.0 * u * u)  # db/du
        b2 = (-6.0 * v, 6.0 - 12.0 * u, 6.0 * u)  # d2b/du2
        E2a1 = mat_t_vec(E2, a1)
        v1, v2 = mat_t_vec(E3, E2a1), mat_t_vec(E3, a2)
        v1d = add(scale(-b1[2], cross(a3, v1)), scale(-b1[1], mat_t_vec(E3, cross(a2, E2a1))))
        v2d = scale(-b1[2], cross(a3, v2))
        body = add(add(scale(b1[0], v1), scale(b1[1], v2)), scale(b1[2], a3))  # per unit u
        body_d = add(add(add(add(scale(b2[0], v1), scale(b1[0], v1d)), scale(b2[1], v2)), scale(b1[1], v2d)),
                     scale(b2[2], a3))
        # (R body)' = R ([body]x body + body') = R body'
        return R, scale(1.0 / h, mat_vec(R, body)), scale(1.0 / (h * h), mat_vec(R, body_d))
