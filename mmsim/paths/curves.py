"""The analytic gripper paths: `Line`, `Arc` (and helices), `Sine` and `FigureEight` (see `mmsim.paths.base`
for the conventions every path keeps)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mmsim.errors import PathError
from mmsim.paths.base import (MAX_LENGTH_M, Path, Point2, Point3, EPS_LENGTH, arc_third_xy, clamp, init_fields,
                              length_m, point, positive, real, write_arc_xy, write_xy, write_z)


@dataclass(frozen=True)
class Line(Path):
    """Straight line from start to end [m]; s = horizontal arc length [m], z linear in s."""

    start: Point3
    end: Point3
    _length: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        start, end = point("start", self.start, 3), point("end", self.end, 3)
        length = math.hypot(end[0] - start[0], end[1] - start[1])
        if length < EPS_LENGTH:
            raise PathError("end", f"must differ horizontally from start, both at {start[:2]}")
        init_fields(self, start=start, end=end, _length=length)

    @property
    def s_end(self) -> float:
        return self._length

    def eval_into(self, s: float, out: np.ndarray) -> None:
        u = clamp(s, self._length)
        (x0, y0, z0), (x1, y1, z1), length = self.start, self.end, self._length
        write_xy(out, x0, y0, (x1 - x0) / length, (y1 - y0) / length, u, 0.0, 1.0, 0.0, 0.0, 0.0)
        write_z(out, z0, (z1 - z0) / length, 0.0, u)

    def third_derivative(self, s: float) -> np.ndarray:
        return np.zeros(3)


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
        sweep = real("sweep_rad", self.sweep_rad)
        if sweep == 0.0:
            raise PathError("sweep_rad", "must be nonzero, got 0.0")
        z_start = real("z_start", self.z_start)
        z_end = z_start if self.z_end is None else real("z_end", self.z_end)
        init_fields(self, center=point("center", self.center, 2), sweep_rad=sweep,
              radius=length_m("radius", self.radius),
              start_angle_rad=real("start_angle_rad", self.start_angle_rad),
              z_start=z_start, z_end=z_end)

    @property
    def s_end(self) -> float:
        return self.radius * abs(self.sweep_rad)

    def eval_into(self, s: float, out: np.ndarray) -> None:
        s_end = self.radius * abs(self.sweep_rad)
        u = clamp(s, s_end)
        cx, cy = self.center
        sign = 1.0 if self.sweep_rad > 0.0 else -1.0
        write_arc_xy(out, cx, cy, self.radius, self.start_angle_rad, sign, u)
        write_z(out, self.z_start, (self.z_end - self.z_start) / s_end, 0.0, u)

    def third_derivative(self, s: float) -> np.ndarray:
        sign = 1.0 if self.sweep_rad > 0.0 else -1.0
        u = clamp(s, self.radius * abs(self.sweep_rad))
        return np.array([*arc_third_xy(self.radius, self.start_angle_rad, sign, u), 0.0])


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
        if not 0.0 <= real("amplitude", self.amplitude) <= MAX_LENGTH_M:
            raise PathError("amplitude", f"must be in [0, {MAX_LENGTH_M:g}] m, got {self.amplitude}")
        init_fields(self, start=point("start", self.start, 2), z=real("z", self.z),
              heading_rad=real("heading_rad", self.heading_rad), amplitude=float(self.amplitude),
              length=length_m("length", self.length),
              wavelength=length_m("wavelength", self.wavelength))

    @property
    def s_end(self) -> float:
        return self.length

    def eval_into(self, s: float, out: np.ndarray) -> None:
        u = clamp(s, self.length)
        k = 2.0 * math.pi / self.wavelength  # [rad/m]
        a, sn, cs = self.amplitude, math.sin(k * u), math.cos(k * u)
        x0, y0 = self.start
        c, s_ = math.cos(self.heading_rad), math.sin(self.heading_rad)
        write_xy(out, x0, y0, c, s_, u, a * sn, 1.0, a * k * cs, 0.0, -a * k * k * sn)
        write_z(out, self.z, 0.0, 0.0, u)

    def third_derivative(self, s: float) -> np.ndarray:
        k = 2.0 * math.pi / self.wavelength
        y3 = -self.amplitude * k**3 * math.cos(k * clamp(s, self.length))  # the offset's; the axis' is 0
        return np.array([-math.sin(self.heading_rad) * y3, math.cos(self.heading_rad) * y3, 0.0])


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
        init_fields(self, center=point("center", self.center, 2), z=real("z", self.z),
              half_width=length_m("half_width", self.half_width),
              half_height=length_m("half_height", self.half_height),
              heading_rad=real("heading_rad", self.heading_rad),
              start_angle_rad=real("start_angle_rad", self.start_angle_rad),
              laps=positive("laps", self.laps))

    @property
    def s_end(self) -> float:
        return 2.0 * math.pi * self.laps

    def eval_into(self, s: float, out: np.ndarray) -> None:
        t = self.start_angle_rad + clamp(s, 2.0 * math.pi * self.laps)
        a, b = self.half_width, self.half_height
        st, ct, s2t, c2t = math.sin(t), math.cos(t), math.sin(2.0 * t), math.cos(2.0 * t)
        cx, cy = self.center
        c, s_ = math.cos(self.heading_rad), math.sin(self.heading_rad)
        x, y = a * st, 0.5 * b * s2t
        write_xy(out, cx, cy, c, s_, x, y, a * ct, b * c2t, -x, -4.0 * y)
        write_z(out, self.z, 0.0, 0.0, 0.0)

    def third_derivative(self, s: float) -> np.ndarray:
        t = self.start_angle_rad + clamp(s, 2.0 * math.pi * self.laps)
        x3, y3 = -self.half_width * math.cos(t), -4.0 * self.half_height * math.cos(2.0 * t)
        c, s_ = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return np.array([c * x3 - s_ * y3, s_ * x3 + c * y3, 0.0])
