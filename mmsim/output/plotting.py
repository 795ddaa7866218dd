"""The paper's Figures 3 and 4 for one run, as PNG, PDF or SVG by the file's extension (matplotlib, the
optional `plot` extra; `check_plot_output` checks both before a run).

Left: Figure 3, the xy plane: the desired gripper path, the base path as the planner built it (the base
reference), the actual wrist and base paths, obstacles. Right: Figure 4's panels, the tracking errors
rho_B and rho_A, the shoulder-wrist distance against [P_min, P_max], the projected distance against its
bounds at the actual wrist height (and the reference separation rho_r against [R_min, R_max]); below them
S_BA and S_AB, v_B and omega_B; with a tool task, the tool's orientation error and its tool point's path
error (measured from the simulated tool, docs/orientation.md). Disturbance windows are shaded on the time
axes and the path's completion is a dotted line, both named in the legend; the time panels' legends stand
beside them, off the curves.

Drawn on a `Figure` with the Agg canvas: no pyplot, no global backend change, safe headless and in threads.
"""

from __future__ import annotations

import math

import numpy as np

from mmsim import DISTRIBUTION
from mmsim.errors import UsageError
from mmsim.output.files import write_atomic
from mmsim.output.result import Result
from mmsim.scenario.types import WINDOW_KINDS, Scenario

FIGSIZE_IN = (15.0, 9.0)  # width, height [inch]; the PNG is FIGSIZE_IN * dpi pixels
PATH_SAMPLES = 500
BOUND_STYLE = dict(color="0.45", lw=1.0, ls="--")
FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}  # extension -> matplotlib format
# The rerun recording's colours (mmsim.output.recording.blueprint.TRAIL_RGB), as matplotlib names them.
WRIST, BASE, BASE_PLANNED = "tab:green", "tab:blue", "tab:orange"
WINDOW_COLOURS = ("orange", "tab:cyan", "tab:pink", "tab:olive", "tab:brown")  # by WINDOW_KINDS order


def plot_format(path: str) -> str:
    """The format `path`'s extension names; UsageError for any other."""
    ext = path[path.rfind("."):].lower() if "." in path.rsplit("/", 1)[-1] else ""
    if ext not in FORMATS:
        raise UsageError(f"--plot {path}: the extension names the format: .png, .pdf or .svg")
    return FORMATS[ext]


def check_plot_output(path: str) -> None:
    """Before a run: the format exists and matplotlib is there to draw it (UsageError otherwise)."""
    plot_format(path)
    _matplotlib()


def _matplotlib():
    try:
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.patches import Rectangle
        from matplotlib.transforms import Affine2D
    except ImportError as err:
        raise UsageError(f"--plot: plotting needs matplotlib: pip install '{DISTRIBUTION}[plot]'") from err
    return Figure, FigureCanvasAgg, Rectangle, Affine2D


def plot_result(result: Result, scenario: Scenario, out: str, dpi: int = 100) -> str:
    """Draw Figures 3 and 4 of `result` to `out` (.png, .pdf or .svg, written atomically); returns the path."""
    fmt = plot_format(out)
    fig = figure(result, scenario, dpi)
    write_atomic(out, lambda f: fig.savefig(f, format=fmt, dpi=dpi))
    return out


