"""`Scaled`: a path made larger or smaller in the horizontal plane about its start (a sweep's `path_scale`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mmsim.paths.base import Path, init_fields, positive


@dataclass(frozen=True)
class Scaled(Path):
    """`path` scaled by `factor` in x and y about its start point; heights are kept.

    r(s) = (o + k (xy_0(s) - o), z_0(s)), o the original's start (x, y) [m], k = factor, for the same s in
    [0, s_end] as the original: the start stays where it was, every horizontal distance (and the
    horizontal speed |(p', q')|) is k times the original's, and the curvature 1/k times.
    """

    path: Path
    factor: float
    _origin: tuple[float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        k = positive("factor", self.factor)
        x0, y0, _ = self.path.position(0.0)
        init_fields(self, factor=k, _origin=(float(x0), float(y0)))

    @property
    def s_end(self) -> float:
        return self.path.s_end

    def eval_into(self, s: float, out: np.ndarray) -> None:
        self.path.eval_into(s, out)
        k, (ox, oy) = self.factor, self._origin
        out[0, 0] = ox + k * (out[0, 0] - ox)
        out[0, 1] = oy + k * (out[0, 1] - oy)
        out[1, 0] *= k
        out[1, 1] *= k
        out[2, 0] *= k
        out[2, 1] *= k

    def third_derivative(self, s: float) -> np.ndarray:
        x, y, z = self.path.third_derivative(s).tolist()
        return np.array((self.factor * x, self.factor * y, z))
