"""Tests for mmsim.paths: exact derivatives against finite differences, continuity, validation."""

import math
import tracemalloc
from dataclasses import FrozenInstanceError

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmsim.paths import Arc, FigureEight, Line, Path, Polyline, Sine, Spline
from mmsim.paths.piecewise import solve_tridiagonal

FD_STEP = 1e-6  # central-difference step in s
TOL_D1 = 1e-6  # first derivative vs FD of the position
TOL_D2 = 1e-5  # second derivative vs FD of the first derivative
JOINT_OFFSET = 1e-4  # test points this far either side of joints/knots, so FD never straddles one
CONT_STEP = 1e-9  # half-gap across a joint in the continuity tests
TOL_CONT = 1e-8  # allowed jump across a joint, on top of the next row's change over the gap
TOL_C2 = 1e-6  # allowed jump of the second derivative at a spline knot
TOL_UNIT = 1e-12  # |horizontal derivative| == 1 for arc-length parameterisations
ALLOC_BUDGET_BYTES = 40  # peak above the bare loop's; the smallest temporary (a view) costs 48
HYPOTHESIS = settings(max_examples=50, deadline=None)

PATHS: dict[str, Path] = {
    "line_flat": Line((0.0, 0.0, 1.0), (3.0, 4.0, 1.0)),
    "line_sloped": Line([1.0, -1.0, 0.5], np.array([-2.0, 3.0, 1.2])),
    "arc_ccw": Arc((1.0, 2.0), 1.5, 0.3, 2.0, 0.8),
    "arc_cw_helix": Arc((0.0, 0.0), 0.7, -1.0, -4.0, 0.5, 1.1),
    "circle": Arc((0.5, -0.5), 1.0, 0.0, 2.0 * math.pi, 1.0),
    "sine": Sine((0.0, 0.0), 0.4, 5.0, 0.3, 1.5, 0.9),
    "figure_eight": FigureEight((1.0, 0.0), 2.0, 1.0, 1.0),
    "figure_eight_rotated_2laps": FigureEight((0.0, 1.0), 1.5, 2.5, 0.7, heading_rad=0.6,
                                              start_angle_rad=0.4, laps=2.0),
    "spline_2pt": Spline([(0.0, 0.0, 1.0), (2.0, 1.0, 1.5)]),
    "spline_3pt": Spline([(0.0, 0.0, 1.0), (1.0, 1.0, 1.2), (2.5, 0.0, 1.0)]),
    "spline_6pt_3d": Spline([(0, 0, 0.5), (1, 0.2, 0.9), (1.5, 1.5, 1.2), (0.5, 2.0, 0.8),
                             (-0.5, 1.0, 1.0), (0.2, 0.1, 0.6)]),
    "polyline_sharp_turn": Polyline([(0.0, 0.0, 1.0), (3.0, 0.0, 1.0), (1.0, 1.5, 1.0)], 0.3),
    "polyline_u_turn": Polyline([(0, 0, 1), (2, 0, 1), (2, 1, 1), (0, 1, 1)], 0.5),
    "polyline_3d": Polyline([(0, 0, 0.5), (2, 0, 1.0), (3, 2, 0.7), (1, 3, 1.2), (0, 1, 0.9)], 0.4),
}
ARC_LENGTH_KINDS = (Line, Arc, Polyline)


def _breakpoints(path: Path) -> tuple[float, ...]:
    return getattr(path, "joints", ()) or getattr(path, "knots", ())


def _test_points(path: Path) -> np.ndarray:
    """Interior s values, including either side of every joint, away from the clamped ends."""
    margin = 10.0 * JOINT_OFFSET
    s = list(np.linspace(margin, path.s_end - margin, 41))
    for b in _breakpoints(path):
        s += [b - JOINT_OFFSET, b + JOINT_OFFSET]
    return np.array([x for x in s if margin <= x <= path.s_end - margin])


