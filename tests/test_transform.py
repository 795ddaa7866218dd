"""Tests for the rigid motions of the floor (`mmsim.paths.transformed`, `mmsim.scenario.transform`) and for
the claim they serve: the paper's controller does not depend on the world frame; the printed one does
(docs/paper.md, section 4b).

The expected positions come from numpy's own rotation of the original path's samples, the expected
mirrored wrist from the forward kinematics of the original start; nothing is taken from the transform's
own matrices."""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from mmsim.errors import ScenarioError
from mmsim.model import kinematics as kin
from mmsim.paths import Arc, FigureEight, Line, Polyline, Sine, Spline
from mmsim.paths.transformed import PlanarMotion, Transformed
from mmsim.scenario.transform import mirrored_arm_q, transform_scenario
from mmsim.scenario.types import Obstacle, OdometryNoise, Push, Scenario, Start

from support import HOME_Q, PUMA, SCENARIOS

FD_STEP = 1e-6  # central differences in s
TOL_FD = 1e-6
ROBOT = SimpleNamespace(geometry=PUMA.geometry, home_arm_q=lambda: tuple(HOME_Q))
PATHS = {
    "line": Line((0.55, -0.15, 0.95), (5.55, -0.15, 1.05)),
    "helix": Arc((0.55, 0.6), 0.75, -math.pi / 2, 3 * math.pi, 0.85, 1.15),
    "sine": Sine((0.55, -0.15), 0.3, 5.0, 0.4, 2.5, 0.95),
    "figure_eight": FigureEight((1.0, 0.0), 2.0, 1.0, 1.0, heading_rad=0.4),
    "spline": Spline([(0, 0, 0.9), (1, 0.2, 1.0), (1.5, 1.5, 1.1), (0.5, 2.0, 0.9)]),
    "polyline": Polyline([(0.0, 0.0, 1.0), (3.0, 0.0, 1.0), (1.0, 1.5, 1.0)], 0.3),
}
MOTIONS = {"rot90": PlanarMotion(math.pi / 2), "rot33_about_a_pivot": PlanarMotion(0.576, pivot=(1.0, -2.0)),
           "mirror": PlanarMotion(mirror=True), "mirror_rot-90": PlanarMotion(-math.pi / 2, True, (0.3, 0.4))}


def _moved(xy: np.ndarray, m: PlanarMotion) -> np.ndarray:
    """(n, 2) points moved by m, computed here: mirror y -> -y about the pivot, then turn about it."""
    p = np.asarray(m.pivot)
    d = xy - p
    if m.mirror:
        d = d * np.array([1.0, -1.0])
    c, s = math.cos(m.angle_rad), math.sin(m.angle_rad)
    return p + d @ np.array([[c, s], [-s, c]])


@pytest.mark.parametrize("motion", MOTIONS.values(), ids=MOTIONS.keys())
@pytest.mark.parametrize("path", PATHS.values(), ids=PATHS.keys())
def test_a_transformed_path_is_the_moved_path(path, motion):
    """Positions are the original's moved, heights and s unchanged; the derivatives are exact (finite
    differences of the moved positions) and the horizontal speed is the original's."""
    moved = Transformed(path, motion)
    assert moved.s_end == path.s_end
    s = np.linspace(0.0, path.s_end, 37)[1:-1]
    orig = np.array([path.evaluate(float(x)) for x in s])
    new = np.array([moved.evaluate(float(x)) for x in s])
    np.testing.assert_allclose(new[:, 0, :2], _moved(orig[:, 0, :2], motion), atol=1e-12)
    np.testing.assert_allclose(new[:, :, 2], orig[:, :, 2], atol=0)
    ahead = np.array([moved.position(float(x) + FD_STEP) for x in s])
    behind = np.array([moved.position(float(x) - FD_STEP) for x in s])
    np.testing.assert_allclose(new[:, 1], (ahead - behind) / (2 * FD_STEP), atol=TOL_FD)
    np.testing.assert_allclose(np.hypot(new[:, 1, 0], new[:, 1, 1]), np.hypot(orig[:, 1, 0], orig[:, 1, 1]),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(new[:, 2, :2], axis=1), np.linalg.norm(orig[:, 2, :2], axis=1),
                               atol=1e-12)


