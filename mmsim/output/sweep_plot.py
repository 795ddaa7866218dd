"""A sweep at a glance (`mmsim sweep ... --plot OUT.png|.pdf|.svg`, matplotlib): the distribution of the
minimum workspace margin and of the worst rho_A over the trials, the two against each other, the outcome
against each parameter the sweep drew (`mmsim.output.sweep_sensitivity`), failing trials marked with their
reason, and the sweep's ranges in the caption.

It draws the payload `mmsim sweep --out` writes (the same dict), so a saved sweep can be drawn again:
    plot_sweep(json.load(open("trials.json")), "sweep.png")
Drawn on a `Figure` with the Agg canvas, like `mmsim.output.plotting`: no pyplot, safe headless. The file's
extension names the format (`mmsim.output.plotting.plot_format`). The figure's height follows its content:
a block of panels per SENSITIVITY_COLUMNS parameters, and the text band as tall as its lines.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np

from mmsim import DISTRIBUTION
from mmsim.errors import MmsimError
from mmsim.output import sweep_sensitivity as sens
from mmsim.output.files import write_atomic
from mmsim.output.plotting import plot_format
from mmsim.output.verdict import STATUSES

WIDTH_IN, TOP_IN, BLOCK_IN = 15.0, 4.7, 4.2  # the figure's width, the top panels', a block of sensitivity panels
SENSITIVITY_COLUMNS = 7  # parameters per block at most (the paper's seven gains in one)
BINS = 30
BAR_WIDTH = 0.8  # of a bin: the gap between bars keeps adjacent bins apart
MIN_SPAN_MM, MIN_SPAN_RHO_M = 10.0, 0.02  # the histograms' smallest ranges
OK_COLOUR, FAIL_COLOUR = sens.OK_COLOUR, sens.FAIL_COLOUR
REASONS_SHOWN = 8
REASON_CHARS = 98  # two columns of reasons fit the figure's width
REASON_PT, CAPTION_PT = 7.5, 9.0
PAD_IN = 0.08  # around and between the text band's blocks
LOG_SCALE_RATIO = 20  # a histogram whose tallest bar is this many times its lowest gets a log scale
TICK_PASSES = 4  # times the tick labels are thinned until none overlap
TICK_STEPS = (1, 2, 2.5, 5, 10)  # tick spacings, times a power of ten


def _matplotlib():
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import MaxNLocator
    except ImportError as err:
        raise MmsimError(f"the sweep plot needs matplotlib: pip install '{DISTRIBUTION}[plot]'") from err
    return Figure, FigureCanvasAgg, MaxNLocator


def check_plotting(path: str) -> None:
    """UsageError (exit 2) before a sweep whose plot could not be drawn: a format the extension does not name
    (.png, .pdf, .svg), or matplotlib missing."""
    from mmsim.errors import UsageError

    plot_format(path)
    try:
        _matplotlib()
    except MmsimError as err:
        raise UsageError(f"--plot {path}: {err}") from None


def short_reason(row: dict) -> str:
    """A failing trial's verdict in one short line: its status and the first clause of its reason."""
    v = row["verdict"]
    reason = v["reason"].split(";")[0]
    head = reason.split(": ")[0]
    text = f"#{row['index']} {v['status']}: {head if len(head) > 20 else reason}"
    return text if len(text) <= REASON_CHARS else text[:REASON_CHARS - 1] + "…"


def worst_first(rows) -> list[dict]:
    """The failing rows, worst first: by the verdicts' precedence, then the smallest margin."""
    def rank(r):
        m = r["min_margin_m"]
        return STATUSES.index(r["verdict"]["status"]), m if m is not None else -math.inf, r["index"]

    return sorted((r for r in rows if r["verdict"]["status"] != "ok"), key=rank)


