"""The path error is exact however its search is pruned: `distance_to_path` gives, bit for bit, the minimum
over every segment of the sampled polyline of the one point-to-segment expression (a brute force here), on
points near and far from paths that come back near themselves, on the samples and segments themselves, and
where every segment is about as far (the pruning's worst case); and its pruning keeps what it states it
costs: about one block of segments per point that follows a path."""

from __future__ import annotations

import numpy as np
import pytest

from mmsim.paths import Arc, FigureEight, Line, Polyline
from mmsim.paths import tracking
from mmsim.paths.tracking import PathSamples, distance_to_path

PATHS = {
    "line": Line((0.5, -0.2, 0.95), (3.0, 0.4, 0.95)),
    "u_turn": Polyline(((0.55, -0.15, 0.95), (3.05, -0.15, 0.95), (3.05, 0.15, 0.95), (-1.45, 0.15, 0.95)), 0.15),
    "figure_eight": FigureEight((0.6, -0.15), 2.0, 1.2, 0.95),
    "circle": Arc((1.0, 0.5), 0.8, 0.0, 2.0 * np.pi, 0.95),
    # Out and back 1 mm beside itself, then off rising: legs nearer each other than a block is long.
    "back_on_itself": Polyline(((0.0, 0.0, 0.9), (2.0, 0.0, 0.9), (2.0, 0.001, 0.9), (0.3, 0.001, 0.9),
                                (0.0, 0.5, 1.4)), 0.0005),
    # A helix of three turns, 2 cm apart: every point near a turn is near the two beside it too.
    "helix": Arc((0.0, 0.0), 0.3, 0.0, 6.0 * np.pi, 0.8, 0.86),
    "two_segments": Line((0.0, 0.0, 1.0), (0.015, 0.0, 1.0)),
}


