"""The tool errors' tracker in one call: `NearestTracker.follow` gives, bit for bit, the parameters that
`update` gives point by point (and leaves the tracker where `update` would), on wrists that follow a path,
paths that come back near themselves (where the window decides which leg is meant), points that jump
(far from where the last one landed), starts at either end and in the middle, and runs longer than a chunk."""

from __future__ import annotations

import numpy as np
import pytest

from mmsim.output import orientation
from mmsim.output.orientation import NearestTracker, tool_errors
from mmsim.paths import Arc, FigureEight, Line, Polyline
from mmsim.paths.tracking import PathSamples

from test_scenarios import SCENARIO_DIR

PATHS = {
    "line": Line((0.5, -0.2, 0.95), (3.0, 0.4, 0.95)),
    "u_turn": Polyline(((0.55, -0.15, 0.95), (3.05, -0.15, 0.95), (3.05, 0.15, 0.95), (-1.45, 0.15, 0.95)), 0.15),
    "figure_eight": FigureEight((0.6, -0.15), 2.0, 1.2, 0.95),
    # Out and back 1 mm beside itself: both legs are in every window near the turn, and nearly as near.
    "back_on_itself": Polyline(((0.0, 0.0, 0.9), (2.0, 0.0, 0.9), (2.0, 0.001, 0.9), (0.3, 0.001, 0.9)), 0.0005),
    "helix": Arc((0.0, 0.0), 0.3, 0.0, 6.0 * np.pi, 0.8, 0.86),
    "two_segments": Line((0.0, 0.0, 1.0), (0.015, 0.0, 1.0)),
}

# tool_errors' tool point distance is math.dist of Python floats, not numpy's norm: the same within this.
GAP_RTOL = 1e-13