def test_transform_scenario_moves_everything_that_lies_on_the_floor():
    """Turned 90 degrees about the origin, (x, y) -> (-y, x): the start pose and its yaw, the base
    reference, an obstacle's centre and yaw, a push's force, the odometry bias; heights, times, noise
    levels unchanged."""
    sc = Scenario(name="case", source="", path=PATHS["line"],
                  start=Start(base_pose=(0.1, 0.2, 0.3), base_reference=(0.5, -0.1)),
                  disturbances=(Push(1.0, 2.0, "link3", (10.0, 20.0, 5.0)),
                                OdometryNoise(0.0, 9.0, 0.01, 0.02, (0.03, -0.04, 0.05))),
                  obstacles=(Obstacle("box", (2.0, 1.0, 0.3), (0.2, 0.1, 0.3), yaw=0.2),))
    t = transform_scenario(sc, PlanarMotion(math.pi / 2), ROBOT)
    assert t.name == "case@rot90"
    assert t.start.base_pose == pytest.approx((-0.2, 0.1, 0.3 + math.pi / 2))
    assert t.start.base_reference == pytest.approx((0.1, 0.5)) and t.start.arm_q is None
    push, noise = t.disturbances
    assert push.force == pytest.approx((-20.0, 10.0, 5.0)) and (push.start, push.end) == (1.0, 2.0)
    assert noise.bias == pytest.approx((0.04, 0.03, 0.05)) and (noise.sigma_xy, noise.sigma_yaw) == (0.01, 0.02)
    (box,) = t.obstacles
    assert box.pos == pytest.approx((-1.0, 2.0, 0.3)) and box.yaw == pytest.approx(0.2 + math.pi / 2)
    assert box.size == sc.obstacles[0].size
    m = transform_scenario(sc, PlanarMotion(mirror=True), ROBOT)  # y -> -y: yaws and the yaw bias change sign
    assert m.start.base_pose == pytest.approx((0.1, -0.2, -0.3)) and m.obstacles[0].yaw == pytest.approx(-0.2)
    assert m.disturbances[0].force == pytest.approx((10.0, -20.0, 5.0))
    assert m.disturbances[1].bias == pytest.approx((0.03, 0.04, -0.05))


@pytest.mark.parametrize("arm_q", [None, (0.4, 0.6, -2.8, 0.1, -0.3, 0.2), (-0.9, 1.2, -2.4, 0.0, 0.0, 0.0)],
                         ids=["home", "turned_left", "turned_right"])
def test_a_mirrored_start_puts_the_wrist_at_its_mirror_image(arm_q):
    """The Puma560 is chiral (its shoulder offset d3): a mirrored scenario turns joint 1 so that the wrist
    centre starts at the mirror image of where it started, height and shoulder distance unchanged."""
    base = (0.3, -0.2, 0.25)
    sc = Scenario(name="case", source="", path=PATHS["line"], start=Start(base_pose=base, arm_q=arm_q))
    m = transform_scenario(sc, PlanarMotion(mirror=True), ROBOT)
    q0 = np.array(arm_q if arm_q is not None else HOME_Q)
    before = kin.wrist_in_world(PUMA.geometry, np.array(base), q0)
    after = kin.wrist_in_world(PUMA.geometry, np.array(m.start.base_pose), np.array(m.start.arm_q))
    np.testing.assert_allclose(after, before * np.array([1.0, -1.0, 1.0]), atol=1e-12)
    assert m.start.arm_q[1:] == tuple(q0[1:])
    assert mirrored_arm_q(PUMA.geometry, mirrored_arm_q(PUMA.geometry, q0)) == pytest.approx(tuple(q0))


