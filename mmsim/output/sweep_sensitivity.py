"""A sweep's outcome against each parameter it drew (`mmsim sweep --plot`): one small scatter per parameter
and outcome (the trial's minimum workspace margin, its largest path error, when it completed the path, and
with a tool task its largest orientation error),
failing trials marked, so a sensitivity study is one command.

`swept_columns(payload)` reads the drawn values from the rows `mmsim sweep --out` writes: the controller
and task parameters (`parameters`), the start offsets, each window's shift and length factor and each
disturbance's magnitude factor; a column is drawn when its values differ between trials.
`draw_sensitivity(fig, gridspec, rows, columns)` fills one block of panels (matplotlib, no pyplot).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mmsim.scenario.parameters import SWEPT

OK_COLOUR, FAIL_COLOUR, NA_COLOUR = "tab:blue", "tab:red", "0.45"
MARKERS = ("Outcome against each drawn value, below: blue dots held, red crosses failed, red triangles did "
           "not complete the path (drawn at the time their run ended), grey ticks on the floor were not run "
           "(infeasible draws); a dashed line is the workspace bound (margin 0).")
# Where a parameter's values are shown in other units than the rows': name -> (unit, factor).
SHOWN_UNITS = {"ctrl_dt": ("ms", 1000.0)}


class Column(NamedTuple):
    label: str  # the parameter and its unit, as the panel's x label
    values: np.ndarray  # (n_trials,) in the label's unit; NaN where the trial has no value


class Outcome(NamedTuple):
    label: str  # the panel's y label
    values: np.ndarray  # (n_trials,) NaN where the trial has none


def _column(rows, get, label: str, factor: float = 1.0) -> Column:
    values = [get(r) for r in rows]
    return Column(label, np.array([np.nan if v is None else factor * v for v in values], dtype=float))


def _varies(column: Column) -> bool:
    finite = column.values[np.isfinite(column.values)]
    return finite.size > 1 and float(np.ptp(finite)) > 0.0


def swept_columns(payload: dict) -> list[Column]:
    """The drawn values that vary over the trials, controller and task parameters first (SWEPT's order)."""
    rows = payload["trials"]
    names = [n for n in SWEPT if any(n in r.get("parameters", {}) for r in rows)]
    columns = []
    for name in names:
        unit, factor = SHOWN_UNITS.get(name, (SWEPT[name], 1.0))
        label = f"{name} [{unit}]" if unit else ("path scale ×" if name == "path_scale" else name)
        columns.append(_column(rows, lambda r, n=name: r.get("parameters", {}).get(n), label, factor))
    columns += [_column(rows, lambda r: r.get("base_dx_m"), "start offset dx [mm]", 1000.0),
                _column(rows, lambda r: r.get("base_dy_m"), "start offset dy [mm]", 1000.0),
                _column(rows, lambda r: r.get("base_dyaw_deg"), "start offset dyaw [°]")]
    for i, window in enumerate(payload.get("windows", [])):
        what = window.split(" ", 1)[-1]

        def per_window(key, i=i):
            return lambda r: r[key][i] if i < len(r.get(key) or ()) else None

        columns += [_column(rows, per_window("window_shift_s"), f"{what}: window shift [s]"),
                    _column(rows, per_window("window_scale"), f"{what}: window length ×"),
                    _column(rows, per_window("magnitude_scale"), f"{what}: magnitude ×")]
    return [c for c in columns if _varies(c)]


def outcomes(rows) -> list[Outcome]:
    """What each panel row shows: the minimum margin [mm], the largest path error [mm], the completion time [s],
    and with a tool task the largest orientation error [deg]."""
    def get(key, factor=1.0):
        return np.array([np.nan if r.get(key) is None else factor * r[key] for r in rows], dtype=float)

    out = [Outcome("min margin [mm]", get("min_margin_m", 1000.0)),
           Outcome("max path error [mm]", get("max_path_error_m", 1000.0)),
           Outcome("completed at [s]", get("completed_at_s"))]
    orientation = get("max_orientation_error_deg")
    if np.isfinite(orientation).any():  # a tool task's
        out.append(Outcome("max orientation error [°]", orientation))
    return out


def draw_sensitivity(fig, grid, rows, columns: list[Column]) -> list:
    """Panels of every outcome (grid's rows) against every column (its columns, at most grid's width), the
    outcome's y axis shared along a row; returns the axes, row by row. grid: a (len(outcomes(rows)), k)
    gridspec.

    MARKERS says what the markers are (the caption carries it: a legend would cover the small panels).
    """
    status = np.array([r["verdict"]["status"] for r in rows])
    failed, not_run = (status != "ok") & (status != "infeasible"), status == "infeasible"
    ends = np.array([r.get("sim_time_s", np.nan) for r in rows], dtype=float)
    done = np.array([bool(r.get("completed")) for r in rows])
    grid_axes: list[list] = []
    shown = outcomes(rows)
    last = len(shown) - 1
    for i, outcome in enumerate(shown):
        row_axes: list = []
        for j, column in enumerate(columns):
            ax = fig.add_subplot(grid[i, j], sharey=row_axes[0] if row_axes else None,
                                 sharex=grid_axes[0][j] if grid_axes else None)
            x, y = column.values, outcome.values
            shown = np.isfinite(x) & np.isfinite(y)
            _points(ax, x[shown & ~failed], y[shown & ~failed], "held", OK_COLOUR, "o", 10)
            _points(ax, x[shown & failed], y[shown & failed], "failed", FAIL_COLOUR, "x", 24)
            if i == 2:  # not completed: at the end of its run
                late = np.isfinite(x) & ~done & ~not_run & np.isfinite(ends)
                _points(ax, x[late], ends[late], "not completed (at its end)", FAIL_COLOUR, "^", 14)
            if i == 0 and (not_run & np.isfinite(x)).any():
                ax.scatter(x[not_run], np.full(int(not_run.sum()), 0.03), transform=ax.get_xaxis_transform(),
                           marker="|", s=40, color=NA_COLOUR, label="not run (infeasible)")
            if i == 0 and np.isfinite(y).any() and np.nanmin(y) <= 0.0:
                ax.axhline(0.0, color="k", lw=0.8, ls="--", label="workspace bound")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7, labelleft=j == 0, labelbottom=i == last)
            if j == 0:
                ax.set_ylabel(outcome.label, fontsize=8)
            if i == last:
                ax.set_xlabel(column.label, fontsize=8)
            row_axes.append(ax)
        grid_axes.append(row_axes)
    for j, column in enumerate(columns):  # every drawn value in view, the not run ones too (drawn in the axes'
        _span(grid_axes[0][j], column.values)  # coordinates, which autoscaling leaves out)
    axes = [ax for row_axes in grid_axes for ax in row_axes]
    return axes


def _span(ax, x: np.ndarray) -> None:
    """x limits over every finite drawn value, padded 5 % (a value drawn alone: 5 % of its size, or 0.05)."""
    x = x[np.isfinite(x)]
    if not x.size:
        return
    lo, hi = float(np.min(x)), float(np.max(x))
    pad = 0.05 * (hi - lo) if hi > lo else 0.05 * (abs(lo) or 1.0)
    ax.set_xlim(lo - pad, hi + pad)


def _points(ax, x, y, label, colour, marker, size) -> None:
    if x.size:  # no legend entry for markers that are not there
        ax.scatter(x, y, s=size, color=colour, marker=marker, alpha=0.7, label=label, linewidths=1.0)