def wrists(samples: PathSamples, rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Point sequences: a wrist that follows the path (lagging, noisy, pausing), one that runs backwards,
    one that jumps about, and one that stays put off the path."""
    pts = samples.points
    m = pts.shape[0] - 1
    along = np.sort(rng.uniform(0.0, m, n))
    along[n // 3:n // 3 + 50] = along[n // 3]  # a pause
    k = np.minimum(along.astype(int), m - 1)
    on = pts[k] + (along - k)[:, None] * (pts[k + 1] - pts[k])
    return {
        "follows": on + rng.normal(0.0, 0.003, on.shape),
        "backwards": on[::-1] + rng.normal(0.0, 0.001, on.shape),
        "jumps": pts[rng.integers(0, m + 1, n)] + rng.normal(0.0, 0.05, (n, 3)),
        "far": rng.uniform(pts.min(axis=0) - 2.0, pts.max(axis=0) + 2.0, (n, 3)),
        "still": np.tile(pts[m // 2] + 0.2, (n, 1)),
    }


@pytest.mark.parametrize("name", sorted(PATHS))
def test_follow_is_update_point_by_point_bit_for_bit(name, rng):
    samples = PathSamples(PATHS[name])
    for cloud, points in wrists(samples, rng, 400).items():
        for s_start in (0.0, 0.5 * samples.s_end, samples.s_end) if cloud in ("follows", "backwards") else (0.0,):
            one, many = NearestTracker(samples, s_start), NearestTracker(samples, s_start)
            want = np.array([one.update(p) for p in points])
            got = many.follow(points)
            bad = np.flatnonzero(got.view(np.int64) != want.view(np.int64))
            assert bad.size == 0, f"{name}/{cloud} from s = {s_start}: {bad.size} differ, first at {bad[0]}"
            assert many.k == one.k


def test_chunks_carry_the_tracker_over(rng, monkeypatch):
    """Chunks of 7 points: each chunk starts where the last one left the tracker."""
    monkeypatch.setattr(orientation, "_FOLLOW_CHUNK", 7)
    samples = PathSamples(PATHS["back_on_itself"])
    for points in wrists(samples, rng, 300).values():
        one, many = NearestTracker(samples), NearestTracker(samples)
        want = np.array([one.update(p) for p in points])
        assert np.array_equal(many.follow(points), want) and many.k == one.k


def test_the_window_keeps_the_leg_being_followed(rng):
    """On the leg back, 1 mm beside the leg out, the tracker stays on the leg back (s past the turn), though
    the leg out is within the window near the turn and nearer to some points: what the sequential search
    does and what makes the fixed point differ from each point's own nearest."""
    path = PATHS["back_on_itself"]
    samples = PathSamples(path)
    back = np.array([path.position(s) for s in np.linspace(0.6 * path.s_end, path.s_end, 400)])
    points = back + np.array([0.0, -0.0008, 0.0])  # nearer the leg out than the leg back
    tracker = NearestTracker(samples, 0.6 * path.s_end)
    s = tracker.follow(points)
    turn = 2.0 / (2.0 + 0.001 + 1.7)  # the share of the path at the turn's end
    assert np.all(s > turn * path.s_end * 0.99)


def test_tool_errors_are_those_of_the_point_by_point_tracker(rng):
    """tool_errors (with follow) against the same errors computed with `nearest` point by point."""
    from mmsim.scenario.loader import load_scenario

    sc = load_scenario(SCENARIO_DIR / "roll_keyframes.toml")
    path = sc.tool.path
    s_true = np.linspace(0.0, path.s_end, 600)
    wrist = np.array([path.position(s) for s in s_true]) + rng.normal(0.0, 0.002, (600, 3))
    R_tool = np.array([path.rotation(s) for s in s_true])
    got = tool_errors(path, 0.0, wrist, R_tool)
    tracker = NearestTracker(PathSamples(path))
    want_s = np.array([tracker.nearest(path, p) for p in wrist])
    assert np.array_equal(got.s, want_s)
    tip = wrist + np.einsum("nij,j->ni", R_tool, np.asarray(path.offset))
    on_tool = NearestTracker(PathSamples(path.tool))
    want_gap = np.array([np.linalg.norm(p - path.tool.position(on_tool.nearest(path.tool, p))) for p in tip])
    # math.dist of Python floats against numpy's norm: the same distance to the last bits
    np.testing.assert_allclose(got.tool_path_m, want_gap, rtol=GAP_RTOL, atol=0.0)


def _numpy_newton(path, s, point, max_step):
    """The Newton step of `nearest_on_path` written on numpy's rows, as it was (the reference)."""
    rows = path.evaluate(s)
    e = rows[0] - np.asarray(point)
    d2 = float(rows[1] @ rows[1] + e @ rows[2])
    step = float(e @ rows[1]) / (d2 if d2 > 0.0 else float(rows[1] @ rows[1]))
    return min(path.s_end, max(0.0, s - max(-max_step, min(max_step, step))))


# The scalar Newton step against numpy's: the same step but for the order of a dot product's sums [path units].
NEWTON_ATOL = 1e-12


@pytest.mark.parametrize("name", sorted(PATHS))
def test_the_scalar_newton_step_is_numpys(name, rng):
    """`nearest_on_path` on Python floats against the numpy form: points near the path and far off it (where
    |r'|^2 + e.r'' <= 0 and the step falls back on |r'|^2), clamped to max_step and to the path's ends."""
    path = PATHS[name]
    s = rng.uniform(-0.05, 1.05, 400) * path.s_end
    s = np.clip(s, 0.0, path.s_end)
    spread = rng.choice([0.01, 1.0], 400)[:, None]  # [m]: beside the path, or far off it
    points = np.array([path.position(v) for v in s]) + rng.normal(0.0, 0.3, (400, 3)) * spread
    rows = np.empty((3, 3))
    for v, p in zip(s.tolist(), points):
        for max_step in (1e-3, 10.0):
            got = orientation.nearest_on_path(path, v, p, max_step, rows)
            assert got == pytest.approx(_numpy_newton(path, v, p, max_step), abs=NEWTON_ATOL)
