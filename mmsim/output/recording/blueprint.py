"""What the recording shows and how the viewer lays it out: the timeline, the trails and their colours, the
time-series panels (the first four are the paper's Figure 4, titled with what each colour is, without a
legend over the curves), the 3-D camera framed on the robot and the path, and the blueprint built in code
beside the logging."""

from __future__ import annotations

import math

import numpy as np
import rerun.blueprint as rrb

from mmsim.scenario.types import WINDOW_KINDS

TIMELINE = "sim_time"
TRAILS = ("wrist", "base", "gripper_reference", "base_reference")
# Actual paths and the references they follow, each its own colour (plotting.py uses the same ones).
TRAIL_RGB = {"wrist": (44, 160, 44), "gripper_reference": (214, 39, 40),
             "base": (31, 119, 180), "base_reference": (255, 127, 14)}
# Time-series panels: entity -> series. The first four are the paper's Figure 4 (and the reference separation).
PANELS = {
    "plots/tracking": ("rho_B", "rho_A"),
    "plots/shoulder_wrist": ("P", "P_min", "P_max"),
    "plots/projected": ("R", "R_min(z)", "R_max(z)"),
    "plots/separation": ("rho_r", "R_min", "R_max"),
    "plots/coordination": ("S_BA", "S_AB"),
    "plots/path_rates": ("s_A_dot", "s_B_dot"),
    "plots/base_command": ("v_B", "omega_B"),
    "plots/arm_rates": ("qd1", "qd2", "qd3", "qd4", "qd5", "qd6"),
    "plots/jacobian": ("det_J",),
    "plots/guard": ("guard_active", "governor_active", "guard_radial_mps"),
    "plots/disturbances": WINDOW_KINDS,
    # A tool task's (docs/orientation.md): the measured error, and the controller's own estimate of it.
    "plots/orientation": ("orientation_error_deg", "e_O_deg"),
    "plots/tool_path": ("tool_path_error_m",),
}
FIGURE4 = ("plots/tracking", "plots/shoulder_wrist", "plots/projected", "plots/separation")
# Series the recorder computes from the workspace sensor and the scenario, whatever the controller writes.
MEASURED_SERIES = {"P", "P_min", "P_max", "R", "R_min(z)", "R_max(z)", *WINDOW_KINDS}
BOUND_SERIES = {"P_min", "P_max", "R_min(z)", "R_max(z)", "R_min", "R_max"}
BOUND_RGBA = (150, 150, 150, 255)
SERIES_RGBA = ((31, 119, 180, 255), (214, 39, 40, 255), (44, 160, 44, 255), (255, 127, 14, 255),
               (148, 103, 189, 255), (140, 86, 75, 255))
SERIES_COLOUR_NAMES = ("blue", "red", "green", "orange", "purple", "brown")
TITLES = {"plots/tracking": "tracking errors [m]", "plots/shoulder_wrist": "shoulder-wrist distance [m]",
          "plots/projected": "projected distance [m]", "plots/separation": "reference separation [m]"}
SCENE_MARGIN_M = 0.8  # around the path and the start, so the whole robot is in view [m]
EYE_HALF_FOV_RAD = math.radians(35.0)  # about half the horizontal field of view of rerun's 3-D view, as laid out
EYE_FROM = np.array([-0.3, -1.0, 0.75])  # the camera looks from this direction (south, a little west, above)


def series_colors(series: tuple[str, ...]) -> list[tuple[int, int, int, int]]:
    """Grey for bounds, then blue, red, green, ... for the series, in order."""
    return [BOUND_RGBA if s in BOUND_SERIES else SERIES_RGBA[i % len(SERIES_RGBA)] for i, s in enumerate(series)]


def panel_title(entity: str, series: tuple[str, ...]) -> str:
    """A panel title that says what each colour is: `shoulder-wrist distance [m]: P blue, [P_min, P_max] grey`."""
    parts = [f"{s} {SERIES_COLOUR_NAMES[i % len(SERIES_RGBA)]}" for i, s in enumerate(series) if s not in BOUND_SERIES]
    bounds = [s for s in series if s in BOUND_SERIES]
    if bounds:
        parts.append(f"[{', '.join(bounds)}] grey")
    return f"{TITLES.get(entity, entity.split('/')[-1])}: {', '.join(parts)}"


def scene_eye(points_m: np.ndarray) -> rrb.EyeControls3D:
    """A camera that frames `points_m` ((n, 3) world [m]: the path, the start) with SCENE_MARGIN_M around."""
    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    lo, hi = pts.min(axis=0) - SCENE_MARGIN_M, pts.max(axis=0) + SCENE_MARGIN_M
    centre = (lo + hi) / 2
    centre[2] = 0.5  # about the base's top: the robot stands on the floor
    radius = float(np.linalg.norm(hi[:2] - lo[:2])) / 2  # of the ground the robot covers
    direction = EYE_FROM / np.linalg.norm(EYE_FROM)
    distance = radius / math.tan(EYE_HALF_FOV_RAD)
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=centre + distance * direction,
                             look_target=centre, eye_up=(0.0, 0.0, 1.0))


def panels_for(telemetry_fields: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """The panels with the series this run has: measured ones always, telemetry ones the controller writes."""
    have = set(telemetry_fields) | MEASURED_SERIES
    out = {}
    for entity, series in PANELS.items():
        kept = tuple(s for s in series if s in have)
        if kept:
            out[entity] = kept
    return out


def blueprint(panels: dict[str, tuple[str, ...]] = PANELS, eye: rrb.EyeControls3D | None = None) -> rrb.Blueprint:
    """The layout: the 3D scene with trails (camera `eye`) above tabs of the other panels and the events;
    Figure 4's panels in a column beside them; the side panels folded away, the time line open."""
    trails = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    figure4 = [e for e in FIGURE4 if e in panels]
    column = [rrb.TimeSeriesView(origin=e, name=panel_title(e, panels[e]), plot_legend=rrb.PlotLegend(visible=False))
              for e in figure4]
    others = [rrb.TimeSeriesView(origin=e, name=e.split("/")[1], plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop))
              for e in panels if e not in figure4]
    scene = rrb.Spatial3DView(origin="world", name="scene", time_ranges=trails, eye_controls=eye,
                              line_grid=rrb.LineGrid3D(visible=True, spacing=0.5))
    tabs = rrb.Tabs(*others, rrb.TextLogView(origin="events", name="events"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, tabs, row_shares=[3, 1.3]),
            rrb.Vertical(*column, name="Figure 4"),
            column_shares=[1.25, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
    )
