"""How an actual wrist follows a path, measured from outside the controller: its progress along the path
and its distance to the path, both from positions alone (never from a controller's own reference).

The path is sampled densely (`SAMPLE_SPACING_M` of 3-D length between samples, so the polyline through
the samples is within about spacing^2 / (8 r) of the curve, 0.13 mm on a 0.1 m fillet).

- `ProgressTracker` follows the wrist along the samples: sample k + 1 counts as reached once the wrist is
  within `on_path_m` of it and has passed it (its offset from the sample points along or beyond the path's
  tangent there). Every tick it looks at the next few samples; while that finds nothing and the wrist is not
  near the next sample, every `JOIN_EVERY` ticks it looks `JOIN_WINDOW_M` of path ahead, so a wrist that
  joins the path beyond its start is followed from where it joined. A path that comes back near itself (a
  U-turn, the crossing of a figure eight) is never skipped ahead on: those points are much farther along the
  path than the window. It also notes when the wrist last made progress (a sample reached, or the wrist
  closer to the next sample by `APPROACH_M` than it has been since the last one), which the runner's stall
  detector reads.
- `distance_to_path` is the 3-D distance from each of many points to the nearest point of the path
  (vectorised, in chunks: the summary's path error).
"""

from __future__ import annotations

import math

import numpy as np

from mmsim.paths.base import Path

SAMPLE_SPACING_M = 0.01  # [m] of 3-D path length between samples
APPROACH_M = 0.01  # [m] coming this much closer to the next sample counts as progress
JOIN_WINDOW_M = 0.5  # [m] of path looked along for where the wrist joins it
JOIN_EVERY = 10  # control ticks between such looks while no sample is reached
_BLOCK = 8  # segments per block in distance_to_path's broad phase
_CHUNK = 4096  # points per chunk in distance_to_path