def _assert_matches_finite_differences(path: Path, s: float) -> None:
    fd1 = (path.position(s + FD_STEP) - path.position(s - FD_STEP)) / (2.0 * FD_STEP)
    fd2 = (path.first_derivative(s + FD_STEP) - path.first_derivative(s - FD_STEP)) / (2 * FD_STEP)
    np.testing.assert_allclose(path.first_derivative(s), fd1, rtol=TOL_D1, atol=TOL_D1,
                               err_msg=f"first derivative at s={s}")
    np.testing.assert_allclose(path.second_derivative(s), fd2, rtol=TOL_D2, atol=TOL_D2,
                               err_msg=f"second derivative at s={s}")


def _assert_continuous_at(path: Path, s: float, rows: int) -> None:
    """Rows 0..rows-1 of evaluate() agree across s, up to what the next row moves them by."""
    before, after = path.evaluate(s - CONT_STEP), path.evaluate(s + CONT_STEP)
    for k in range(rows):
        if k < 2:
            slope = np.max(np.abs(np.concatenate([before[k + 1], after[k + 1]])))
            tol = TOL_CONT + 4.0 * CONT_STEP * slope
        else:
            tol = TOL_C2
        np.testing.assert_allclose(before[k], after[k], atol=tol, err_msg=f"row {k} jumps at s={s}")


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_derivatives_match_finite_differences(path):
    for s in _test_points(path):
        _assert_matches_finite_differences(path, s)


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_eval_into_matches_helpers_and_writes_every_element(path):
    out = np.full((3, 3), np.nan)
    for s in _test_points(path):
        assert path.eval_into(s, out) is None
        assert np.all(np.isfinite(out))
        expected = np.stack([path.position(s), path.first_derivative(s), path.second_derivative(s)])
        np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_eval_into_clamps_s(path):
    start, end = path.evaluate(0.0), path.evaluate(path.s_end)
    for s in (-1.0, -math.inf):
        np.testing.assert_array_equal(path.evaluate(s), start)
    for s in (path.s_end + 1.0, math.inf):
        np.testing.assert_array_equal(path.evaluate(s), end)
    assert not np.array_equal(start[0], path.evaluate(0.3 * path.s_end)[0])


def _traced_bytes(fn, s_values: list[float], out: np.ndarray) -> tuple[int, int]:
    """(retained, peak) bytes traced over fn(s, out) for each s, after a warm-up pass."""
    for s in s_values:
        fn(s, out)
    tracemalloc.start()
    try:
        base, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for s in s_values:
            fn(s, out)
        current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return current - base, peak - base


def _no_op(s: float, out: np.ndarray) -> None:
    pass


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_eval_into_does_not_allocate(path):
    out = np.empty((3, 3))
    s_values = [float(s) for s in np.linspace(-0.1, path.s_end + 0.1, 1000)]
    retained, peak = _traced_bytes(path.eval_into, s_values, out)
    _, loop_peak = _traced_bytes(_no_op, s_values, out)  # what the measuring loop itself costs
    assert retained <= loop_peak  # nothing kept between calls
    assert peak - loop_peak < ALLOC_BUDGET_BYTES  # no temporaries, not even an array view


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_horizontal_speed_is_positive(path):
    assert path.min_horizontal_speed() > 0.1
    if isinstance(path, ARC_LENGTH_KINDS):
        for s in _test_points(path):
            assert abs(math.hypot(*path.first_derivative(s)[:2]) - 1.0) < TOL_UNIT


@pytest.mark.parametrize("half_width, half_height", [(2, 1), (1, 1), (0.5, 3), (5, 1)])
def test_figure_eight_min_speed_matches_closed_form(half_width, half_height):
    # speed^2 = a^2 w + b^2 (2w - 1)^2 with w = cos^2 t in [0, 1]; minimum at w = 1/2 - a^2/(8 b^2).
    a, b = half_width, half_height
    expected = math.sqrt(a * a / 2 - a**4 / (16 * b * b)) if a < 2 * b else b
    path = FigureEight((0.0, 0.0), a, b, 1.0, heading_rad=0.3)
    assert path.min_horizontal_speed(n=20001) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("path", [p for p in PATHS.values() if isinstance(p, Polyline)],
                         ids=[k for k, p in PATHS.items() if isinstance(p, Polyline)])
