"""The picture of `mmsim compare --plot OUT.png|.pdf|.svg` (matplotlib, the `plot` extra): one row per
scenario. Left, the actual shoulder-wrist distance against [P_min, P_max] over simulated time, one band per
controller from the smallest to the largest distance in each 0.1 s (so a one-step excursion shows); right,
the path error over time (its largest in each bin, log scale), each controller's legend entry with its
verdict. A line that stops early is a run that ended early (completed, stalled or faulted).

It draws the payload `mmsim compare --out TABLE.json` writes, so a saved comparison can be drawn again:
    plot_compare(json.load(open("table.json")), "compare.png")
Drawn on a `Figure` with the Agg canvas (no pyplot), like `mmsim.output.plotting`.
"""

from __future__ import annotations

import numpy as np

from mmsim.output.files import write_atomic
from mmsim.output.plotting import check_plot_output, plot_format

ROW_HEIGHT_IN, WIDTH_IN, TITLE_IN = 2.4, 15.0, 0.8
MIN_PATH_ERROR_M = 1e-4  # the log axis' floor [m]
BOUND_STYLE = dict(color="0.3", lw=1.0, ls="--")


def verdict_label(row: dict) -> str:
    """A run's legend entry: the controller and its verdict in a few words."""
    status = row["verdict"]["status"]
    if status == "violated":
        return f"{row['controller']}: violated, {row['violations']} steps"
    if status == "ok":
        return f"{row['controller']}: ok, done at {row['completed_at_s']:.0f} s"
    return f"{row['controller']}: {status}, {100 * row['progress_fraction']:.0f} %"


def plot_compare(payload: dict, out: str, dpi: int = 100) -> str:
    """Draw the comparison to `out` (the extension decides the format) and return out."""
    check_plot_output(out)  # the format, and matplotlib there to draw it (UsageError otherwise)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fmt = plot_format(out)
    runs = payload["runs"]
    scenarios = list(dict.fromkeys(r["scenario"] for r in runs))
    controllers = list(dict.fromkeys(r["controller"] for r in runs))
    colour = {c: f"C{i % 10}" for i, c in enumerate(controllers)}
    height = ROW_HEIGHT_IN * len(scenarios) + TITLE_IN
    fig = Figure(figsize=(WIDTH_IN, height))  # fixed margins: a layout engine redraws the figure several times
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.05, right=0.83, top=1.0 - TITLE_IN / height, bottom=0.5 / height, wspace=0.15,
                        hspace=0.35)
    axes = fig.subplots(len(scenarios), 2, squeeze=False, gridspec_kw={"width_ratios": (3, 2)})
    for (left, right), name in zip(axes, scenarios):
        rows = [r for r in runs if r["scenario"] == name]
        for r in rows:
            series, c = r["series"], colour[r["controller"]]
            lo, hi = np.asarray(series["P_lo_m"]), np.asarray(series["P_hi_m"])
            t = np.arange(lo.size) * series["dt_s"]
            left.fill_between(t, lo, hi, color=c, alpha=0.35, lw=0.0)
            left.plot(t, 0.5 * (lo + hi), color=c, lw=0.8)
            err = np.maximum(np.asarray(series["path_error_m"]), MIN_PATH_ERROR_M)
            right.plot(np.arange(err.size) * series["dt_s"], 1000 * err, color=c, lw=1.0, label=verdict_label(r))
        bounds = [(r["P_min_m"], r["P_max_m"]) for r in rows if r.get("P_min_m") is not None]
        if bounds:
            left.axhline(bounds[0][0], **BOUND_STYLE)
            left.axhline(bounds[0][1], **BOUND_STYLE)
        left.set_title(f"{name}: shoulder-wrist distance against [P_min, P_max]", loc="left", fontsize=10)
        left.set_ylabel("distance [m]")
        right.set_yscale("log")
        right.set_title("path error", loc="left", fontsize=10)
        right.set_ylabel("[mm]")
        right.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, frameon=False)
    for ax in axes[-1]:
        ax.set_xlabel("simulated time [s]")
    ik = payload.get("ik", "analytic")
    fig.suptitle(f"mmsim compare: {len(scenarios)} scenarios, {len(controllers)} controllers (ik {ik})",
                 y=1.0 - 0.25 / height, va="top")
    write_atomic(out, lambda f: fig.savefig(f, format=fmt, dpi=dpi))
    return out
