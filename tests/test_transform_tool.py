"""A tool scenario turned or mirrored (`mmsim.scenario.transform`) is the same task moved with the world: the
tool point's path moved, the tool frame R -> T R S, the offset o -> S o, and so the wrist centre's path moved
(docs/orientation.md; T = [[Q, 0], [0, 1]] the motion in space, S = diag(1, -1, 1) when mirrored, else I).

The expected frames, points and rates are computed here, from the motion's angle and mirror (numpy's own
matrices), never from the transform's; the rates are checked against finite differences of the moved frames.
"""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from mmsim.errors import ScenarioError
from mmsim.model import kinematics as kin
from mmsim.model import wrist as wr
from mmsim.paths.orientation import FixedOrientation, KeyframeOrientation, NormalOrientation, TangentOrientation
from mmsim.paths.tool import ToolPath
from mmsim.paths.transformed import PlanarMotion, Transformed, TransformedOrientation
from mmsim.scenario.transform import mirrored_tool_arm_q, transform_scenario

from support import PUMA, SCENARIOS
from test_transform import PATHS as TRANSFORM_PATHS

TOOL_SCENARIOS = ("table_wipe", "wall_seam", "roll_keyframes")
MOTIONS = {"rot90": PlanarMotion(math.pi / 2), "rot180": PlanarMotion(math.pi),
           "rot-90": PlanarMotion(-math.pi / 2), "mirror": PlanarMotion(mirror=True)}
# More general motions for the path-level checks: about a pivot, mirrored and turned.
MORE_MOTIONS = {**MOTIONS, "rot33_about_a_pivot": PlanarMotion(0.576, pivot=(1.0, -2.0)),
                "mirror_rot-90_about_a_pivot": PlanarMotion(-math.pi / 2, True, (0.3, 0.4))}
ROBOT = SimpleNamespace(geometry=PUMA.geometry)
FD_STEP = 1e-6  # central differences in s
TOL_FD = 2e-6
TOL_EXACT = 1e-12
# Mirrored, the chiral arm turns its joints differently (mmsim.scenario.transform): the orientation error of
# the mirrored run may exceed the original's by this much [deg] (measured: 1.237 against 1.227 on table_wipe,
# 0.054 against 0.057 on roll_keyframes, 10 s of each).
MIRROR_ORIENTATION_SLACK_DEG = 0.1
TURN_RUN_S = 3.0  # [s] of each turned run: roll_keyframes is past its first keyframe (s = 0.2) by then
MIRROR_RUN_S = 10.0  # [s]: table_wipe's first U-turn, where its orientation error peaks, is inside


def space_matrix(m: PlanarMotion) -> np.ndarray:
    """T: mirror y -> -y, then turn by the motion's angle about z."""
    c, s = math.cos(m.angle_rad), math.sin(m.angle_rad)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return turn @ np.diag([1.0, -1.0 if m.mirror else 1.0, 1.0])


def flip(m: PlanarMotion) -> np.ndarray:
    return np.diag([1.0, -1.0 if m.mirror else 1.0, 1.0])


def moved_point(p: np.ndarray, m: PlanarMotion) -> np.ndarray:
    """T (p - pivot) + pivot, pivot at height 0 (heights unchanged)."""
    pivot = np.array([*m.pivot, 0.0])
    return pivot + space_matrix(m) @ (np.asarray(p) - pivot)


