"""The wrist centre's path of a tool task: the tool point follows `tool` with the orientation R(s), so the wrist
centre (the intersection of j4..j6's axes) follows

    r_w(s) = r_t(s) - R(s) o,
    r_w'   = r_t'   - w x R o,
    r_w''  = r_t''  - w' x R o - w x (w x R o),

o the tool point in the tool frame (the `offset`, [m]) and R' = [w]x R (`mmsim.paths.orientation`). It is a
`Path`, exact derivatives and all, so everything that follows the wrist centre (the coordination, the guard,
the progress tracker, the loader's checks) works on it unchanged; s is the tool path's parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mmsim.model.rotations import add, cross, mat_vec, sub
from mmsim.paths.base import Path, Point3, init_fields, point
from mmsim.paths.orientation import Orientation


@dataclass(frozen=True)
class ToolPath(Path):
    """The wrist centre's path r_w(s) of a tool point path `tool`, an orientation and a tool offset [m]."""

    tool: Path
    orientation: Orientation
    offset: Point3
    _d: np.ndarray = field(init=False, repr=False, compare=False)  # scratch: the tool path's rows (3, 3)

    def __post_init__(self) -> None:
        init_fields(self, offset=point("offset", self.offset, 3), _d=np.zeros((3, 3)))

    @property
    def s_end(self) -> float:
        return self.tool.s_end

    def pose(self, s: float) -> tuple[list, tuple, tuple, tuple]:
        """(the tool path's rows r, r', r'' (, r''') as lists, R(s) as three rows, w(s), w'(s))."""
        d = self._d
        self.tool.eval_into(s, d)
        rows = d.tolist()
        if self.orientation.uses_path:
            rows.append(self.tool.third_derivative(s).tolist())
        return (rows, *self.orientation.frame(s, rows))

    def eval_into(self, s: float, out: np.ndarray) -> None:
        rows, R, w0, w1 = self.pose(s)
        o = mat_vec(R, self.offset)  # the offset in the world [m]
        w0o = cross(w0, o)
        out[0] = sub(rows[0], o)
        out[1] = sub(rows[1], w0o)
        out[2] = sub(rows[2], add(cross(w1, o), cross(w0, w0o)))

    def rotation_rows(self, s: float) -> tuple:
        """R(s) as three rows: `pose`'s, without the rates (nor the third derivative they need)."""
        rows = None
        if self.orientation.uses_path:
            self.tool.eval_into(s, self._d)
            rows = self._d.tolist()
        return self.orientation.rotation(s, rows)

    def rotation(self, s: float) -> np.ndarray:
        """R(s), (3, 3)."""
        return np.array(self.rotation_rows(s))
