"""What the recording shows and how the viewer lays it out: the timeline, the trails, the time-series
panels (the first four are the paper's Figure 4) and the blueprint built in code beside the logging."""

from __future__ import annotations

import rerun.blueprint as rrb

from mmsim.scenario.types import WINDOW_KINDS

TIMELINE = "sim_time"
TRAILS = ("wrist", "base", "gripper_reference", "base_reference")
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
}
FIGURE4 = ("plots/tracking", "plots/shoulder_wrist", "plots/projected", "plots/separation")
# Series the recorder computes from the workspace sensor and the scenario, whatever the controller writes.
MEASURED_SERIES = {"P", "P_min", "P_max", "R", "R_min(z)", "R_max(z)", *WINDOW_KINDS}
BOUND_SERIES = {"P_min", "P_max", "R_min(z)", "R_max(z)", "R_min", "R_max"}


def panels_for(telemetry_fields: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """The panels with the series this run has: measured ones always, telemetry ones the controller writes."""
    have = set(telemetry_fields) | MEASURED_SERIES
    out = {}
    for entity, series in PANELS.items():
        kept = tuple(s for s in series if s in have)
        if kept:
            out[entity] = kept
    return out


def blueprint(panels: dict[str, tuple[str, ...]] = PANELS) -> rrb.Blueprint:
    """The layout: the 3D scene with trails, Figure 4's panels beside it, then the other panels."""
    trails = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    views = {e: rrb.TimeSeriesView(origin=e, name=e.split("/")[1]) for e in panels}
    figure4 = [e for e in FIGURE4 if e in views]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="world", name="scene", time_ranges=trails,
                                           line_grid=rrb.LineGrid3D(visible=True, spacing=0.5)),
                         rrb.TextLogView(origin="events", name="events"), row_shares=[4, 1]),
            rrb.Vertical(*(views[e] for e in figure4), name="Figure 4"),
            rrb.Grid(*(v for e, v in views.items() if e not in figure4), grid_columns=1),
            column_shares=[3, 2, 1.5],
        ),
        rrb.TimePanel(timeline=TIMELINE),
    )