def ranges_caption(payload: dict) -> str:
    """The sweep's ranges and settings, in words."""
    sw = payload.get("sweep", {})
    parts = []
    if sw.get("base_offset_xy_m"):
        parts.append(f"start offset ±{1000 * sw['base_offset_xy_m']:.0f} mm in x and y")
    if sw.get("base_offset_yaw_deg"):
        parts.append(f"±{sw['base_offset_yaw_deg']:.1f}° in heading")
    if payload.get("windows"):
        if sw.get("disturbance_shift_s"):
            parts.append(f"windows shifted ±{sw['disturbance_shift_s']:g} s")
        lo, hi = sw.get("disturbance_duration_scale", (1.0, 1.0))
        if (lo, hi) != (1.0, 1.0):
            parts.append(f"window lengths ×[{lo:g}, {hi:g}]")
        lo, hi = sw.get("disturbance_magnitude_scale", (1.0, 1.0))
        if (lo, hi) != (1.0, 1.0):
            parts.append(f"magnitudes ×[{lo:g}, {hi:g}]")
    for name, (lo, hi) in sw.get("parameters", {}).items():
        unit, factor = sens.SHOWN_UNITS.get(name, (sens.SWEPT.get(name, ""), 1.0))
        what = {"ctrl_dt": "ctrl_dt (whole multiples of sim_dt)", "path_scale": "path scale (about its start)"}
        parts.append(f"{what.get(name, name)} in [{factor * lo:g}, {factor * hi:g}]{' ' + unit if unit else ''}")
    drawn = "; ".join(parts) if parts else "no ranges declared (the trials differ in their noise seed only)"
    windows = ", ".join(w.split(" ", 1)[-1] for w in payload.get("windows", [])) or "none"
    return (f"{payload['n_trials']} trials of {payload['scenario']} ({payload.get('duration_s', float('nan')):g} s "
            f"each), controller {payload['controller']}, ik {payload.get('ik', 'analytic')}, seed {payload['seed']}. "
            f"Drawn uniformly: {drawn}. Disturbance windows: {windows}. A trial's margin is its smallest distance "
            f"to the workspace bounds [P_min, P_max] over every physics step (negative: violated).")


def _values(rows, key, scale=1.0) -> np.ndarray:
    return np.array([np.nan if r[key] is None else scale * r[key] for r in rows], dtype=float)


def _bins(values: np.ndarray, min_span: float) -> np.ndarray:
    """BINS bins over the values, at least min_span wide in all (trials that agree make a narrow peak)."""
    lo, hi = float(values.min()), float(values.max())
    pad = max(0.0, min_span - (hi - lo)) / 2
    return np.linspace(lo - pad, hi + pad, BINS + 1)


def _histogram(ax, values: np.ndarray, fails: np.ndarray, span: float) -> None:
    """Stacked bars of the ok and the failing trials, BAR_WIDTH of each bin (a bar per bin, never merged)."""
    finite = np.isfinite(values)
    if not finite.any():
        return
    edges = _bins(values[finite], span)
    groups = [(values[finite & ~fails], OK_COLOUR, "ok"), (values[finite & fails], FAIL_COLOUR, "failing")]
    groups = [g for g in groups if g[0].size]  # no legend entry for an empty group
    ax.hist([g[0] for g in groups], bins=edges, stacked=True, rwidth=BAR_WIDTH, color=[g[1] for g in groups],
            label=[g[2] for g in groups])
    ax.set_xlim(edges[0] - 0.02 * np.ptp(edges), edges[-1] + 0.02 * np.ptp(edges))
    counts = np.histogram(values[finite], bins=edges)[0]
    if counts.max() > LOG_SCALE_RATIO * counts[counts > 0].min():
        ax.set_yscale("log")  # a tall peak: single trials in the tails stay visible


def _workspace_bound(ax, margin_mm: np.ndarray, note: bool) -> None:
    """The bound (margin 0) as a line where the margins come near it, the axis widened to show it; else a
    note of how far they stay."""
    finite = margin_mm[np.isfinite(margin_mm)]
    if not finite.size:
        return
    lo, hi = float(finite.min()), float(finite.max())
    if lo <= 0.0 or lo < 0.5 * (hi - lo):
        left, right = ax.get_xlim()
        span = max(right, 0.0) - min(left, 0.0)
        ax.set_xlim(min(left, -0.02 * span), max(right, 0.02 * span))
        ax.axvline(0.0, color="k", lw=1.0, ls="--", label="workspace bound")
    elif note:
        ax.text(0.02, 0.97, f"workspace bound (0 mm) off the axis:\nevery trial stays ≥ {lo:.1f} mm inside",
                transform=ax.transAxes, fontsize=8, va="top", color="0.25",
                bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=1.0))