def test_polyline_is_g1_with_fillets_of_the_corner_radius(path):
    for joint in path.joints[1:-1]:
        _assert_continuous_at(path, joint, rows=2)
    for lo, hi in zip(path.joints[:-1], path.joints[1:]):
        _, (dx, dy, _), (ddx, ddy, _) = path.evaluate(0.5 * (lo + hi))
        curvature = abs(dx * ddy - dy * ddx)
        assert curvature == pytest.approx(0.0, abs=1e-12) or curvature == pytest.approx(
            1.0 / path.corner_radius, rel=1e-12)
    z = [p[2] for p in path.waypoints]
    np.testing.assert_allclose(path.position(0.0), path.waypoints[0], atol=1e-12)
    np.testing.assert_allclose(path.position(path.s_end), path.waypoints[-1], atol=1e-12)
    z_min, z_max = path.z_range()
    assert min(z) - 1e-12 <= z_min and z_max <= max(z) + 1e-12


def test_polyline_u_turn_is_a_semicircle_between_the_legs():
    path = PATHS["polyline_u_turn"]
    assert path.s_end == pytest.approx(1.5 + math.pi * 0.5 + 1.5, rel=1e-12)
    np.testing.assert_allclose(path.first_derivative(path.s_end), (-1.0, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(path.position(1.5 + 0.25 * math.pi), (2.0, 0.5, 1.0), atol=1e-12)


@pytest.mark.parametrize("path", [p for p in PATHS.values() if isinstance(p, Spline)],
                         ids=[k for k, p in PATHS.items() if isinstance(p, Spline)])
def test_spline_interpolates_waypoints_and_is_c2(path):
    for knot, waypoint in zip(path.knots, path.waypoints):
        np.testing.assert_allclose(path.position(knot), waypoint, atol=1e-12)
    for knot in path.knots[1:-1]:
        _assert_continuous_at(path, knot, rows=3)
    np.testing.assert_allclose(path.second_derivative(0.0), 0.0, atol=1e-12)  # natural ends
    np.testing.assert_allclose(path.second_derivative(path.s_end), 0.0, atol=1e-12)
    chords = [math.dist(p[:2], q[:2]) for p, q in zip(path.waypoints, path.waypoints[1:])]
    np.testing.assert_allclose(np.diff(path.knots), chords, rtol=1e-12)


def test_simple_geometry():
    line, helix, circle = PATHS["line_sloped"], PATHS["arc_cw_helix"], PATHS["circle"]
    np.testing.assert_allclose(line.position(line.s_end), (-2.0, 3.0, 1.2), atol=1e-12)
    assert line.horizontal_length() == pytest.approx(5.0, rel=1e-12)
    assert circle.horizontal_length() == pytest.approx(2.0 * math.pi, rel=1e-5)
    np.testing.assert_allclose(circle.position(0.0), circle.position(circle.s_end), atol=1e-12)
    radii = np.hypot(*(helix.sample(50)[:, :2] - helix.center).T)
    np.testing.assert_allclose(radii, helix.radius, rtol=1e-12)
    assert helix.z_range() == pytest.approx((0.5, 1.1), abs=1e-12)
    # Negative sweep runs clockwise, positive counter-clockwise.
    np.testing.assert_allclose(helix.first_derivative(0.0)[:2], (math.sin(-1.0), -math.cos(-1.0)))
    arc = PATHS["arc_ccw"]
    np.testing.assert_allclose(arc.first_derivative(0.0)[:2], (-math.sin(0.3), math.cos(0.3)))
    sine = PATHS["sine"]  # a quarter wavelength in, the offset is +amplitude, left of the axis
    axis_point = np.array([math.cos(0.4), math.sin(0.4)]) * 1.5 / 4
    offset = sine.position(1.5 / 4)[:2] - axis_point
    np.testing.assert_allclose(offset, 0.3 * np.array([-math.sin(0.4), math.cos(0.4)]), atol=1e-12)
    eight = PATHS["figure_eight_rotated_2laps"]
    assert eight.s_end == pytest.approx(4.0 * math.pi)
    np.testing.assert_allclose(eight.position(0.0), eight.position(eight.s_end), atol=1e-12)


def test_sample_and_inputs_are_stored_as_tuples_of_floats():
    path = PATHS["spline_6pt_3d"]
    samples = path.sample(7)
    assert samples.shape == (7, 3)
    np.testing.assert_array_equal(samples[0], path.position(0.0))
    np.testing.assert_array_equal(samples[-1], path.position(path.s_end))
    line = PATHS["line_sloped"]
    assert type(line.start) is tuple and all(type(v) is float for v in line.end)
    assert all(type(v) is float for p in path.waypoints for v in p)
    with pytest.raises(FrozenInstanceError):
        line.start = (0.0, 0.0, 0.0)


def test_solve_tridiagonal_matches_dense_solve(rng):  # rng: conftest, seeded by MMSIM_TEST_SEED
    m = 7
    sub, sup = rng.uniform(0.1, 1.0, m), rng.uniform(0.1, 1.0, m)
    diag = 2.0 * (sub + sup) + rng.uniform(0.0, 1.0, m)
    rhs = rng.normal(size=(m, 3))
    dense = np.diag(diag) + np.diag(sub[1:], -1) + np.diag(sup[:-1], 1)
    np.testing.assert_allclose(solve_tridiagonal(sub, diag, sup, rhs),
                               np.linalg.solve(dense, rhs), rtol=1e-12, atol=1e-12)


NAN, INF = math.nan, math.inf
REJECTIONS = {
    "line_vertical": (lambda: Line((1, 1, 0), (1, 1, 2)), r"end must differ horizontally"),
    "line_nan": (lambda: Line((NAN, 0, 0), (1, 0, 0)), r"start must be finite"),
    "line_2d_point": (lambda: Line((0, 0), (1, 0, 0)), r"start must have 3 coordinates"),
    "line_not_numbers": (lambda: Line((0, 0, 0), "abc"), r"end must be 3 numbers"),
    "arc_radius_negative": (lambda: Arc((0, 0), -1.0, 0, 1, 1), r"radius must be > 0, got -1.0"),
    "arc_radius_zero": (lambda: Arc((0, 0), 0.0, 0, 1, 1), r"radius must be > 0"),
    "arc_sweep_zero": (lambda: Arc((0, 0), 1.0, 0, 0.0, 1), r"sweep_rad must be nonzero"),
    "arc_z_end_inf": (lambda: Arc((0, 0), 1.0, 0, 1, 1, INF), r"z_end must be finite"),
    "arc_center_3d": (lambda: Arc((0, 0, 0), 1.0, 0, 1, 1), r"center must have 2 coordinates"),
    "sine_length": (lambda: Sine((0, 0), 0, 0.0, 0.1, 1, 1), r"length must be > 0"),
    "sine_wavelength": (lambda: Sine((0, 0), 0, 1, 0.1, -1, 1), r"wavelength must be > 0"),
    "sine_amplitude": (lambda: Sine((0, 0), 0, 1, -0.1, 1, 1), r"amplitude must be in \[0, 100000\] m"),
    "sine_heading_nan": (lambda: Sine((0, 0), NAN, 1, 0.1, 1, 1), r"heading_rad must be finite"),
    "eight_half_width": (lambda: FigureEight((0, 0), 0.0, 1, 1), r"half_width must be > 0"),
    "eight_half_height": (lambda: FigureEight((0, 0), 1, -2, 1), r"half_height must be > 0"),
    "eight_laps": (lambda: FigureEight((0, 0), 1, 1, 1, laps=0), r"laps must be > 0"),
    "eight_z_text": (lambda: FigureEight((0, 0), 1, 1, "high"), r"z must be a number"),
    "spline_one_point": (lambda: Spline([(0, 0, 0)]), r"waypoints must have at least 2"),
    "spline_duplicate": (lambda: Spline([(0, 0, 0), (1, 0, 0), (1, 0, 0)]),
                         r"waypoints\[1\] and waypoints\[2\] coincide horizontally"),
    "spline_vertical_step": (lambda: Spline([(0, 0, 0), (0, 0, 1)]), r"waypoints\[0\] and"),
    "spline_nan": (lambda: Spline([(0, 0, 0), (1, NAN, 0)]), r"waypoints\[1\] must be finite"),
    "polyline_radius_zero": (lambda: Polyline([(0, 0, 0), (1, 0, 0)], 0.0),
                             r"corner_radius must be > 0"),
    "polyline_radius_too_big": (lambda: Polyline([(0, 0, 0), (1, 0, 0), (1, 1, 0)], 2.0),
                                r"corner_radius 2.0 is too large: waypoints\[0\]->waypoints\[1\]"),
    "polyline_reversal": (lambda: Polyline([(0, 0, 0), (2, 0, 0), (1, 0, 0)], 0.1),
                          r"waypoints\[1\] reverses the path"),
    "polyline_collinear": (lambda: Polyline([(0, 0, 0), (1, 0, 0), (2, 0, 1)], 0.1),
                           r"waypoints\[1\] is collinear"),
    "polyline_duplicate": (lambda: Polyline([(0, 0, 0), (0, 0, 0), (1, 1, 0)], 0.1),
                           r"waypoints\[0\] and waypoints\[1\] coincide"),
    "sample_n": (lambda: PATHS["circle"].sample(1), r"n must be >= 2"),
}


@pytest.mark.parametrize("make, message", REJECTIONS.values(), ids=REJECTIONS.keys())
def test_invalid_parameters_raise_value_error_naming_them(make, message):
    with pytest.raises(ValueError, match=message):
        make()


# --- property tests: random valid parameters -> exact derivatives agree with finite differences ---

_real = st.floats(-3.0, 3.0)
_size = st.floats(0.2, 3.0)
_xy = st.tuples(_real, _real)
_analytic_paths = st.one_of(
    st.builds(Arc, _xy, _size, _real, st.floats(0.2, 7.0) | st.floats(-7.0, -0.2), _size, _size),
    st.builds(Sine, _xy, _real, _size, st.floats(0.0, 1.0), _size, _size),
    st.builds(FigureEight, _xy, _size, _size, _size, _real, _real, st.floats(0.5, 3.0)),
)


@HYPOTHESIS
@given(path=_analytic_paths, fraction=st.floats(0.01, 0.99))
def test_random_analytic_paths_match_finite_differences(path, fraction):
    _assert_matches_finite_differences(path, fraction * path.s_end)


@st.composite
def _walks(draw, min_turn: float, max_turn: float) -> list[tuple[float, float, float]]:
    """Waypoints of a horizontal walk: steps of 1-2 m, turns of min_turn-max_turn rad either way."""
    n = draw(st.integers(3, 7))
    heading, x, y = draw(_real), draw(_real), draw(_real)
    points = [(x, y, draw(_size))]
    for _ in range(n - 1):
        step = draw(st.floats(1.0, 2.0))
        x, y = x + step * math.cos(heading), y + step * math.sin(heading)
        points.append((x, y, draw(_size)))
        heading += draw(st.floats(min_turn, max_turn)) * draw(st.sampled_from((-1.0, 1.0)))
    return points


@HYPOTHESIS
@given(waypoints=_walks(0.0, 2.5), fraction=st.floats(0.01, 0.99))
def test_random_spline_interpolates_and_matches_finite_differences(waypoints, fraction):
    path = Spline(waypoints)
    for knot, waypoint in zip(path.knots, waypoints):
        np.testing.assert_allclose(path.position(knot), waypoint, atol=1e-9)
    for knot in path.knots[1:-1]:
        _assert_continuous_at(path, knot, rows=3)
    _assert_matches_finite_differences(path, fraction * path.s_end)


@HYPOTHESIS
@given(waypoints=_walks(0.1, 2.0), radius=st.floats(0.05, 0.25), fraction=st.floats(0.01, 0.99))
def test_random_polyline_is_g1_and_matches_finite_differences(waypoints, radius, fraction):
    path = Polyline(waypoints, radius)  # tan(1.0) * 0.25 * 2 < 1 m: every fillet fits
    for joint in path.joints[1:-1]:
        _assert_continuous_at(path, joint, rows=2)
    s = fraction * path.s_end
    if min(abs(s - j) for j in path.joints) > 2.0 * FD_STEP:
        _assert_matches_finite_differences(path, s)
