"""The tool task's geometry: the paths' third derivatives, the orientation profiles R(s) with their exact
rates w(s), w'(s), the keyframes' interpolation on SO(3), and the wrist centre's path r_w = r_t - R o, all
against finite differences and the profiles' own definitions (no MuJoCo)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmsim.errors import PathError
from mmsim.model.rotations import exp_so3, is_rotation, log_so3, rotation_angle, rpy_matrix
from mmsim.paths import Arc, Line, Polyline, Spline
from mmsim.paths.orientation import (FixedOrientation, KeyframeOrientation, NormalOrientation,
                                     TangentOrientation)
from mmsim.paths.tool import ToolPath

from test_paths import PATHS, _breakpoints

FD_STEP = 1e-6
TOL_D3 = 1e-5  # third derivative vs FD of the second
TOL_W = 1e-6  # w vs FD of R, [rad per path unit]
TOL_W1 = 2e-5  # w' vs FD of w
OFFSET = (0.02, -0.03, 0.15)  # a tool point off the tool axis too [m]
KEY_S = (0.3, 1.2, 2.0, 3.1)
KEY_R = tuple(rpy_matrix(math.pi, 0.2 * k, -1.1 * k) for k in range(4))  # pointing down, tilting and rolling


def _points(path, n=31) -> list[float]:
    """Interior s values away from the ends and from every joint, knot and keyframe (where rates may jump)."""
    breaks = list(_breakpoints(path)) + list(KEY_S)
    out = []
    for s in np.linspace(0.01, path.s_end - 0.01, n):
        if all(abs(s - b) > 1e-3 for b in breaks):
            out.append(float(s))
    return out


def _frame(orientation, path, s):
    d = None
    if path is not None:
        d = np.zeros((4, 3))
        path.eval_into(s, d)
        d[3] = path.third_derivative(s)
    R, w = np.zeros((3, 3)), np.zeros((2, 3))
    orientation.frame_into(s, d, R, w)
    return R, w


def _profiles(path) -> dict:
    return {
        "fixed": FixedOrientation(rpy_matrix(math.pi, 0.1, 0.4)),
        "tangent": TangentOrientation(0.7),
        "normal": NormalOrientation((0.1, -0.2, 1.0), -0.5),
        "keyframes": KeyframeOrientation(KEY_S, KEY_R),
    }


SURFACE_PATHS = {k: PATHS[k] for k in ("line_sloped", "arc_cw_helix", "sine", "figure_eight", "spline_6pt_3d",
                                       "polyline_3d")}


@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_third_derivative_matches_finite_differences(path):
    for s in _points(path):
        fd = (path.second_derivative(s + FD_STEP) - path.second_derivative(s - FD_STEP)) / (2 * FD_STEP)
        np.testing.assert_allclose(path.third_derivative(s), fd, rtol=TOL_D3, atol=TOL_D3, err_msg=f"s={s}")


@pytest.mark.parametrize("kind", ["fixed", "tangent", "normal", "keyframes"])
@pytest.mark.parametrize("path", SURFACE_PATHS.values(), ids=SURFACE_PATHS.keys())
def test_orientation_rates_match_finite_differences(path, kind):
    """R(s) is a rotation; R' = [w]x R and w' from central differences of R and of w."""
    orientation = _profiles(path)[kind]
    for s in _points(path, 15):
        R, w = _frame(orientation, path, s)
        assert is_rotation(R)
        (Rp, wp), (Rm, wm) = _frame(orientation, path, s + FD_STEP), _frame(orientation, path, s - FD_STEP)
        W = (Rp - Rm) / (2 * FD_STEP) @ R.T
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], w[0], atol=TOL_W, err_msg=f"w at s={s}")
        np.testing.assert_allclose((wp[0] - wm[0]) / (2 * FD_STEP), w[1], atol=TOL_W1, err_msg=f"w' at s={s}")


@pytest.mark.parametrize("path", SURFACE_PATHS.values(), ids=SURFACE_PATHS.keys())
def test_tangent_and_normal_frames_are_what_they_say(path):
    roll = 0.7
    tangent, normal = TangentOrientation(roll), NormalOrientation((0.1, -0.2, 1.0), roll)
    n = np.array((0.1, -0.2, 1.0)) / np.linalg.norm((0.1, -0.2, 1.0))
    for s in _points(path, 11):
        t = path.first_derivative(s) / np.linalg.norm(path.first_derivative(s))
        R, _ = _frame(tangent, path, s)
        np.testing.assert_allclose(R[:, 2], t, atol=1e-12)  # the tool axis along the tangent
        down = -np.array((0, 0, 1.0)) + t[2] * t
        x0 = down / np.linalg.norm(down)  # x before the roll: as nearly straight down as the axis allows
        np.testing.assert_allclose(R[:, 0], math.cos(roll) * x0 + math.sin(roll) * np.cross(t, x0), atol=1e-12)
        R, _ = _frame(normal, path, s)
        np.testing.assert_allclose(R[:, 2], -n, atol=1e-12)  # into the surface
        along = t - (t @ n) * n
        x0 = along / np.linalg.norm(along)
        np.testing.assert_allclose(R[:, 0], math.cos(roll) * x0 + math.sin(roll) * np.cross(-n, x0), atol=1e-12)


def test_keyframes_pass_through_their_orientations_with_a_continuous_angular_velocity():
    key = KeyframeOrientation(KEY_S, KEY_R)
    eps = 1e-7
    for i, (s, R_i) in enumerate(zip(KEY_S, KEY_R)):
        R, w = _frame(key, None, s)
        np.testing.assert_allclose(R, R_i, atol=1e-12)
        (_, w_before), (_, w_after) = _frame(key, None, s - eps), _frame(key, None, s + eps)
        np.testing.assert_allclose(w_before[0], w_after[0], atol=1e-5)  # C1: no jump of the angular velocity
        if i in (0, len(KEY_S) - 1):
            np.testing.assert_allclose(w[0], 0.0, atol=1e-12)  # at rest at the first and the last keyframe
        else:  # the knot velocity: the mean of the neighbouring segments' mean rates (body frame)
            h0, h1 = KEY_S[i] - KEY_S[i - 1], KEY_S[i + 1] - KEY_S[i]
            mean = 0.5 * (log_so3(KEY_R[i - 1].T @ R_i) / h0 + log_so3(R_i.T @ KEY_R[i + 1]) / h1)
            np.testing.assert_allclose(R_i.T @ w_after[0], mean, atol=1e-5)
    # Held before the first and after the last keyframe.
    for s, R_k in ((0.0, KEY_R[0]), (5.0, KEY_R[-1])):
        R, w = _frame(key, None, s)
        np.testing.assert_allclose(R, R_k, atol=0)
        assert not w.any()


def test_keyframes_turn_more_than_half_a_turn_in_total_and_stay_between_their_neighbours():
    """Rolls of 0, 100, 200 and 300 deg about the tool axis: the interpolation turns the tool 300 deg."""
    s, rolls = (0.0, 1.0, 2.0, 3.0), (0.0, 100.0, 200.0, 300.0)
    key = KeyframeOrientation(s, [rpy_matrix(math.pi, 0.0, math.radians(-r)) for r in rolls])
    total, R_prev = 0.0, _frame(key, None, 0.0)[0]
    for x in np.linspace(0.0, 3.0, 301)[1:]:
        R = _frame(key, None, x)[0]
        total += rotation_angle(R_prev.T @ R)
        R_prev = R
        np.testing.assert_allclose(R[:, 2], (0, 0, -1), atol=1e-9)  # only rolls about the (vertical) tool axis
    assert total == pytest.approx(math.radians(300.0), rel=1e-3)


@pytest.mark.parametrize("s, rotations, index, fragment", [
    ((0.0, 1.0, 1.0), KEY_R[:3], 2, "must be greater"),
    ((0.0, 1.0), (np.eye(3), exp_so3((0, 0, math.radians(175)))), 1, "within 170 deg"),
    ((0.0,), (np.eye(3),), None, "at least 2"),
])
def test_bad_keyframes_name_the_keyframe(s, rotations, index, fragment):
    with pytest.raises(PathError, match=fragment) as info:
        KeyframeOrientation(s, rotations)
    assert info.value.index == index


@pytest.mark.parametrize("kind", ["fixed", "tangent", "normal", "keyframes"])
@pytest.mark.parametrize("tool", [
    Line((0.5, -0.2, 0.8), (3.0, 0.4, 0.9)), Arc((1.0, 0.5), 0.8, -1.5, 2.5, 0.8, 1.0),
    Polyline([(0.5, -0.2, 0.8), (2.5, -0.2, 0.8), (2.5, 0.4, 0.8), (0.8, 0.4, 0.9)], 0.25),
    Spline([(0.5, -0.2, 0.8), (1.5, 0.1, 1.0), (3.0, -0.3, 0.9)])],
                         ids=["line", "helix", "u_turn", "spline"])
def test_the_wrist_path_is_the_tool_path_minus_the_turned_offset_with_exact_derivatives(tool, kind):
    path = ToolPath(tool, _profiles(tool)[kind], OFFSET)
    assert path.s_end == tool.s_end
    for s in _points(tool, 21):
        r = path.evaluate(s)
        R = path.rotation(s)
        np.testing.assert_allclose(r[0] + R @ np.array(OFFSET), tool.position(s), atol=1e-12)
        fd1 = (path.position(s + FD_STEP) - path.position(s - FD_STEP)) / (2 * FD_STEP)
        fd2 = (path.first_derivative(s + FD_STEP) - path.first_derivative(s - FD_STEP)) / (2 * FD_STEP)
        np.testing.assert_allclose(r[1], fd1, atol=1e-6, err_msg=f"s={s}")
        np.testing.assert_allclose(r[2], fd2, atol=2e-5, err_msg=f"s={s}")


def test_a_tool_path_whose_offset_is_on_the_axis_keeps_a_fixed_tool_pointing_down_straight_above_it():
    tool = Line((0.5, -0.2, 0.8), (3.0, -0.2, 0.8))
    path = ToolPath(tool, FixedOrientation(rpy_matrix(math.pi, 0.0, 0.0)), (0.0, 0.0, 0.15))
    for s in (0.0, 1.0, tool.s_end):
        np.testing.assert_allclose(path.position(s), tool.position(s) + (0, 0, 0.15), atol=1e-15)


@pytest.mark.parametrize("motion", [None, "turned", "mirrored"])
@pytest.mark.parametrize("kind", ["fixed", "tangent", "normal", "keyframes"])
@pytest.mark.parametrize("path", SURFACE_PATHS.values(), ids=SURFACE_PATHS.keys())
def test_the_rotation_alone_is_the_frames_bit_for_bit(path, kind, motion):
    """`Orientation.rotation` (what the run's tool errors read) is `frame`'s R to the last bit, without the rates;
    with the rows r, r' of the path alone; at the ends, the keyframes, between them, and moved (turned or
    mirrored, as a transformed scenario's is); and `ToolPath.rotation` is `pose`'s."""
    from mmsim.paths.transformed import PlanarMotion, Transformed, TransformedOrientation

    orientation = _profiles(path)[kind]
    if motion is not None:
        m = PlanarMotion(0.576, pivot=(1.0, -2.0)) if motion == "turned" else PlanarMotion(-math.pi / 2, True)
        path, orientation = Transformed(path, m), TransformedOrientation(orientation, m)
    s_values = [0.0, path.s_end, *KEY_S, *np.linspace(0.0, path.s_end, 57).tolist()]
    d = np.zeros((4, 3))
    for s in s_values:
        path.eval_into(s, d)
        d[3] = path.third_derivative(s)
        rows = d.tolist()
        assert orientation.rotation(s, rows[:2]) == orientation.frame(s, rows)[0], s
    tool = ToolPath(path, orientation, OFFSET)
    for s in s_values:
        assert tool.rotation_rows(s) == tool.pose(s)[1], s
        assert np.array_equal(tool.rotation(s), np.array(tool.pose(s)[1]))


@pytest.mark.parametrize("normal, unit", [
    ((0.0, 0.0, 1e308), (0.0, 0.0, 1.0)),  # |n| overflows a float: it was normalised to the zero vector
    ((1e308, 1e308, 1e308), (3 ** -0.5,) * 3),
    ((0.0, 0.0, 1e-300), (0.0, 0.0, 1.0)),  # |n|^2 underflows: it was refused as the zero vector
    ((0.0, -2.0, 0.0), (0.0, -1.0, 0.0)),
])
def test_a_normal_is_a_direction_of_any_length(normal, unit):
    """The surface's normal is normalised whatever its length (a float's whole range), and the loader takes
    every one that is not zero; the tool frame is then a rotation."""
    from mmsim.scenario.loader import parse_scenario

    np.testing.assert_allclose(NormalOrientation(normal, 0.3).normal, unit, rtol=1e-15, atol=1e-15)
    text = ('[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [3.0, 0.15, 0.95]\n'
            f'[tool.orientation]\ntype = "normal"\nnormal = [{normal[0]!r}, {normal[1]!r}, {normal[2]!r}]\n')
    sc = parse_scenario(text, "n.toml")
    np.testing.assert_allclose(sc.tool.path.orientation.normal, unit, rtol=1e-15, atol=1e-15)
    assert is_rotation(sc.tool.path.rotation(0.5))