def _overview(fig, grid, rows, fails, margin, rho) -> list:
    """The top row: the two histograms and the margin against rho_A."""
    a1, a2, a3 = (fig.add_subplot(grid[0, i]) for i in range(3))
    _histogram(a1, margin, fails, MIN_SPAN_MM)
    _histogram(a2, rho, fails, MIN_SPAN_RHO_M)
    missing = int((~np.isfinite(margin)).sum())
    without = f" ({missing} {'trial' if missing == 1 else 'trials'} without one: not run)" if missing else ""
    for ax, label in ((a1, f"minimum workspace margin [mm]{without}"), (a2, "worst ρ_A [m]")):
        ax.set(xlabel=label, ylabel="trials")
        ax.grid(alpha=0.3)
    a1.set_title("minimum workspace margin of each trial")
    a2.set_title("worst gripper tracking error ρ_A of each trial")
    ok = ~fails & np.isfinite(margin) & np.isfinite(rho)
    bad = fails & np.isfinite(margin) & np.isfinite(rho)
    if ok.any():
        a3.scatter(margin[ok], rho[ok], s=14, color=OK_COLOUR, alpha=0.6, label="ok")
    if bad.any():
        a3.scatter(margin[bad], rho[bad], s=40, color=FAIL_COLOUR, marker="x", label="failing")
    at: dict[tuple[float, float], list[int]] = {}  # failing trials listed below, by the point they share
    position = {r["index"]: i for i, r in enumerate(rows)}
    for r in worst_first(rows)[:REASONS_SHOWN]:
        i = position[r["index"]]
        if bad[i]:
            at.setdefault((float(margin[i]), float(rho[i])), []).append(r["index"])
    for xy, indices in at.items():
        shown = ", ".join(f"#{k}" for k in indices[:3]) + (", …" if len(indices) > 3 else "")
        a3.annotate(shown, xy, xytext=(3, 3), textcoords="offset points",
                    fontsize=7, color=FAIL_COLOUR)
    a3.set(xlabel="minimum workspace margin [mm]", ylabel="worst ρ_A [m]", title="each trial")
    a3.grid(alpha=0.3)
    _workspace_bound(a1, margin, note=True)
    a3.set_xlim(a1.get_xlim())
    if np.isfinite(rho).any():
        a3.set_ylim(a2.get_xlim())
    _workspace_bound(a3, margin, note=False)
    for ax in (a1, a2, a3):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8)
    return [a1, a2, a3]


def _reason_columns(failing: list[dict]) -> tuple[list[str], list[str]]:
    """The listed reasons in two columns read down the left one, then the right one (worst first)."""
    lines = [short_reason(r) for r in failing[:REASONS_SHOWN]]
    if len(failing) > REASONS_SHOWN:
        lines.append(f"… and {len(failing) - REASONS_SHOWN} more (mmsim sweep --out lists every trial)")
    half = (len(lines) + 1) // 2
    return lines[:half], lines[half:]


def _text_band(fig, failing: list[dict], caption: str, panels_in: float) -> float:
    """The reasons (a header, then two columns) and the caption below them, as tall as their lines: sets the
    figure's height to panels_in [in] plus the band's and returns the band's height [in]."""
    left, right = _reason_columns(failing)
    texts = [fig.text(0.005, 0.0, "failing trials, worst first:" if failing else "no failing trial",
                      fontsize=REASON_PT, color=FAIL_COLOUR if failing else "0.3", family="monospace", va="top")]
    texts += [fig.text(x, 0.0, "\n".join(lines), fontsize=REASON_PT, color=FAIL_COLOUR, family="monospace", va="top")
              for x, lines in ((0.005, left), (0.5, right)) if lines]
    texts.append(fig.text(0.005, 0.0, "\n".join(textwrap.wrap(caption, 190)), fontsize=CAPTION_PT, va="top"))
    renderer = fig.canvas.get_renderer()
    heights = [t.get_window_extent(renderer).height / fig.dpi for t in texts]  # [in], whatever the figure's size
    lines_in = heights[0] + (max(heights[1:-1]) if len(texts) > 2 else 0.0)
    band_in = PAD_IN + lines_in + PAD_IN + heights[-1] + PAD_IN
    height_in = panels_in + band_in
    fig.set_size_inches(WIDTH_IN, height_in)
    texts[0].set_y((band_in - PAD_IN) / height_in)
    for t in texts[1:-1]:
        t.set_y((band_in - PAD_IN - heights[0]) / height_in)
    texts[-1].set_y((PAD_IN + heights[-1]) / height_in)
    return band_in


