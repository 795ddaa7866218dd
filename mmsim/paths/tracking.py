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
- `distance_to_path` is the 3-D distance from each of many points to the nearest point of the path (the
  summary's path error): exact, vectorised, its search pruned by balls around blocks of segments and an
  upper bound; its docstring states what it costs.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mmsim.paths.base import Path

SAMPLE_SPACING_M = 0.01  # [m] of 3-D path length between samples
APPROACH_M = 0.01  # [m] coming this much closer to the next sample counts as progress
JOIN_WINDOW_M = 0.5  # [m] of path looked along for where the wrist joins it
JOIN_EVERY = 10  # control ticks between such looks while no sample is reached
_BLOCK = 8  # segments per block in distance_to_path's broad phase (a power of 2)
_SUPER = 8  # blocks per superblock
_CHUNK = 4096  # points per chunk in distance_to_path, at most
_NARROW = 8192  # blocks per narrow phase of a chunk, at most
_SLACK = 1e-9  # [m per m of the points' and the path's extent] the bound is loosened by (rounding: ~1e-16)


class _Blocks(NamedTuple):
    """The path's segments for distance_to_path: starts relative to the origin (the first sample: distances
    taken relative to it lose nothing to cancellation far from the world's origin), vectors and squared
    lengths, _BLOCK to a block (the last padded with the last segment); each block's ball, and _SUPER blocks
    to a superblock with a ball around them all (the last padded with blocks of no ball: never nearer)."""

    origin: np.ndarray  # (3,)
    a: np.ndarray  # (n_blocks, _BLOCK, 3) segment starts
    ab: np.ndarray  # (n_blocks, _BLOCK, 3) segment vectors
    ab2: np.ndarray  # (n_blocks, _BLOCK) their squared lengths (at least 1e-300)
    super_centre: np.ndarray  # (3, n_super, 1) the superblocks' balls: centres (by coordinate), radii
    super_radius: np.ndarray  # (n_super, 1)
    blocks: np.ndarray  # (n_super _SUPER,) the block indices of superblock i at i _SUPER + j
    centre: np.ndarray  # (3, n_super, _SUPER) the balls of its blocks: centres (by coordinate), radii
    radius: np.ndarray  # (n_super, _SUPER) (-inf: padding)
    extent: float  # [m] no sample is farther from the origin

    @classmethod
    def of(cls, points: np.ndarray) -> _Blocks:
        origin = points[0]
        a = points[:-1] - origin  # (m, 3)
        ab = points[1:] - points[:-1]
        ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
        m = a.shape[0]
        n_blocks = -(-m // _BLOCK)
        seg = np.minimum(np.arange(n_blocks * _BLOCK), m - 1).reshape(n_blocks, _BLOCK)
        n_super = -(-n_blocks // _SUPER)
        blocks = np.minimum(np.arange(n_super * _SUPER), n_blocks - 1).reshape(n_super, _SUPER)
        padding = (np.arange(n_super * _SUPER) >= n_blocks).reshape(n_super, _SUPER)
        ends = np.concatenate([a[:, None, :], (a + ab)[:, None, :]], axis=1)  # (m, 2, 3)
        centre, radius = _balls(np.take(ends, seg, axis=0).reshape(n_blocks, 2 * _BLOCK, 3))
        in_super = np.take(seg, blocks, axis=0).reshape(n_super, -1)
        super_centre, super_radius = _balls(np.take(ends, in_super, axis=0).reshape(n_super, -1, 3))
        return cls(origin, np.take(a, seg, axis=0), np.take(ab, seg, axis=0), np.take(ab2, seg),
                   np.ascontiguousarray(super_centre.T[:, :, None]), super_radius[:, None], blocks.ravel(),
                   np.ascontiguousarray(np.take(centre, blocks, axis=0).transpose(2, 0, 1)),
                   np.where(padding, -np.inf, np.take(radius, blocks)),
                   float(np.max(np.sqrt(np.einsum("ij,ij->i", super_centre, super_centre)) + super_radius)))


def _balls(ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A ball (centres (k, 3), radii (k,)) around each of k sets of segment ends (k, j, 3): it holds them,
    so it holds the segments between them. (By coordinate: reductions over the middle of (k, j, 3) cost
    far more than over the last axis.)"""
    e = np.ascontiguousarray(ends.transpose(2, 0, 1))  # (3, k, j)
    centre = 0.5 * (e.min(axis=2) + e.max(axis=2))  # (3, k)
    e -= centre[:, :, None]
    e *= e
    return np.ascontiguousarray(centre.T), np.sqrt((e[0] + e[1] + e[2]).max(axis=1))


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
        self._blocks: _Blocks | None = None

    def blocks(self) -> _Blocks:
        """distance_to_path's segments in blocks and superblocks, with their balls, built once."""
        if self._blocks is None:
            self._blocks = _Blocks.of(self.points)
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
    """(n,) distance [m] from each of points (n, 3) to the nearest point of the sampled path's polyline (NaN
    for a point with a coordinate that is not finite).

    Exact: the same float as the minimum over all M segments of the point-to-segment distance, each
    (point, segment) by the one expression (`_segments_squared`); only which segments are evaluated is
    pruned, never one that could hold that minimum. The segments are in blocks of _BLOCK, the blocks in
    superblocks of _SUPER, each block and superblock inside a ball: no segment is nearer a point than its
    balls. Per point: the distances to every superblock's ball; to the balls of the _SUPER blocks of the
    nearest superblock; to the segments of the nearest of those blocks, whose minimum is the bound (plus
    _SLACK, far above the arithmetic's rounding). Then, in that superblock and in every other whose ball
    comes within the bound, every other block whose ball does too: to its segments.

    Cost, for P points, M segments, and per point S other superblocks and B other blocks within the bound:
    P (M / (_BLOCK _SUPER) + _SUPER (1 + S) + _BLOCK (1 + B)) distances to balls and segments, each a few
    vectorised flops. On the shipped scenarios' wrists S is at most 0.31 and B at most 0.25 (a neighbour,
    where the nearest point is near a block's end or where the path comes back near itself): 1000 points
    cost about 1-1.5 ms on a 10 m path here, 4-5 million instructions (25-30 million before the superblocks
    and the bound). Worst case, a point about as far from every segment (the centre of a circle): every
    superblock and block is within the bound, P (M / 64 + M / 8 + M) evaluations, as many segments as
    without pruning. Memory stays bounded: at most _CHUNK and 2^19 / n_blocks points at a time (the
    candidate pairs at most 2^19), at most _NARROW blocks per narrow phase."""
    g = samples.blocks()
    pts = np.asarray(points, dtype=float).reshape(-1, 3) - g.origin
    out = np.full(pts.shape[0], np.nan)
    chunk = max(16, min(_CHUNK, 2**19 // g.a.shape[0]))
    if np.isfinite(pts).all():
        for lo in range(0, pts.shape[0], chunk):
            out[lo:lo + chunk] = np.sqrt(_nearest_squared(g, pts[lo:lo + chunk]))
    else:
        finite = np.flatnonzero(np.isfinite(pts).all(axis=1))
        for lo in range(0, finite.size, chunk):
            rows = finite[lo:lo + chunk]
            out[rows] = np.sqrt(_nearest_squared(g, pts[rows]))
    return out


def _nearest_squared(g: _Blocks, p: np.ndarray) -> np.ndarray:
    """(n,) the squared distance from each of p (n, 3) (finite, relative to g.origin) to the nearest segment.
    (The masks are sparse: their flat indices are far cheaper than np.nonzero's pairs, np.take than fancy
    indexing.)"""
    n = p.shape[0]
    if n == 0:
        return np.empty(0)
    slack = _SLACK * (1.0 + g.extent + float(np.max(np.abs(p))))
    pt = np.ascontiguousarray(p.T)  # (3, n)
    # How near each superblock's ball comes: (n_super, n).
    below_super = _distance(g.super_centre[0] - pt[0], g.super_centre[1] - pt[1], g.super_centre[2] - pt[2])
    below_super -= g.super_radius
    # The bound: the segments of the nearest block (by its ball) of the nearest superblock.
    s = np.argmin(below_super, axis=0)
    below = _below(g, s, pt)  # (n, _SUPER)
    j = np.argmin(below, axis=1)
    nearest = np.take(g.blocks, s * _SUPER + j)
    best = _segments_squared(g, p, None, nearest)
    bound = np.sqrt(best)
    bound += slack
    # The other blocks whose balls come within the bound: in that superblock ...
    each = np.arange(n)
    near = below <= bound[:, None]
    near.ravel()[each * _SUPER + j] = False
    rows, k = np.divmod(np.flatnonzero(near), _SUPER)
    blocks = np.take(g.blocks, np.take(s, rows) * _SUPER + k)
    # ... and in every other superblock whose ball does.
    near = below_super <= bound
    near.ravel()[s * n + each] = False
    si, pi = np.divmod(np.flatnonzero(near), n)
    if si.size:
        below = _below(g, si, np.take(pt, pi, axis=1))
        i, k = np.divmod(np.flatnonzero(below <= np.take(bound, pi)[:, None]), _SUPER)
        rows = np.concatenate([rows, np.take(pi, i)])
        blocks = np.concatenate([blocks, np.take(g.blocks, np.take(si, i) * _SUPER + k)])
    for lo in range(0, rows.size, _NARROW):
        r = rows[lo:lo + _NARROW]
        np.minimum.at(best, r, _segments_squared(g, p, r, blocks[lo:lo + _NARROW]))
    return best


def _below(g: _Blocks, s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(k, _SUPER): how near each point q[:, i] (q (3, k)) the balls of superblock s[i]'s blocks come."""
    d = _distance(*(np.take(g.centre[c], s, axis=0) - q[c][:, None] for c in range(3)))
    d -= np.take(g.radius, s, axis=0)
    return d


def _distance(dx: np.ndarray, dy: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """sqrt(dx^2 + dy^2 + dz^2), elementwise, in dx's memory (dy's and dz's are overwritten)."""
    dx *= dx
    dy *= dy
    dz *= dz
    dx += dy
    dx += dz
    return np.sqrt(dx, out=dx)


def _segments_squared(g: _Blocks, p: np.ndarray, rows: np.ndarray | None, blocks: np.ndarray) -> np.ndarray:
    """(k,) the squared distance from each point p[rows[i]] (p[i] if rows is None) to the nearest segment of
    block blocks[i]: the narrow phase. Every (point q, segment a + u ab) is the one expression, element by
    element the same floats in whatever order: qa = q - a, u = clip((qa . ab) / |ab|^2, 0, 1),
    |qa - u ab|^2, the dot products by np.einsum("ij,ij->i") on (k _BLOCK, 3) rows (its own order of sums)."""
    qa = np.repeat(p, _BLOCK, axis=0) if rows is None else np.take(p, np.repeat(rows, _BLOCK), axis=0)
    qa -= np.take(g.a, blocks, axis=0).reshape(-1, 3)  # q - a
    ab = np.take(g.ab, blocks, axis=0).reshape(-1, 3)
    u = np.einsum("ij,ij->i", qa, ab)
    u /= np.take(g.ab2, blocks, axis=0).ravel()
    np.clip(u, 0.0, 1.0, out=u)
    for c in range(3):  # u ab, column by column (far cheaper than broadcasting u)
        ab[:, c] *= u
    qa -= ab  # qa - u ab
    d = np.einsum("ij,ij->i", qa, qa).reshape(-1, _BLOCK)
    while d.shape[1] > 1:  # the minimum of each row, halving (a minimum is exact: any order)
        half = d.shape[1] // 2
        d = np.minimum(d[:, :half], d[:, half:])
    return d[:, 0]
