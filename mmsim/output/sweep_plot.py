"""A sweep at a glance (`mmsim sweep ... --plot OUT.png`, matplotlib): the distribution of the minimum
workspace margin and of the worst rho_A over the trials, the two against each other, failing trials marked
with their reason, and the sweep's ranges in the caption.

It draws the payload `mmsim sweep --out` writes (the same dict), so a saved sweep can be drawn again:
    plot_sweep(json.load(open("trials.json")), "sweep.png")
Drawn on a `Figure` with the Agg canvas, like `mmsim.output.plotting`: no pyplot, safe headless.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np

from mmsim import DISTRIBUTION
from mmsim.errors import MmsimError
from mmsim.output.files import write_atomic
from mmsim.output.verdict import STATUSES

FIGSIZE_IN = (15.0, 6.2)
BINS = 30
MIN_SPAN_MM, MIN_SPAN_RHO_M = 10.0, 0.02  # the histograms' smallest ranges
OK_COLOUR, FAIL_COLOUR, NA_COLOUR = "tab:blue", "tab:red", "0.5"
REASONS_SHOWN = 8
REASON_CHARS = 98  # two columns of reasons fit the figure's width
LOG_SCALE_RATIO = 20  # a histogram whose tallest bar is this many times its lowest gets a log scale


def _matplotlib():
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:
        raise MmsimError(f"the sweep plot needs matplotlib: pip install '{DISTRIBUTION}[plot]'") from err
    return Figure, FigureCanvasAgg


def check_plotting(flag: str) -> None:
    """UsageError (exit 2) before a sweep whose plot could not be drawn: matplotlib is missing."""
    from mmsim.errors import UsageError

    try:
        _matplotlib()
    except MmsimError as err:
        raise UsageError(f"{flag}: {err}") from None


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


def _workspace_bound(ax, margin_mm: np.ndarray, note: bool) -> None:
    """The bound (margin 0) as a line where the margins come near it, else a note of how far they stay."""
    finite = margin_mm[np.isfinite(margin_mm)]
    if not finite.size:
        return
    lo, hi = float(finite.min()), float(finite.max())
    if lo <= 0.0 or lo < 0.5 * (hi - lo):
        ax.axvline(0.0, color="k", lw=1.0, ls="--", label="workspace bound")
    elif note:
        ax.text(0.02, 0.97, f"workspace bound (0 mm) off the axis:\nevery trial stays ≥ {lo:.1f} mm inside",
                transform=ax.transAxes, fontsize=8, va="top", color="0.25")


def sweep_figure(payload: dict):
    """The figure of a sweep payload (see the module docstring)."""
    Figure, FigureCanvasAgg = _matplotlib()
    rows = payload["trials"]
    fig = Figure(figsize=FIGSIZE_IN, dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    fails = np.array([r["verdict"]["status"] != "ok" for r in rows], dtype=bool)
    margin = _values(rows, "min_margin_m", 1000.0)  # [mm]
    rho = _values(rows, "max_rho_A_m")  # [m]
    agg = payload.get("aggregate", {})
    n_fail = int(fails.sum())
    worst_rho = np.nanmax(rho) if np.isfinite(rho).any() else math.nan
    fig.suptitle(f"{payload['scenario']} sweep [{payload['controller']}]: {len(rows)} trials, "
                 f"{agg.get('violating_trials', 0)} violating, {agg.get('completed_trials', 0)} completed, "
                 f"{n_fail} failing; min margin {np.nanmin(margin) if np.isfinite(margin).any() else math.nan:.1f} mm, "
                 f"worst ρ_A {worst_rho:.3f} m")
    grid = fig.add_gridspec(2, 3, height_ratios=(1.0, 0.34))
    a1, a2, a3 = (fig.add_subplot(grid[0, i]) for i in range(3))

    for ax, values, label, span in ((a1, margin, "minimum workspace margin [mm]", MIN_SPAN_MM),
                                    (a2, rho, "worst ρ_A [m]", MIN_SPAN_RHO_M)):
        finite = np.isfinite(values)
        if finite.any():
            edges = _bins(values[finite], span)
            ax.hist([values[finite & ~fails], values[finite & fails]], bins=edges, stacked=True,
                    color=[OK_COLOUR, FAIL_COLOUR], label=["ok", "failing"])
            ax.set_xlim(edges[0] - 0.02 * np.ptp(edges), edges[-1] + 0.02 * np.ptp(edges))
            counts = np.histogram(values[finite], bins=edges)[0]
            if counts.max() > LOG_SCALE_RATIO * counts[counts > 0].min():
                ax.set_yscale("log")  # a tall peak: single trials in the tails stay visible
        ax.set(xlabel=label, ylabel="trials")
        ax.grid(alpha=0.3)
    a1.set_title("minimum workspace margin of each trial")
    a2.set_title("worst gripper tracking error ρ_A of each trial")
    missing = int((~np.isfinite(margin)).sum())
    if missing:
        a1.text(0.02, 0.95, f"{missing} trials without a margin (did not run)", transform=a1.transAxes,
                va="top", color=NA_COLOUR, fontsize=8)
    ok = ~fails & np.isfinite(margin) & np.isfinite(rho)
    a3.scatter(margin[ok], rho[ok], s=14, color=OK_COLOUR, alpha=0.6, label="ok")
    bad = fails & np.isfinite(margin) & np.isfinite(rho)
    a3.scatter(margin[bad], rho[bad], s=40, color=FAIL_COLOUR, marker="x", label="failing")
    failing = worst_first(rows)
    position = {r["index"]: i for i, r in enumerate(rows)}
    for r in failing[:REASONS_SHOWN]:  # the trials whose reasons are listed
        i = position[r["index"]]
        if bad[i]:
            a3.annotate(f"#{r['index']}", (margin[i], rho[i]), xytext=(3, 3), textcoords="offset points",
                        fontsize=7, color=FAIL_COLOUR)
    a3.set(xlabel="minimum workspace margin [mm]", ylabel="worst ρ_A [m]", title="each trial")
    a3.grid(alpha=0.3)
    a3.set_xlim(a1.get_xlim())
    a3.set_ylim(a2.get_xlim())
    _workspace_bound(a1, margin, note=True)
    _workspace_bound(a3, margin, note=False)
    for ax in (a1, a2, a3):
        ax.legend(loc="upper right", fontsize=8)

    text = fig.add_subplot(grid[1, :])
    text.axis("off")
    lines = [short_reason(r) for r in failing[:REASONS_SHOWN]]
    if len(failing) > REASONS_SHOWN:
        lines.append(f"… and {len(failing) - REASONS_SHOWN} more (mmsim sweep --out lists every trial)")
    if lines:
        pairs = ["   ".join(f"{x:<{REASON_CHARS}}" for x in lines[k:k + 2]).rstrip() for k in range(0, len(lines), 2)]
        reasons = "\n".join(["failing trials, worst first:"] + pairs)
    else:
        reasons = "no failing trial"
    for t in (text.text(0.0, 1.0, reasons, va="top", ha="left", fontsize=7.5, color=FAIL_COLOUR if lines else "0.3",
                        family="monospace", transform=text.transAxes),
              text.text(0.0, 0.0, "\n".join(textwrap.wrap(ranges_caption(payload), 190)), va="bottom", ha="left",
                        fontsize=9, transform=text.transAxes)):
        t.set_in_layout(False)  # the panels above keep their size, however long the lines
    fig.failing_marked = [r["index"] for r in failing]  # for the caller and the tests
    return fig


def plot_sweep(payload: dict, out_png: str, dpi: int = 100) -> str:
    """Draw the sweep payload to out_png (written atomically); returns the path."""
    fig = sweep_figure(payload)
    write_atomic(out_png, lambda f: fig.savefig(f, format="png", dpi=dpi))
    return out_png