def test_a_mirrored_start_beyond_joint_1s_limits_is_refused():
    q = (math.radians(-150.0), 0.17, -2.97, 0.0, 0.0, 0.0)  # mirrored: j1 = 31.6 + 150 deg, beyond 160
    sc = Scenario(name="case", source="", path=PATHS["line"], start=Start(arm_q=q))
    with pytest.raises(ScenarioError) as info:
        transform_scenario(sc, PlanarMotion(mirror=True), ROBOT)
    assert info.value.field == "start.arm_deg[0]" and "beyond its limits" in str(info.value)


# --- the claim: the paper's controller does not depend on the world frame ---------------------------

FRAMES = {"rot90": PlanarMotion(math.pi / 2), "rot180": PlanarMotion(math.pi), "rot-90": PlanarMotion(-math.pi / 2),
          "mirror": PlanarMotion(mirror=True)}
# Turned, the run is the same to the records' float32 precision; mirrored, the arm's joints move
# differently (the robot is chiral), so the wrist's trail and the margin differ by the arm's dynamics.
TRAIL_TOL_M = {"rot90": 1e-5, "rot180": 1e-5, "rot-90": 1e-5, "mirror": 2e-3}
MARGIN_TOL_M = {"rot90": 1e-6, "rot180": 1e-6, "rot-90": 1e-6, "mirror": 5e-4}
FRAME_RUN_S = 5.0  # [s] of `sine` under `paper`: the base turning both ways along its first bend


@functools.cache
def _frame_run(name: str, controller: str, motion: str | None, duration: float):
    from mmsim.scenario.loader import load_scenario, with_overrides
    from mmsim.sim.runner import Runner

    sc = with_overrides(load_scenario(SCENARIOS / f"{name}.toml"), duration=duration)
    if motion is not None:
        sc = transform_scenario(sc, FRAMES[motion])
    return Runner(sc, controller=controller).run()


@pytest.mark.parametrize("motion", FRAMES)
def test_the_paper_controller_does_not_depend_on_the_world_frame(motion):
    """`sine` turned by 90, 180, -90 degrees and mirrored: the same verdict and violations, the margin and
    the wrist's trail (moved back) within TRAIL_TOL_M, MARGIN_TOL_M. benchmarks/paper_claims.py frames runs
    every shipped scenario at full length."""
    ref, r = _frame_run("sine", "paper", None, FRAME_RUN_S), _frame_run("sine", "paper", motion, FRAME_RUN_S)
    m = FRAMES[motion]
    back = PlanarMotion(0.0, m.mirror)  # undo the turn, then the mirror (each its own inverse about the origin)
    xy = _moved(_moved(r.wrist[:, :2].astype(float), PlanarMotion(-m.angle_rad)), back)
    assert r.verdict == ref.verdict and r.violations == ref.violations and r.t.size == ref.t.size
    assert np.max(np.hypot(*(xy - ref.wrist[:, :2]).T)) < TRAIL_TOL_M[motion]
    assert abs(r.min_margin - ref.min_margin) < MARGIN_TOL_M[motion]
    np.testing.assert_allclose(r.telemetry["rho_r"], ref.telemetry["rho_r"], atol=TRAIL_TOL_M[motion])


PRINTED_LINE_RUN_S = 3.2  # [s]: each turned or mirrored `line` violates within its first 3 s under printed


@pytest.mark.parametrize("motion", FRAMES)
def test_the_printed_controller_completes_line_only_along_x(motion):
    """C2 swaps p' and q' in theta_Ar, which only a path heading along +x leaves alone: `line` as shipped
    holds under `printed` (tests/test_paper_claims.py), turned or mirrored it leaves the workspace."""
    ref, r = _frame_run("line", "printed", None, PRINTED_LINE_RUN_S), _frame_run("line", "printed", motion,
                                                                                 PRINTED_LINE_RUN_S)
    assert ref.violations == 0
    assert r.verdict.status == "violated" and r.first_violation_s < 3.0


def test_a_scenario_with_a_transformed_path_is_checked_like_any_other():
    """The loader's height check names the original path's key through the motion."""
    from mmsim.scenario.feasibility import height_keys

    path = Transformed(PATHS["line"], FRAMES["rot90"])
    assert height_keys(path) == [("start", 0.95), ("end", 1.05)]
    assert path.z_range() == pytest.approx((0.95, 1.05))