def skew(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def samples(s_end: float, n: int = 29) -> np.ndarray:
    """s inside (0, s_end), off any round value (keyframes, a polyline's joints), FD_STEP from the ends."""
    return np.linspace(0.0137 * s_end, 0.9871 * s_end, n)


@functools.cache
def shipped(name: str):
    from mmsim.scenario.loader import load_scenario

    return load_scenario(SCENARIOS / f"{name}.toml")


def check_moved_frames(original, moved, m: PlanarMotion, s_values) -> None:
    """R' = T R S and w' = det(T) T w, w1' likewise, exactly; R' a rotation; dR'/ds = [w'] R' and dw'/ds = w1'
    by central differences of the moved frames."""
    T, S = space_matrix(m), flip(m)
    det = np.linalg.det(T)
    for s in s_values:
        _, R, w, w1 = (np.array(v) for v in original.pose(float(s)))
        _, R2, w2, w12 = (np.array(v) for v in moved.pose(float(s)))
        np.testing.assert_allclose(R2, T @ R @ S, atol=TOL_EXACT)
        np.testing.assert_allclose(R2 @ R2.T, np.eye(3), atol=TOL_EXACT)
        assert np.linalg.det(R2) == pytest.approx(1.0, abs=TOL_EXACT)
        np.testing.assert_allclose(w2, det * T @ w, atol=TOL_EXACT)
        np.testing.assert_allclose(w12, det * T @ w1, atol=TOL_EXACT)
        ahead, behind = (moved.pose(float(s) + k * FD_STEP) for k in (1, -1))
        dR = (np.array(ahead[1]) - np.array(behind[1])) / (2 * FD_STEP)
        np.testing.assert_allclose(dR, skew(w2) @ R2, atol=TOL_FD)
        np.testing.assert_allclose((np.array(ahead[2]) - np.array(behind[2])) / (2 * FD_STEP), w12, atol=TOL_FD)


def check_moved_wrist_path(original: ToolPath, moved: ToolPath, m: PlanarMotion, s_values) -> None:
    """The wrist centre's path (and the tool point's) is the original's moved: positions T r + b, derivatives
    T d, exactly; the offset S o."""
    T = space_matrix(m)
    np.testing.assert_allclose(moved.offset, flip(m) @ np.array(original.offset), atol=0)
    assert moved.s_end == original.s_end
    for s in s_values:
        rows, rows2 = original.evaluate(float(s)), moved.evaluate(float(s))
        np.testing.assert_allclose(rows2[0], moved_point(rows[0], m), atol=TOL_EXACT)
        np.testing.assert_allclose(rows2[1:], rows[1:] @ T.T, atol=TOL_EXACT)
        np.testing.assert_allclose(moved.tool.position(float(s)), moved_point(original.tool.position(float(s)), m),
                                   atol=TOL_EXACT)


# --- the pieces: the third derivative, the orientation --------------------------------------------

PATHS = TRANSFORM_PATHS  # the paths the planar motions are tested on (tests/test_transform.py)


@pytest.mark.parametrize("motion", MORE_MOTIONS.values(), ids=MORE_MOTIONS.keys())
@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_a_transformed_paths_third_derivative_is_the_turned_one(path, motion):
    """T p''' exactly (Q on the horizontal part, the height's unchanged), and the central difference of the
    moved path's second derivative."""
    moved, T = Transformed(path, motion), space_matrix(motion)
    for s in samples(path.s_end):
        np.testing.assert_allclose(moved.third_derivative(float(s)), T @ path.third_derivative(float(s)),
                                   atol=TOL_EXACT)
        fd = (moved.second_derivative(float(s) + FD_STEP) - moved.second_derivative(float(s) - FD_STEP)) / (2 * FD_STEP)
        np.testing.assert_allclose(moved.third_derivative(float(s)), fd, atol=1e-4 * max(1.0, np.abs(fd).max()))


def _rpy(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (f(math.radians(a)) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


ORIENTATIONS = {
    "fixed": lambda: FixedOrientation(_rpy(170.0, 20.0, 35.0)),
    "tangent": lambda: TangentOrientation(0.4),
    "normal_tilted": lambda: NormalOrientation((0.3, -0.8, 0.5), 0.7),
    "keyframes": lambda: KeyframeOrientation((0.3, 1.4, 2.9), (_rpy(180, 0, 180), _rpy(170, 15, 250),
                                                               _rpy(180, -10, 330))),
}


@pytest.mark.parametrize("motion", MORE_MOTIONS.values(), ids=MORE_MOTIONS.keys())
@pytest.mark.parametrize("kind", ORIENTATIONS)
def test_a_transformed_tool_path_is_the_task_moved_with_the_world(kind, motion):
    """Every kind of orientation, on a sine: the moved frames are T R S with their rates (exact and by finite
    differences), the wrist centre's path the original's moved, the orientation that follows the path handed
    the original path's rows."""
    from mmsim.scenario.transform import transformed_tool_path

    original = ToolPath(PATHS["sine"], ORIENTATIONS[kind](), (0.02, -0.05, 0.2))
    moved = transformed_tool_path(original, motion)
    assert isinstance(moved.orientation, TransformedOrientation)
    assert moved.orientation.uses_path == original.orientation.uses_path
    s = samples(original.s_end)
    check_moved_frames(original, moved, motion, s)
    check_moved_wrist_path(original, moved, motion, s)


# --- the shipped tool scenarios ------------------------------------------------------------------

CASES = [(name, motion) for name in TOOL_SCENARIOS for motion in MOTIONS]
# The one move the robot cannot make: wall_seam's probe, 84 deg across the forearm, mirrored, needs j5 at
# 96 deg on the arm's nominal pose (the forearm does not mirror: the Puma is chiral), inside j5's range
# (+-100 deg) but not its margin (0.1 rad). The loader says so.
REFUSED = {("wall_seam", "mirror")}


@pytest.mark.parametrize(("name", "motion"), CASES, ids=[f"{n}-{m}" for n, m in CASES])
def test_a_moved_tool_scenario_moves_its_task(name, motion):
    """The scenario's path is the task's, a new ToolPath: the wrist centre's path moved, the frames T R S."""
    sc = shipped(name)
    m = MOTIONS[motion]
    moved = transform_scenario(sc, m, ROBOT)
    assert moved.path is moved.tool.path and isinstance(moved.path, ToolPath)
    assert moved.tool.k_O == sc.tool.k_O
    s = samples(sc.path.s_end, 41)
    check_moved_wrist_path(sc.tool.path, moved.tool.path, m, s)
    check_moved_frames(sc.tool.path, moved.tool.path, m, s)


@pytest.mark.parametrize(("name", "motion"), CASES, ids=[f"{n}-{m}" for n, m in CASES])
def test_a_moved_tool_scenario_builds(name, motion):
    """The loader's checks of the moved scenario (reach, the band, the wrist's limits along the path) pass,
    but for the mirrored wall_seam, which the chiral arm cannot do within j5's margin (REFUSED)."""
    from mmsim.sim.runner import Runner

    sc = transform_scenario(shipped(name), MOTIONS[motion])
    if (name, motion) in REFUSED:
        with pytest.raises(ScenarioError) as info:
            Runner(sc, controller="paper")
        assert info.value.field == "tool.orientation" and "needs j5 = -96" in info.value.message
        return
    Runner(sc, controller="paper")


@pytest.mark.parametrize("name", TOOL_SCENARIOS)
def test_a_mirrored_tool_start_puts_the_tool_at_its_mirror_image(name):
    """The wrist centre at its mirror image, and j4..j6 so that the tool frame starts at T R0 S; each wrist
    angle the turn nearest the original's, within the limits."""
    sc = shipped(name)
    m = MOTIONS["mirror"]
    moved = transform_scenario(sc, m, ROBOT)
    q0, q = np.array(sc.start.arm_q), np.array(moved.start.arm_q)
    base0, base = np.array(sc.start.base_pose), np.array(moved.start.base_pose)
    R0, R = wr.tool_rotation(base0[2], q0), wr.tool_rotation(base[2], q)
    np.testing.assert_allclose(R, space_matrix(m) @ R0 @ flip(m), atol=1e-9)
    np.testing.assert_allclose(kin.wrist_in_world(PUMA.geometry, base, q),
                               moved_point(kin.wrist_in_world(PUMA.geometry, base0, q0), m), atol=1e-12)
    np.testing.assert_allclose(q[1:3], q0[1:3], atol=0)
    g = PUMA.geometry
    for j in (3, 4, 5):  # within the limits, at the turn nearest the original's that is
        assert g.q_min[j] <= q[j] <= g.q_max[j]
        nearer = q[j] - math.copysign(2 * math.pi, q[j] - q0[j])
        assert abs(q[j] - q0[j]) <= math.pi + 1e-12 or not g.q_min[j] <= nearer <= g.q_max[j]
    # The task's frame at the start is as far from the tool's as in the original (T, S orthogonal).
    gap0 = np.linalg.norm(sc.tool.path.rotation(sc.start.s_A) - R0)
    assert np.linalg.norm(moved.tool.path.rotation(moved.start.s_A) - R) == pytest.approx(gap0, abs=1e-9)


def test_a_mirrored_tool_start_beyond_the_wrists_limits_is_refused():
    """wall_seam's start with j5 at 90 deg (j5 within its range): mirrored, the tool frame needs |j5| = 103 deg
    on both wrist solutions, beyond +-100."""
    import dataclasses

    sc = shipped("wall_seam")
    q = (*sc.start.arm_q[:4], math.radians(90.0), sc.start.arm_q[5])
    sc = dataclasses.replace(sc, start=dataclasses.replace(sc.start, arm_q=q))
    assert mirrored_tool_arm_q(PUMA.geometry, 0.0, q, MOTIONS["mirror"]) is None
    with pytest.raises(ScenarioError) as info:
        transform_scenario(sc, MOTIONS["mirror"], ROBOT)
    assert info.value.field == "start.arm_deg" and "beyond their limits" in info.value.message


def test_the_mirrored_wrist_takes_the_solution_within_the_limits(rng):
    """Random starts, mirrored and turned: whenever an answer comes, the tool frame is T R0 S and every angle
    lies within its limits; of the two wrist solutions it is the nearer to the original j4..j6 when both fit."""
    g = PUMA.geometry
    m = PlanarMotion(0.7, True, (0.2, -0.3))
    T, S = space_matrix(m), flip(m)
    answered = 0
    for _ in range(200):
        q0 = tuple(rng.uniform(g.q_min[j] + 0.05, g.q_max[j] - 0.05) for j in range(6))
        theta = float(rng.uniform(-math.pi, math.pi))
        q = mirrored_tool_arm_q(g, theta, q0, m)
        if q is None:
            continue
        answered += 1
        np.testing.assert_allclose(wr.tool_rotation(m.yaw(theta), q), T @ wr.tool_rotation(theta, q0) @ S, atol=1e-9)
        assert all(g.q_min[j] <= q[j] <= g.q_max[j] for j in range(3, 6))
        # Every in-limits turn of either wrist solution is at least as far from the original j4..j6.
        dist = sum((a - b) ** 2 for a, b in zip(q[3:], q0[3:]))
        for branch in (q[3:], (q[3] + math.pi, -q[4], q[5] + math.pi)):
            for k4 in range(-2, 3):
                for k6 in range(-2, 3):
                    c = (branch[0] + 2 * math.pi * k4, branch[1], branch[2] + 2 * math.pi * k6)
                    if all(g.q_min[j] <= c[j - 3] <= g.q_max[j] for j in range(3, 6)):
                        assert dist <= sum((a - b) ** 2 for a, b in zip(c, q0[3:])) + 1e-12
    assert answered > 100


# --- the runs --------------------------------------------------------------------------------------


@functools.cache
def _run(name: str, motion: str | None, duration: float):
    from mmsim.scenario.loader import with_overrides
    from mmsim.sim.runner import Runner

    sc = with_overrides(shipped(name), duration=duration)
    if motion is not None:
        sc = transform_scenario(sc, MOTIONS[motion])
    return Runner(sc, controller="guarded").run()


FRAME_FREE = ("s_A", "s_B", "rho_A", "rho_B", "rho_r", "R_min", "R_max", "qd1", "qd2", "qd3", "qd4", "qd5", "qd6",
              "s_O", "e_O_deg")  # telemetry that does not depend on the world frame


@pytest.mark.parametrize("motion", ("rot90", "rot180", "rot-90"))
@pytest.mark.parametrize("name", TOOL_SCENARIOS)
def test_a_turned_tool_scenario_runs_as_the_original(name, motion):
    """Turned, the guarded run is the original's: the same orientation and tool path errors, the same
    frame-free telemetry, and the wrist's trail and the tool's frames turned back are the original's."""
    ref, r = _run(name, None, TURN_RUN_S), _run(name, motion, TURN_RUN_S)
    T = space_matrix(MOTIONS[motion])
    assert r.verdict == ref.verdict and r.t.size == ref.t.size
    np.testing.assert_allclose(r.orientation_error_deg, ref.orientation_error_deg, atol=1e-6)
    np.testing.assert_allclose(r.tool_path_error, ref.tool_path_error, atol=1e-8)
    np.testing.assert_allclose(r.tool_s, ref.tool_s, atol=1e-9)
    for field in FRAME_FREE:
        np.testing.assert_allclose(r.telemetry[field], ref.telemetry[field], atol=1e-5, err_msg=field)
    np.testing.assert_allclose(r.wrist.astype(float) @ T, ref.wrist, atol=1e-9)  # T^T x, the pivot at 0
    np.testing.assert_allclose(np.einsum("ji,njk->nik", T, r.tool_rotation), ref.tool_rotation, atol=1e-9)
    assert ref.orientation_error_deg.max() < 1.0  # the original tracks its task


@pytest.mark.parametrize("name", [n for n in TOOL_SCENARIOS if (n, "mirror") not in REFUSED])
def test_a_mirrored_tool_scenario_tracks_its_task_as_the_original(name):
    """Mirrored, the simulated tool starts at T R0 S, and the run's orientation error stays within
    MIRROR_ORIENTATION_SLACK_DEG of the original's (the chiral arm's joints move differently)."""
    ref, r = _run(name, None, MIRROR_RUN_S), _run(name, "mirror", MIRROR_RUN_S)
    m = MOTIONS["mirror"]
    np.testing.assert_allclose(r.tool_rotation[0], space_matrix(m) @ ref.tool_rotation[0] @ flip(m), atol=1e-9)
    assert r.verdict == ref.verdict and r.violations == 0
    mine, theirs = r.summary()["tracking"], ref.summary()["tracking"]
    assert mine["max_orientation_error_deg"] <= theirs["max_orientation_error_deg"] + MIRROR_ORIENTATION_SLACK_DEG
    assert mine["rms_orientation_error_deg"] <= theirs["rms_orientation_error_deg"] + MIRROR_ORIENTATION_SLACK_DEG
    assert r.orientation_error_deg[0] < 1e-6  # the tool starts on its task