def figure(result: Result, scenario: Scenario, dpi: int = 100):
    """Figures 3 and 4 of `result` on a matplotlib Figure (Agg canvas): axes[0] is Figure 3, then the time panels."""
    Figure, FigureCanvasAgg, Rectangle, Affine2D = _matplotlib()
    fig = Figure(figsize=FIGSIZE_IN, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    tool = result.orientation_error_deg is not None  # a tool task: one more panel
    rows = 6 if tool else 5
    grid = fig.add_gridspec(rows, 2, width_ratios=(1.1, 1.0), height_ratios=(1, 1, 1, 0.8, 0.8, 0.8)[:rows])
    t = result.t
    nan = np.full(t.size, np.nan)
    tm = {name: result.telemetry.get(name, nan) for name in
          ("x_Bd", "y_Bd", "rho_B", "rho_A", "rho_r", "R_min", "R_max", "S_BA", "S_AB", "v_B", "omega_B")}
    status = "completed" if result.completed else f"{result.progress_fraction:.0%} of the path"
    if result.interrupted:
        status += ", interrupted"
    if result.fault:
        status += f", fault at {result.fault_time_s:.2f} s"
    fig.suptitle(f"{result.scenario}: controller {result.controller}, {status}, "
                 f"{result.violations} workspace violations (min margin {result.min_margin * 1e3:.0f} mm)")

    # Figure 3: paths in the xy plane [m].
    ax = fig.add_subplot(grid[:, 0])
    desired = scenario.path.sample(PATH_SAMPLES)
    ax.plot(desired[:, 0], desired[:, 1], color="0.6", lw=4, alpha=0.6, label="desired gripper path")
    ax.plot(tm["x_Bd"], tm["y_Bd"], color=BASE_PLANNED, ls="--", lw=1.4, zorder=3,  # dashes over the actual base
            label="planned base path (base reference)")
    ax.plot(result.wrist[:, 0], result.wrist[:, 1], color=WRIST, lw=1.2, label="wrist centre (actual)")
    ax.plot(result.base_pose[:, 0], result.base_pose[:, 1], color=BASE, lw=1.2, label="base (actual)")
    for ob in scenario.obstacles:
        box = Rectangle((-ob.size[0], -ob.size[1]), 2 * ob.size[0], 2 * ob.size[1], color="sienna", alpha=0.6)
        box.set_transform(Affine2D().rotate(ob.yaw).translate(ob.pos[0], ob.pos[1]) + ax.transData)
        ax.add_patch(box)
    if t.size:
        ax.plot(*result.base_pose[0, :2], "o", color=BASE, ms=6)
        ax.plot(*result.wrist[0, :2], "o", color=WRIST, ms=6)
    ax.set(xlabel="x [m]", ylabel="y [m]", title="Figure 3: gripper path and planned base path")
    ax.set_aspect("equal", adjustable="datalim")  # metres alike on both axes; the panel keeps its size
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    # Figure 4 and the coordination panels, on a shared time axis [s].
    axes = [fig.add_subplot(grid[i, 1]) for i in range(rows)]
    for a in axes[1:]:
        a.sharex(axes[0])
    a1, a2, a3, a4, a5 = axes[:5]
    a1.plot(t, tm["rho_B"], label="rho_B")
    a1.plot(t, tm["rho_A"], label="rho_A")
    a1.set(ylabel="[m]", title="tracking errors")
    a2.plot(result.t_step, result.P_step, color="tab:green", label="|wrist - shoulder|")
    a2.axhline(result.P_min, **BOUND_STYLE, label="P_min, P_max")
    a2.axhline(result.P_max, **BOUND_STYLE)
    a2.set(ylabel="[m]", title="shoulder-wrist distance and the dextrous workspace")
    lo, hi = result.projected_bounds()
    a3.plot(t, result.projected_distance(), color="tab:green", label="projected distance")
    a3.plot(t, lo, **BOUND_STYLE, label="R_min(z), R_max(z)")
    a3.plot(t, hi, **BOUND_STYLE)
    a3.plot(t, tm["rho_r"], color="tab:purple", lw=0.9, label="rho_r (references)")
    a3.plot(t, tm["R_min"], color="tab:purple", lw=0.7, ls=":", label="R_min, R_max")
    a3.plot(t, tm["R_max"], color="tab:purple", lw=0.7, ls=":")
    a3.set(ylabel="[m]", title="projected distance and the projected workspace")
    a4.plot(t, tm["S_BA"], label="S_BA")
    a4.plot(t, tm["S_AB"], label="S_AB")
    a4.set(title="coordination")
    a5.plot(t, tm["v_B"], label="v_B [m/s]")
    a5.plot(t, tm["omega_B"], label="omega_B [rad/s]")
    a5.set(title="base commands")
    if tool:
        a6 = axes[5]
        a6.plot(t, result.orientation_error_deg, color="tab:purple", label="orientation error [deg]")
        a6.plot(t, 1000.0 * result.tool_path_error, color="tab:brown", label="tool point path error [mm]")
        a6.set(title="the tool (simulated) against its task")
    axes[-1].set(xlabel="t [s]")
    t_end = t[-1] if t.size else 0.0
    for a in axes:
        for d in scenario.windows():
            colour = WINDOW_COLOURS[WINDOW_KINDS.index(d.kind) % len(WINDOW_COLOURS)]
            a.axvspan(d.start, min(d.end, t_end), color=colour, alpha=0.15, lw=0,
                      label=f"{d.kind.replace('_', ' ')} (disturbance)" if a is a1 else None)
        if not math.isnan(result.completed_at):  # named once, in the first panel's legend
            a.axvline(result.completed_at, color="0.3", lw=0.8, ls=":",
                      label=f"path completed ({result.completed_at:.1f} s)" if a is a1 else None)
        handles, labels = a.get_legend_handles_labels()
        named = dict(zip(labels, handles))  # one entry for each kind of window
        a.legend(named.values(), named.keys(), loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7,
                 borderaxespad=0.0, frameon=False)
        a.grid(alpha=0.3)
    for a in axes[:-1]:
        a.tick_params(labelbottom=False)
    return fig

