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
_FOLLOW_CHUNK = 1024  # points per chunk of NearestTracker.follow
_FOLLOW_SWEEPS = 6  # sweeps over the points still moving before NearestTracker.follow goes point by point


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
        i, u = _nearest_segment(np.asarray(point, dtype=float) - a, b - a)
        self.k = lo + i
        return float(s[lo + i] + u * (s[lo + i + 1] - s[lo + i]))

    def follow(self, points: np.ndarray) -> np.ndarray:
        """(n,) `update` of each of points (n, 3) [m] in turn, the same floats, mostly without a Python step
        a point.

        Each point's window is centred on the segment its predecessor landed on, so the answers are the fixed
        point of k_i = nearest(point_i, window(k_{i-1})), k_{-1} the tracker's. It is iterated on all points at
        once from a guess (each point's nearest sample, the window ignored), recomputing only the points whose
        predecessor's answer moved: by induction on i the fixed point is the sequence `update` gives. After
        _FOLLOW_SWEEPS such sweeps what still moves (points that jump farther than a window, where the guess
        is no help) is settled point by point, in order, as `update` would. In chunks of _FOLLOW_CHUNK points
        (memory: (chunk, 2 window, 3) floats)."""
        pts, s = self.samples.points, self.samples.s
        q_all = np.asarray(points, dtype=float).reshape(-1, 3)
        out = np.empty(q_all.shape[0])
        n_seg, w = pts.shape[0] - 1, self._window
        offsets = np.arange(-w, w)  # a window: segments k - w .. k + w - 1, as in `update`
        a_all, ab_all = pts[:-1], pts[1:] - pts[:-1]
        for c0 in range(0, q_all.shape[0], _FOLLOW_CHUNK):
            q = q_all[c0:c0 + _FOLLOW_CHUNK]
            n = q.shape[0]
            prev = np.empty(n, dtype=np.intp)  # the centre of each point's window
            prev[0], prev[1:] = self.k, _nearest_sample(pts, q[:-1])
            k, val = np.empty_like(prev), out[c0:c0 + n]
            todo = np.arange(n)
            for _ in range(_FOLLOW_SWEEPS):
                if not todo.size:
                    break
                centre = prev[todo]
                seg = centre[:, None] + offsets[None, :]
                valid = (seg >= np.maximum(0, centre - w)[:, None]) & (seg < np.minimum(n_seg, centre + w)[:, None])
                seg = np.clip(seg, 0, n_seg - 1)
                i, u = _nearest_segment(q[todo][:, None, :] - a_all[seg], ab_all[seg], valid)
                kk = seg[np.arange(todo.size), i]
                k[todo], val[todo] = kk, s[kk] + u * (s[kk + 1] - s[kk])
                moved = todo[todo + 1 < n]
                moved = moved[prev[moved + 1] != k[moved]]
                prev[moved + 1] = k[moved]
                todo = moved + 1
            pending, at = todo.tolist(), 0
            while at < len(pending):  # in order: a point's predecessor is final when it is reached
                j = pending[at]
                while True:
                    self.k = int(prev[j])
                    val[j] = self.update(q[j])
                    k[j] = self.k
                    if j + 1 >= n or prev[j + 1] == k[j]:
                        break
                    prev[j + 1] = k[j]
                    j += 1
                while at < len(pending) and pending[at] <= j:
                    at += 1
            self.k = int(k[-1])
        return out

def _nearest_sample(pts: np.ndarray, q: np.ndarray, stride: int = 8) -> np.ndarray:
    """(n,) for each of q (n, 3), the index of a sample of pts (m, 3) near it: the nearest of every stride-th
    sample, then the nearest within a stride of that one (a guess: a path that comes close to itself may
    give a sample of the other leg). At most 2^20 pairs at a time."""
    out = np.empty(q.shape[0], dtype=np.intp)
    coarse, m = pts[::stride], pts.shape[0]
    offsets = np.arange(-stride, stride + 1)
    rows = max(1, 2**20 // coarse.shape[0])
    for lo in range(0, q.shape[0], rows):
        p = q[lo:lo + rows]
        d = p[:, None, :] - coarse[None, :, :]
        j = stride * np.argmin(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2], axis=1)
        near = np.clip(j[:, None] + offsets[None, :], 0, m - 1)
        d = p[:, None, :] - pts[near]
        out[lo:lo + rows] = near[np.arange(p.shape[0]), np.argmin(
            d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2], axis=1)]
    return out


def _nearest_segment(qa: np.ndarray, ab: np.ndarray, valid: np.ndarray | None = None):
    """Of the segments a + u ab (ab (..., m, 3)), the index of the nearest to the points q (qa = q - a,
    (..., m, 3)) and its u in [0, 1] (each (...)): the first of equally near ones, over the `valid` ones
    ((..., m), all if None). Element by element the same floats for any leading shape."""
    ab2 = ab[..., 0] * ab[..., 0] + ab[..., 1] * ab[..., 1] + ab[..., 2] * ab[..., 2]
    dot = qa[..., 0] * ab[..., 0] + qa[..., 1] * ab[..., 1] + qa[..., 2] * ab[..., 2]
    u = np.clip(dot / np.maximum(ab2, 1e-300), 0.0, 1.0)
    d = qa - u[..., None] * ab
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    if valid is not None:
        d2[~valid] = np.inf
    i = np.argmin(d2, axis=-1)
    return (int(i), float(u[i])) if i.ndim == 0 else (i, np.take_along_axis(u, i[..., None], axis=-1)[..., 0])


def nearest_on_path(path, s: float, point, max_step: float, rows: np.ndarray | None = None) -> float:
    """s refined toward the parameter of the path's point nearest `point` [m] by one Newton step on
    |r(s) - point|^2, of at most max_step (path units: a sample spacing), kept within the path; rows: a (3, 3)
    scratch for the path's rows (one is made if not given)."""
    rows = np.empty((3, 3)) if rows is None else rows
    path.eval_into(s, rows)
    (x, y, z), (dx, dy, dz), (ddx, ddy, ddz) = rows.tolist()
    ex, ey, ez = x - float(point[0]), y - float(point[1]), z - float(point[2])
    speed2 = dx * dx + dy * dy + dz * dz
    d2 = speed2 + (ex * ddx + ey * ddy + ez * ddz)
    step = (ex * dx + ey * dy + ez * dz) / (d2 if d2 > 0.0 else speed2)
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
    rows = np.empty((3, 3))  # the paths' rows at one s, reused
    tracker = NearestTracker(samples if samples is not None else PathSamples(path), s_start)
    step = tracker.samples.s[1] - tracker.samples.s[0]
    s = [nearest_on_path(path, v, p, step, rows) for v, p in zip(tracker.follow(wrist).tolist(), wrist.tolist())]
    R_d = np.array([path.rotation_rows(v) for v in s]).reshape(-1, 3, 3)
    angle = np.degrees(rotation_angles(np.einsum("nji,njk->nik", R_d, R_tool)))  # R_d^T R_actual
    tool, tip = path.tool, wrist + np.einsum("nij,j->ni", R_tool, np.asarray(path.offset))
    on_tool = NearestTracker(PathSamples(tool), s_start)
    step = on_tool.samples.s[1] - on_tool.samples.s[0]
    gap = []
    for v, p in zip(on_tool.follow(tip).tolist(), tip.tolist()):
        tool.eval_into(nearest_on_path(tool, v, p, step, rows), rows)
        gap.append(math.dist(p, rows[0].tolist()))
    s, gap = np.array(s), np.array(gap)
    return ToolErrors(s, angle, gap)