def brute_force(samples: PathSamples, points: np.ndarray) -> np.ndarray:
    """The distance to the nearest of all M segments, each by the expression distance_to_path evaluates."""
    origin = samples.points[0]
    a = samples.points[:-1] - origin
    ab = samples.points[1:] - samples.points[:-1]
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    p = np.asarray(points, dtype=float).reshape(-1, 3) - origin
    out = np.empty(p.shape[0])
    m = a.shape[0]
    for lo in range(0, p.shape[0], max(1, 200_000 // m)):
        q = p[lo:lo + max(1, 200_000 // m)]
        qa = (q[:, None, :] - a[None, :, :]).reshape(-1, 3)
        abr = np.broadcast_to(ab, (q.shape[0], m, 3)).reshape(-1, 3)
        u = np.clip(np.einsum("ij,ij->i", qa, abr) / np.tile(ab2, q.shape[0]), 0.0, 1.0)
        diff = qa - u[:, None] * abr
        out[lo:lo + q.shape[0]] = np.sqrt(np.einsum("ij,ij->i", diff, diff).reshape(-1, m).min(axis=1))
    return out


def clouds(samples: PathSamples, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Points near and far from the path, on it, and along a wrist-like curve beside it."""
    pts = samples.points
    m = pts.shape[0] - 1
    k = rng.integers(0, m, 1500)
    t = rng.random(1500)[:, None]
    on_segments = pts[k] + t * (pts[k + 1] - pts[k])
    lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
    out = {
        "on_samples": pts.copy(),
        "on_segments": on_segments,
        "mid_segments": 0.5 * (pts[:-1] + pts[1:]),
        "far": rng.uniform(lo - 20.0, hi + 20.0, (500, 3)),
        "box": rng.uniform(lo, hi, (1500, 3)),
        "wrist": on_segments[np.argsort(k * 2.0 + t[:, 0])] + 0.004 * np.sin(np.arange(1500) / 40.0)[:, None],
    }
    for scale in (1e-6, 1e-4, 1e-3, 1e-2, 1e-1):
        out[f"near_{scale:g}"] = on_segments + rng.normal(0.0, scale, on_segments.shape)
    return out


@pytest.mark.parametrize("name", sorted(PATHS))
def test_the_distance_is_the_brute_force_minimum_bit_for_bit(name, rng):
    samples = PathSamples(PATHS[name])
    for cloud, points in clouds(samples, rng).items():
        got, want = distance_to_path(samples, points), brute_force(samples, points)
        bad = np.flatnonzero(got.view(np.int64) != want.view(np.int64))
        assert bad.size == 0, (f"{name}/{cloud}: {bad.size} of {len(points)} points differ, e.g. at "
                               f"{points[bad[0]]}: {got[bad[0]]!r} instead of {want[bad[0]]!r}")



class _Corners:
    """Samples (duck-typed PathSamples) of a polyline that turns at every block boundary."""

    def __init__(self, rng: np.random.Generator, n_blocks: int):
        pts, d = [rng.normal(0.0, 3.0, 3)], None
        step = rng.uniform(0.003, 0.02)
        for i in range(n_blocks * tracking._BLOCK):
            if i % tracking._BLOCK == 0:
                d = rng.normal(size=3)
                d /= np.linalg.norm(d)
            pts.append(pts[-1] + step * d * (1.0 + 1e-3 * rng.normal()))
        self.points, self._blocks = np.array(pts), None

    def blocks(self):
        if self._blocks is None:
            self._blocks = tracking._Blocks.of(self.points)
        return self._blocks


def test_the_bound_keeps_a_block_whose_ball_the_rounding_puts_beyond_it(rng):
    """Where the rounding decides: a point beyond a block's end, on the ray from the block's ball's centre
    through it, is as far from the ball as from the end, and as far from the end of the block before it
    (the polyline turns there). The two ends' distances differ in their last bits, and the computed ball
    can come out beyond the bound by as much: the bound's slack keeps that block, or the minimum is lost
    (with no slack a few in ten thousand such points differ from the brute force)."""
    n, bad = 0, []
    for _ in range(300):
        samples = _Corners(rng, 6)
        pts, q = samples.points, []
        for b in range(6):
            block = pts[b * tracking._BLOCK:(b + 1) * tracking._BLOCK + 1]
            centre = 0.5 * (block.min(axis=0) + block.max(axis=0))
            for end in (block[0], block[-1]):
                ray = (end - centre) / np.linalg.norm(end - centre)
                q.extend(end + t * ray for t in rng.uniform(1e-4, 0.05, 6))
        q = np.array(q)
        got, want = distance_to_path(samples, q), brute_force(samples, q)
        bad.extend(q[got.view(np.int64) != want.view(np.int64)])
        n += len(q)
    assert not bad, f"{len(bad)} of {n} points differ from the brute force, e.g. {bad[0]}"

def test_where_every_segment_is_about_as_far_every_block_is_searched_and_the_answer_is_still_exact(rng):
    samples = PathSamples(PATHS["circle"])  # the centre is 0.8 m from every segment, to the sagitta
    centre = np.array([1.0, 0.5, 0.95])
    points = centre + rng.normal(0.0, 1e-3, (50, 3))
    points[0] = centre
    evaluated = _count_blocks(samples, points)
    np.testing.assert_array_equal(distance_to_path(samples, points), brute_force(samples, points))
    assert evaluated >= 0.9 * samples.blocks().a.shape[0] * len(points)  # the worst case the docstring states


def test_a_point_that_follows_the_path_costs_about_one_block_of_segments(rng):
    for name in ("line", "u_turn", "figure_eight", "circle"):
        samples = PathSamples(PATHS[name])
        wrist = clouds(samples, rng)["wrist"]
        assert _count_blocks(samples, wrist) <= 1.5 * len(wrist), name


def test_a_point_that_is_not_finite_has_no_distance_and_the_others_keep_theirs(rng):
    samples = PathSamples(PATHS["u_turn"])
    points = clouds(samples, rng)["near_0.01"][:200]
    broken = points.copy()
    broken[3, 0], broken[50, 2], broken[51] = np.nan, np.inf, -np.inf
    got = distance_to_path(samples, broken)
    assert np.isnan(got[[3, 50, 51]]).all()
    keep = np.setdiff1d(np.arange(200), [3, 50, 51])
    np.testing.assert_array_equal(got[keep], distance_to_path(samples, points)[keep])
    assert distance_to_path(samples, np.empty((0, 3))).shape == (0,)


def test_many_points_in_chunks_give_what_each_gives_alone(rng, monkeypatch):
    samples = PathSamples(PATHS["figure_eight"])
    points = clouds(samples, rng)["near_0.01"]
    whole = distance_to_path(samples, points)
    monkeypatch.setattr(tracking, "_CHUNK", 7)
    monkeypatch.setattr(tracking, "_NARROW", 3)
    np.testing.assert_array_equal(distance_to_path(samples, points), whole)
    np.testing.assert_array_equal(distance_to_path(samples, points[5]), whole[5:6])


def _count_blocks(samples: PathSamples, points: np.ndarray) -> int:
    """How many (point, block) pairs distance_to_path evaluates segment by segment."""
    counted = []
    narrow = tracking._segments_squared

    def counting(g, p, rows, blocks):
        counted.append(blocks.size)
        return narrow(g, p, rows, blocks)

    tracking._segments_squared = counting
    try:
        distance_to_path(samples, points)
    finally:
        tracking._segments_squared = narrow
    return sum(counted)