def _untangle_ticks(fig, axes, MaxNLocator) -> None:
    """Lay the figure out, and thin the tick labels of every axis whose labels overlap (values that cluster
    give long labels), until none do."""
    for _ in range(TICK_PASSES):
        fig.draw_without_rendering()
        renderer = fig.canvas.get_renderer()
        crowded = [axis for ax in axes for axis in (ax.xaxis, ax.yaxis)
                   if axis.get_scale() == "linear" and _overlap(axis, renderer)]
        if not crowded:
            return
        for axis in crowded:
            n = max(2, len([t for t in axis.get_majorticklabels() if t.get_text()]) // 2)
            axis.set_major_locator(MaxNLocator(nbins=n, steps=TICK_STEPS))


def _overlap(axis, renderer) -> bool:
    boxes = [t.get_window_extent(renderer) for t in axis.get_majorticklabels() if t.get_visible() and t.get_text()]
    return any(a.overlaps(b) for k, a in enumerate(boxes) for b in boxes[k + 1:])


def sweep_figure(payload: dict):
    """The figure of a sweep payload (see the module docstring)."""
    Figure, FigureCanvasAgg, MaxNLocator = _matplotlib()
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    rows = payload["trials"]
    fails = np.array([r["verdict"]["status"] != "ok" for r in rows], dtype=bool)
    margin = _values(rows, "min_margin_m", 1000.0)  # [mm]
    rho = _values(rows, "max_rho_A_m")  # [m]
    columns = sens.swept_columns(payload)
    per_block = max(1, math.ceil(len(columns) / max(1, math.ceil(len(columns) / SENSITIVITY_COLUMNS))))  # even
    blocks = [columns[k:k + per_block] for k in range(0, len(columns), per_block)]
    failing = worst_first(rows)
    caption = ranges_caption(payload) + (" " + sens.MARKERS if columns else "")

    fig = Figure(figsize=(WIDTH_IN, TOP_IN), dpi=100)
    FigureCanvasAgg(fig)
    n = len(sens.outcomes(rows))  # panel rows a block: 3, or 4 with a tool task's orientation error
    band_in = _text_band(fig, failing, caption, TOP_IN + BLOCK_IN * len(blocks) * n / 3)
    bottom = band_in / fig.get_size_inches()[1]  # the panels are laid out above the text band
    fig.set_layout_engine(ConstrainedLayoutEngine(rect=(0.0, bottom, 1.0, 1.0 - bottom)))

    agg = payload.get("aggregate", {})
    not_run = agg.get("infeasible_trials", 0)
    least = f"{np.nanmin(margin):.1f} mm" if np.isfinite(margin).any() else "n/a"  # (no trial ran: none)
    worst_rho = f"{np.nanmax(rho):.3f} m" if np.isfinite(rho).any() else "n/a"
    fig.suptitle(f"{payload['scenario']} sweep [{payload['controller']}]: {len(rows)} trials, "
                 f"{agg.get('violating_trials', 0)} violating, {agg.get('completed_trials', 0)} completed, "
                 f"{int(fails.sum())} failing{f' ({not_run} not run: infeasible)' if not_run else ''}; min margin "
                 f"{least}, worst ρ_A {worst_rho}")
    grid = fig.add_gridspec(1 + n * len(blocks), 1, height_ratios=[TOP_IN] + [BLOCK_IN / 3] * (n * len(blocks)))
    axes = _overview(fig, grid[0].subgridspec(1, 3), rows, fails, margin, rho)
    for k, block in enumerate(blocks):
        cells = grid[1 + n * k:1 + n * (k + 1)].subgridspec(n, per_block)
        axes += sens.draw_sensitivity(fig, cells, rows, block)
    for ax in axes:  # a few ticks to start with; _untangle_ticks thins what still overlaps
        small = ax not in axes[:3]
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() == "linear":
                axis.set_major_locator(MaxNLocator(nbins=4 if small else 6, steps=TICK_STEPS))
                formatter = axis.get_major_formatter()
                if hasattr(formatter, "set_useOffset"):  # whole values on the ticks, not an offset to add to each
                    formatter.set_useOffset(False)
    _untangle_ticks(fig, axes, MaxNLocator)
    fig.set_layout_engine("none")  # laid out: saving it does not lay it out again
    fig.failing_marked = [r["index"] for r in failing]  # for the caller and the tests
    return fig


def plot_sweep(payload: dict, out: str, dpi: int = 100) -> str:
    """Draw the sweep payload to out (.png, .pdf or .svg by its extension, written atomically); returns the path."""
    fmt = plot_format(out)
    fig = sweep_figure(payload)
    write_atomic(out, lambda f: fig.savefig(f, format=fmt, dpi=dpi))
    return out
