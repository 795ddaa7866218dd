"""How the simulated tool follows a tool task, measured from outside the controller (docs/orientation.md):
from the actual wrist centre and the actual tool frame (the `gripper` site's axes, read from MjData by the
runner every control tick), never from a controller's reference or belief.

- Where on the path the tool is: the parameter s* of the wrist path's point nearest the actual wrist centre,
  followed along the path (`NearestTracker`: each update looks only within TRACK_WINDOW_M of path either side
  of the last answer, so a path that comes back near itself is never jumped across) on its samples, then
  refined on the path itself by one Newton step (`nearest_on_path`).
- The orientation error: the angle of R(s*)^T R_actual [deg], R(s*) the task's orientation there, so the
  tool is judged by the orientation the task asks where the tool is.
- The tool point's path error: the 3-D distance of the actual tool point (the wrist centre plus R_actual o)
  to the nearest point of the tool path [m] (followed along it the same way), as the wrist's path error is
  to the wrist's path.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mmsim.model.rotations import rotation_angles
from mmsim.paths.tool import ToolPath
from mmsim.paths.tracking import PathSamples

TRACK_WINDOW_M = 0.25  # [m] of path looked along either side of the last nearest point


class NearestTracker:
    """s*: the parameter of the sampled path's point nearest a point that moves along it (module docstring)."""

    def __init__(self, samples: PathSamples, s_start: float = 0.0):
        self.samples = samples
        steps = np.linalg.norm(np.diff(samples.points, axis=0), axis=1)
        self._window = max(2, int(math.ceil(TRACK_WINDOW_M / max(float(np.max(steps)), 1e-9))))
        self.reset(s_start)

    def reset(self, s_start: float = 0.0) -> None:
        self.k = self.samples.index_of(s_start)

    def nearest(self, path, point) -> float:
        """`update`, refined on the path itself (`nearest_on_path`)."""
        return nearest_on_path(path, self.update(point), point, self.samples.s[1] - self.samples.s[0])

    def update(self, point) -> float:
        """s* for the point (3,) [m] on the samples' polyline; the segment it lies on becomes the next search's
        centre."""
        pts, s = self.samples.points, self.samples.s
        lo, hi = max(0, self.k - self._window), min(pts.shape[0] - 1, self.k + self._window)
        a, b = pts[lo:hi], pts[lo + 1:hi + 1]  # the window's segments
        ab = b - a
        u = np.clip(np.einsum("ij,ij->i", np.asarray(point) - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                                                   1e-300), 0.0, 1.0)
        d = np.asarray(point) - (a + u[:, None] * ab)
        i = int(np.argmin(np.einsum("ij,ij->i", d, d)))
        self.k = lo + i
        return float(s[lo + i] + u[i] * (s[lo + i + 1] - s[lo + i]))


def nearest_on_path(path, s: float, point, max_step: float) -> float:
    """s refined toward the parameter of the path's point nearest `point` [m] by one Newton step on
    |r(s) - point|^2, of at most max_step (path units: a sample spacing), kept within the path."""
    rows = path.evaluate(s)
    e = rows[0] - np.asarray(point)
    d2 = float(rows[1] @ rows[1] + e @ rows[2])
    step = float(e @ rows[1]) / (d2 if d2 > 0.0 else float(rows[1] @ rows[1]))
    return min(path.s_end, max(0.0, s - max(-max_step, min(max_step, step))))


class ToolErrors(NamedTuple):
    """Per control tick: s* (path units), the orientation error [deg] and the tool point's path error [m]."""

    s: np.ndarray  # (n,)
    orientation_deg: np.ndarray  # (n,)
    tool_path_m: np.ndarray  # (n,)


def tool_errors(path: ToolPath, s_start: float, wrist: np.ndarray, R_tool: np.ndarray,
                samples: PathSamples | None = None) -> ToolErrors:
    """The errors of the module docstring for the actual wrist centres (n, 3) [m] and tool frames (n, 3, 3),
    the run starting at s_start; samples: the wrist path's (PathSamples(path) if not given)."""
    tracker = NearestTracker(samples if samples is not None else PathSamples(path), s_start)
    s = np.array([tracker.nearest(path, p) for p in wrist])
    R_d = np.array([path.rotation(float(v)) for v in s]).reshape(-1, 3, 3)
    angle = np.degrees(rotation_angles(np.einsum("nji,njk->nik", R_d, R_tool)))  # R_d^T R_actual
    tool, tip = path.tool, wrist + np.einsum("nij,j->ni", R_tool, np.asarray(path.offset))
    on_tool = NearestTracker(PathSamples(tool), s_start)
    gap = np.array([np.linalg.norm(p - tool.position(on_tool.nearest(tool, p))) for p in tip])
    return ToolErrors(s, angle, gap)
