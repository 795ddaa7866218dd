"""What a person sees first in the viewer: the 3-D camera frames the path and the robot's start, Figure 4's
panels have no legend over their curves and titles that say what each colour is, and the planned and the
actual base path have their own colours (the screenshot docs/viewer.png shows it; docs/viewer_screenshot.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmsim.output.recording.blueprint import (EYE_HALF_FOV_RAD, FIGURE4, PANELS, TRAIL_RGB, blueprint, panel_title,
                                              scene_eye, series_colors)
from mmsim.paths import Line
from mmsim.scenario.loader import load_scenario

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def vec(batch) -> np.ndarray:
    return np.array(batch.as_arrow_array().to_pylist()[0], dtype=float)


VIEW_ASPECT = 1.6  # width / height of the 3-D view as the blueprint lays it out on a 16:9 page


@pytest.mark.parametrize("name", ["u_turn", "figure_eight", "line", "circle", "waypoints", "sharp_turn"])
def test_camera_frames_the_path_and_the_start(name):
    """Seen from the eye, the path, the floor under it and the robot at its start (1.4 m tall) are all inside
    the view: within the horizontal half angle and the vertical one the view's aspect leaves."""
    sc = load_scenario(str(ROOT / "scenarios" / f"{name}.toml"))
    path = sc.path.sample(200)
    start = np.array([*sc.start.base_pose[:2], 0.0])
    eye = scene_eye(np.vstack([path, start]))
    position, target = vec(eye.position), vec(eye.look_target)
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    seen = np.vstack([path, path * [1, 1, 0], start, start + [0, 0, 1.4]]) - position
    depth = seen @ forward
    x, y = seen @ right / depth, seen @ up / depth
    assert np.all(depth > 0) and np.all(np.abs(x) < math.tan(EYE_HALF_FOV_RAD)), name
    assert np.all(np.abs(y) < math.tan(EYE_HALF_FOV_RAD) / VIEW_ASPECT), name
    assert position[2] > 1.0, "above the floor, looking down on the path"


def test_figure4_panels_have_no_legend_and_say_their_colours():
    assert panel_title("plots/shoulder_wrist", PANELS["plots/shoulder_wrist"]) == \
        "shoulder-wrist distance [m]: P blue, [P_min, P_max] grey"
    assert panel_title("plots/tracking", ("rho_B", "rho_A")) == "tracking errors [m]: rho_B blue, rho_A red"
    assert series_colors(("P", "P_min", "P_max"))[1] == series_colors(("P", "P_min", "P_max"))[2] != \
        series_colors(("P",))[0]
    bp = blueprint(PANELS, eye=scene_eye(np.zeros((1, 3))))
    figure4 = [v for v in _views(bp) if getattr(v, "origin", None) in FIGURE4]
    assert len(figure4) == 4
    for view in figure4:
        legend = view.properties["PlotLegend"]
        assert legend.visible.as_arrow_array().to_pylist() == [False]


def test_planned_and_actual_paths_have_their_own_colours():
    assert TRAIL_RGB["base"] != TRAIL_RGB["base_reference"] and TRAIL_RGB["wrist"] != TRAIL_RGB["gripper_reference"]
    assert len(set(TRAIL_RGB.values())) == len(TRAIL_RGB)


def _views(part):
    """Every view in a blueprint's containers."""
    root = getattr(part, "root_container", None) or part
    for child in getattr(root, "contents", []) or []:
        if hasattr(child, "contents") and not hasattr(child, "class_identifier"):
            yield from _views(child)
        else:
            yield child