class PathSamples:
    """The path at n + 1 parameters s_i = s_end i / n: positions (n + 1, 3) [m], unit 3-D tangents."""

    def __init__(self, path: Path, spacing_m: float = SAMPLE_SPACING_M):
        coarse = path.sample(257)
        length = float(np.sum(np.linalg.norm(np.diff(coarse, axis=0), axis=1)))
        n = max(2, math.ceil(length / spacing_m))
        self.s = np.linspace(0.0, path.s_end, n + 1)  # (n + 1,) path parameters
        evals = np.empty((n + 1, 3, 3))
        for i, s in enumerate(self.s):
            path.eval_into(float(s), evals[i])
        self.points = evals[:, 0, :].copy()  # (n + 1, 3) [m]
        d = evals[:, 1, :]
        self.tangents = d / np.linalg.norm(d, axis=1, keepdims=True)  # (n + 1, 3)
        self.s_end = float(path.s_end)
        self._blocks: tuple[np.ndarray, ...] | None = None

    def blocks(self) -> tuple[np.ndarray, ...]:
        """distance_to_path's broad phase, built once: (origin, segment starts relative to it, segment
        vectors, their squared lengths, segment indices per block, block ball centres, radii, |centre|^2)."""
        if self._blocks is None:
            origin = self.points[0]  # distances are taken relative to it: no cancellation far from the origin
            a = self.points[:-1] - origin  # (m, 3) segment starts
            ab = self.points[1:] - self.points[:-1]  # (m, 3) segment vectors
            m = a.shape[0]
            n_blocks = -(-m // _BLOCK)
            idx = np.minimum(np.arange(n_blocks * _BLOCK), m - 1).reshape(n_blocks, _BLOCK)  # segments per block
            ends = np.concatenate([a[idx], (a + ab)[idx]], axis=1)  # (n_blocks, 2 BLOCK, 3)
            centre = 0.5 * (ends.min(axis=1) + ends.max(axis=1))
            radius = np.sqrt(np.max(np.sum((ends - centre[:, None, :]) ** 2, axis=2), axis=1))  # (n_blocks,)
            ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
            self._blocks = (origin, a, ab, ab2, idx, centre, radius, np.einsum("ij,ij->i", centre, centre))
        return self._blocks

    def index_of(self, s: float) -> int:
        """The last sample at or before parameter s."""
        n = self.s.size - 1
        return min(n, max(0, int(math.floor(s / self.s_end * n + 1e-9)))) if self.s_end > 0 else 0


class ProgressTracker:
    """The wrist's progress along a path, updated once a control tick with the actual wrist position.

    reached: index of the furthest sample reached; fraction: its share of the path parameter;
    last_progress_t: the simulated time [s] of the last progress (see the module docstring).
    """

    LOOKAHEAD = 2  # samples looked at beyond the last one reached, per update (the wrist passes about one
    # sample in 7 control ticks at 0.15 m/s; two let it pass one sample while off the path's tolerance)

    def __init__(self, samples: PathSamples, on_path_m: float, s_start: float = 0.0, end_tolerance_m: float = 0.0):
        self.samples = samples
        # The first sample within end_tolerance_m of path length from the end: reaching it is reaching the end.
        remaining = np.cumsum(np.linalg.norm(np.diff(samples.points, axis=0), axis=1)[::-1])[::-1]
        self._end_index = int(np.argmax(np.append(remaining, 0.0) <= end_tolerance_m))
        self._px, self._py, self._pz = (samples.points[:, i].tolist() for i in range(3))
        self._tx, self._ty, self._tz = (samples.tangents[:, i].tolist() for i in range(3))
        self._last = samples.s.size - 1
        self._r2 = on_path_m * on_path_m
        steps = np.linalg.norm(np.diff(samples.points, axis=0), axis=1)
        self._window = max(self.LOOKAHEAD, int(math.ceil(JOIN_WINDOW_M / max(float(np.max(steps)), 1e-9))))
        self.reset(s_start)

    def reset(self, s_start: float = 0.0, t: float = 0.0) -> None:
        self.reached = self.samples.index_of(s_start)
        self.last_progress_t = t
        self._best_gap = self._best_gap2 = math.inf
        self._idle = 0  # updates since a sample was last reached

    @property
    def fraction(self) -> float:
        return float(self.samples.s[self.reached] / self.samples.s_end) if self.samples.s_end > 0 else 1.0

    @property
    def at_end(self) -> bool:
        """The wrist has passed along the path to within the end tolerance of its end (at least the last
        sample but one: the end point itself is approached, never passed)."""
        return self.reached >= min(self._end_index, self._last - 1)

    def update(self, t: float, x: float, y: float, z: float) -> None:
        """Advance over every sample the wrist at (x, y, z) [m] has reached, at time t [s]."""
        px, py, pz, tx, ty, tz = self._px, self._py, self._pz, self._tx, self._ty, self._tz
        k = last = self.reached
        j, stop = k + 1, min(self._last, k + self.LOOKAHEAD)
        gap2 = math.inf  # squared distance to the next sample
        if k == self._last:  # the end's sample counts as reached (a start at the end): approach the end itself
            dx, dy, dz = x - px[k], y - py[k], z - pz[k]
            gap2 = dx * dx + dy * dy + dz * dz
        while j <= stop:
            dx, dy, dz = x - px[j], y - py[j], z - pz[j]
            d2 = dx * dx + dy * dy + dz * dz
            if j == k + 1:
                gap2 = d2
            if d2 <= self._r2 and dx * tx[j] + dy * ty[j] + dz * tz[j] >= 0.0:
                k = j
                stop = min(self._last, k + self.LOOKAHEAD)
                gap2 = math.inf
            j += 1
        if k == last:
            self._idle += 1
            if self._idle % JOIN_EVERY == 0 and gap2 > self._r2:  # near the next sample: on track, no look
                k = self._join(x, y, z)
        if k > last:
            self.reached = k
            self.last_progress_t = t
            self._best_gap = self._best_gap2 = math.inf
            self._idle = 0
        elif gap2 < self._best_gap2:
            gap = math.sqrt(gap2)
            if gap < self._best_gap - APPROACH_M:
                self._best_gap = gap
                self._best_gap2 = (gap - APPROACH_M) ** 2 if gap > APPROACH_M else 0.0
                self.last_progress_t = t


    def _join(self, x: float, y: float, z: float) -> int:
        """The furthest sample within the join window that the wrist at (x, y, z) is on and has passed."""
        k = self.reached
        pts = self.samples.points[k + 1:k + 1 + self._window]
        d = np.array((x, y, z)) - pts
        ok = (np.einsum("ij,ij->i", d, d) <= self._r2) & (np.einsum("ij,ij->i", d, self.samples.tangents[
            k + 1:k + 1 + self._window]) >= 0.0)
        hits = np.flatnonzero(ok)
        return k + 1 + int(hits[-1]) if hits.size else k


def distance_to_path(samples: PathSamples, points: np.ndarray) -> np.ndarray:
    """(n,) distance [m] from each of points (n, 3) to the nearest point of the sampled path's polyline.

    Broad phase: the segments in blocks of _BLOCK, each inside a ball; a block can hold the nearest point
    only if the ball is no farther than the nearest ball's far side. Narrow phase: point-to-segment
    distances in those blocks only."""
    origin, a, ab, ab2, idx, centre, radius, c2 = samples.blocks()
    points = np.asarray(points, dtype=float).reshape(-1, 3) - origin
    out = np.empty(points.shape[0])
    for lo in range(0, points.shape[0], _CHUNK):
        p = points[lo:lo + _CHUNK]
        d2 = np.einsum("ij,ij->i", p, p)[:, None] + c2[None, :] - 2.0 * (p @ centre.T)
        to_centre = np.sqrt(np.maximum(d2, 0.0))  # (P, n_blocks)
        upper = np.min(to_centre + radius, axis=1)  # some path point is at most this far
        pi, bi = np.nonzero(to_centre - radius <= upper[:, None] + 1e-9)
        seg = idx[bi].ravel()  # (K BLOCK,) candidate segments
        q = p[np.repeat(pi, _BLOCK)]
        qa = q - a[seg]
        u = np.clip(np.einsum("ij,ij->i", qa, ab[seg]) / ab2[seg], 0.0, 1.0)
        diff = qa - u[:, None] * ab[seg]
        d = np.einsum("ij,ij->i", diff, diff).reshape(-1, _BLOCK).min(axis=1)  # (K,) squared
        starts = np.flatnonzero(np.r_[True, pi[1:] != pi[:-1]])  # pi is sorted: each point's first pair
        out[lo + pi[starts]] = np.sqrt(np.minimum.reduceat(d, starts))
    return out
