"""`mmsim sweep --plot`: the picture exists in the format its extension names, shows the margins and rho_A of
every trial and the outcome against each drawn parameter, marks a failing trial with its reason, and stays
readable when the trials cluster; bad input is exit 2 before any trial runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mmsim.cli import main

pytest.importorskip("matplotlib")

from mmsim.output.sweep_plot import plot_sweep, ranges_caption, short_reason, sweep_figure  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BASE_STUCK = str(ROOT / "scenarios" / "base_stuck.toml")


def _row(index, status="ok", margin=0.09, rho=0.11, reason="", at=None):
    return {"index": index, "seed": index, "verdict": {"status": status, "reason": reason, "at_s": at},
            "violations": 5 if status == "violated" else 0, "min_margin_m": margin, "max_rho_A_m": rho,
            "completed": status == "ok", "progress_fraction": 1.0, "max_rho_B_m": 0.1, "max_path_error_m": 0.01}


def _payload(rows):
    return {"scenario": "base_stuck", "controller": "guarded", "ik": "analytic", "seed": 0, "n_trials": len(rows),
            "duration_s": 70.0, "windows": ["disturbances[0] base_hold"],
            "sweep": {"base_offset_xy_m": 0.1, "base_offset_yaw_deg": 10.0, "disturbance_shift_s": 6.0,
                      "disturbance_duration_scale": [0.25, 2.0], "disturbance_magnitude_scale": [1.0, 1.0]},
            "aggregate": {"violating_trials": sum(r["violations"] > 0 for r in rows),
                          "completed_trials": sum(r["completed"] for r in rows)},
            "trials": rows}


def _texts(fig) -> str:
    return "\n".join(t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text")))


def test_failing_trials_are_marked_with_their_reason():
    rows = [_row(i, margin=0.08 + 0.001 * i, rho=0.1 + 0.01 * i) for i in range(20)]
    rows[7] = _row(7, "violated", margin=-0.012, rho=0.6,
                   reason="the wrist left the workspace at t = 11.005 s: distance 0.8401 m; 427 steps", at=11.005)
    rows[12] = _row(12, "fault", margin=None, rho=None, reason="ScenarioError: the start is infeasible")
    fig = sweep_figure(_payload(rows))
    text = _texts(fig)
    assert fig.failing_marked == [7, 12]  # worst first: a violation, then a fault
    assert "#7 violated: the wrist left the workspace at t = 11.005 s" in text  # the reason, its first clause
    assert "#12 fault: ScenarioError: the start is infeasible" in text
    assert "(1 trial without one: not run)" in text
    assert "workspace bound" in text  # the margin axis reaches the bound when a trial crossed it
    hist, rho_hist, scatter = fig.axes[:3]
    # every trial with a margin is counted once in the histogram (ok and failing stacked)
    assert sum(p.get_height() for p in hist.patches) == 19
    failing_points = [c for c in scatter.collections if c.get_label() == "failing"][0]
    assert failing_points.get_offsets().tolist() == [[-12.0, 0.6]]


def test_caption_names_the_ranges():
    caption = ranges_caption(_payload([_row(0)]))
    for words in ("±100 mm in x and y", "±10.0° in heading", "shifted ±6 s", "×[0.25, 2]", "base_hold", "seed 0"):
        assert words in caption
    assert "magnitudes" not in caption  # [1, 1]: not drawn


def test_short_reason_keeps_the_first_clause():
    row = _row(3, "incomplete", reason="the path was not finished by the end of the run (t = 3.0 s, 8 % of the path)")
    assert short_reason(row) == "#3 incomplete: the path was not finished by the end of the run (t = 3.0 s, 8 % of the path)"


def test_sweep_plot_of_a_failing_sweep_from_the_command(tmp_path, capsys):
    """Three short trials of base_stuck over k_A (3 s: the path is not finished, so every trial fails) drawn by
    the command, as the PDF its extension names."""
    scenario = tmp_path / "stuck_k_A.toml"
    text = Path(BASE_STUCK).read_text()
    scenario.write_text(text[:text.index("[sweep]")] + "[sweep.gains]\nk_A = [3.0, 5.0]\n")
    out, trials = tmp_path / "sweep.pdf", tmp_path / "trials.json"
    status = main(["sweep", str(scenario), "--trials", "3", "--workers", "1", "--duration", "3",
                   "--plot", str(out), "--out", str(trials)])
    assert status == 1
    assert out.read_bytes().startswith(b"%PDF-") and out.stat().st_size > 10_000
    payload = json.loads(trials.read_text())
    fig = sweep_figure(payload)  # the picture is a function of what --out wrote
    assert sorted(fig.failing_marked) == [0, 1, 2] and "incomplete: the path was not finished" in _texts(fig)
    assert [ax.get_xlabel() for ax in fig.axes[3:]] == ["", "", "k_A [1/s]"]  # the outcome against k_A


def test_bad_plot_output_exits_2_before_the_trials(tmp_path, capsys, monkeypatch):
    import mmsim.sweep

    monkeypatch.setattr(mmsim.sweep, "run_trials", lambda *a, **k: pytest.fail("the trials ran"))
    assert main(["sweep", BASE_STUCK, "--trials", "2", "--plot", str(tmp_path / "no" / "s.png")]) == 2
    err = capsys.readouterr().err
    assert "--plot" in err and "does not exist" in err and err.count("\n") == 1
    for name in ("s.jpg", "s", "s.png.gz"):  # a format the extension does not name
        assert main(["sweep", BASE_STUCK, "--trials", "2", "--plot", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert f"--plot {tmp_path / name}: the extension names the format: .png, .pdf or .svg" in err
        assert err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_missing_matplotlib_exits_2_before_the_trials(tmp_path, capsys, monkeypatch):
    import mmsim.output.sweep_plot as sp
    import mmsim.sweep
    from mmsim.errors import MmsimError

    def no_matplotlib():
        raise MmsimError("the sweep plot needs matplotlib: pip install 'mmsim-xr4000[plot]'")

    monkeypatch.setattr(sp, "_matplotlib", no_matplotlib)
    monkeypatch.setattr(mmsim.sweep, "run_trials", lambda *a, **k: pytest.fail("the trials ran"))
    assert main(["sweep", BASE_STUCK, "--trials", "2", "--plot", str(tmp_path / "s.png")]) == 2
    err = capsys.readouterr().err
    assert f"--plot {tmp_path / 's.png'}: the sweep plot needs matplotlib" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


# --- the outcome against each drawn parameter; a sweep whose trials cluster --------------------------


def _clustered_payload():
    """40 trials that agree to a fraction of a millimetre (a guarded sweep's worst cases), 6 failing of three
    kinds, 2 not run, drawn over k_A, R_center and a path scale that barely varies."""
    rng = np.random.default_rng(3)
    rows = []
    for i in range(40):
        row = _row(i, margin=0.0712 + 0.0004 * rng.random(), rho=0.5900 + 0.0001 * rng.random())
        row.update(parameters={"k_A": 2.0 + 4.0 * rng.random(), "R_center": 0.50 + 0.06 * rng.random(),
                               "path_scale": 1.0 + 4e-5 * rng.random()},
                   completed_at_s=40.0 + 2.0 * rng.random(), sim_time_s=41.0, max_path_error_m=0.01 * rng.random())
        rows.append(row)
    for i, status, reason in ((31, "violated", "the wrist left the workspace at t = 12.1 s: distance 0.4190 m"),
                              (4, "incomplete", "the path was not finished by the end of the run (t = 70.0 s)"),
                              (17, "incomplete", "the path was not finished by the end of the run (t = 70.0 s)"),
                              (9, "fault", "simulation fault at t = 3.000 s: NaN in the command"),
                              (22, "incomplete", "the wrist made no progress for 10.0 s"),
                              (35, "incomplete", "the wrist made no progress for 10.0 s")):
        rows[i]["verdict"] = {"status": status, "reason": reason, "at_s": 1.0}
        rows[i].update(completed=False, completed_at_s=None, sim_time_s=70.0)
    rows[31].update(min_margin_m=-0.0008, violations=12)
    for i in (12, 27):
        rows[i].update(verdict={"status": "infeasible", "at_s": None,
                                "reason": "gains.k_A: k_A * rates.ctrl_dt must be < 1 (the loader refuses these "
                                          "drawn values; the trial was not run)"},
                       min_margin_m=None, max_rho_A_m=None, max_path_error_m=None, completed=False,
                       completed_at_s=None, sim_time_s=0.0)
    payload = _payload(rows)
    payload["sweep"]["parameters"] = {"k_A": [2.0, 6.0], "R_center": [0.5, 0.56], "path_scale": [1.0, 1.00004]}
    payload["aggregate"]["infeasible_trials"] = 2
    return payload


@pytest.fixture(scope="module")
def clustered():
    """The clustered sweep's figure, laid out (sweep_figure draws it once to place the ticks)."""
    payload = _clustered_payload()
    fig = sweep_figure(payload)
    fig.draw_without_rendering()
    return payload, fig


def _boxes(artists):
    renderer = None
    for a in artists:
        renderer = renderer or a.figure.canvas.get_renderer()
        yield a.get_window_extent(renderer)


def test_tick_labels_never_run_together(clustered):
    """The labels of every axis, clustered values included (0.5900 to 0.5901 m, a scale of 1 + 4e-5)."""
    _, fig = clustered
    crowded = []
    for k, ax in enumerate(fig.axes):
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            labels = [t for t in axis.get_majorticklabels() if t.get_visible() and t.get_text()]
            boxes = list(_boxes(labels))
            if any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:]):
                crowded.append((k, name, [t.get_text() for t in labels]))
    assert not crowded


def test_adjacent_bins_are_separate_bars(clustered):
    """Each bar is narrower than its bin, so neighbouring bins never merge into one wide bar."""
    _, fig = clustered
    for ax in fig.axes[:2]:
        bars = sorted((p for p in ax.patches if p.get_height() > 0), key=lambda p: (p.get_x(), p.get_y()))
        lefts = sorted({round(p.get_x(), 12) for p in bars})
        assert len(lefts) >= 2  # the trials fill more than one bin
        width = max(p.get_width() for p in bars)
        gaps = [b - a - width for a, b in zip(lefts, lefts[1:])]
        assert min(gaps) > 0.1 * width, ax.get_title()


def test_the_failing_trials_read_worst_first_down_the_columns(clustered):
    payload, fig = clustered
    columns = sorted((t for t in fig.texts if t.get_text().startswith("#")), key=lambda t: t.get_position()[0])
    assert len(columns) == 2
    listed = [int(line.split()[0][1:]) for t in columns for line in t.get_text().splitlines()
              if line.startswith("#")]
    # worst first: the violation, the fault, the four incomplete by margin, the two not run (infeasible)
    margins = {r["index"]: r["min_margin_m"] for r in payload["trials"]}
    incomplete = sorted((4, 17, 22, 35), key=lambda i: (margins[i], i))
    assert listed == [31, 9, *incomplete, 12, 27]
    (left, right) = (t.get_text().splitlines() for t in columns)
    assert len(left) - len(right) in (0, 1)  # the left column is the longer one
    assert all(t.get_position()[1] == columns[0].get_position()[1] for t in columns)  # both start on one line


def test_every_legend_entry_is_on_its_axes(clustered):
    """A legend names only what is drawn inside its axes: no line off the axis, no empty group. Also on a sweep
    without a failing trial whose margins come near the bound (12 to 100 mm: the bound is drawn at 0)."""
    spread = [_row(i, margin=0.012 + 0.088 * i / 19, rho=0.1 + 0.01 * i) for i in range(20)]
    for fig in (clustered[1], sweep_figure(_payload(spread))):
        _legends_on_their_axes(fig)


def _legends_on_their_axes(fig):
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        x0, x1 = sorted(ax.get_xlim())
        for line in ax.get_lines():
            if line.get_label() in [t.get_text() for t in legend.get_texts()]:
                assert all(x0 <= x <= x1 for x in line.get_xdata()), (ax.get_title(), line.get_label())
        drawn = {c.get_label() for c in ax.collections if len(c.get_offsets())}
        drawn |= {c[0].get_label() for c in ax.containers if any(p.get_height() > 0 for p in c)}  # a group's bars
        drawn |= {ln.get_label() for ln in ax.get_lines()}
        assert {t.get_text() for t in legend.get_texts()} <= drawn, ax.get_title()


def test_the_text_band_is_as_tall_as_its_lines(clustered):
    """No blank band: the reasons start under the lowest panel, and the caption under the reasons."""
    _, fig = clustered
    dpi = fig.dpi
    header = next(t for t in fig.texts if t.get_text().startswith("failing trials"))
    columns = [t for t in fig.texts if t.get_text().startswith("#")]
    caption = next(t for t in fig.texts if "trials of base_stuck" in t.get_text())
    renderer = fig.canvas.get_renderer()
    panels_bottom = min(ax.get_tightbbox(renderer).y0 for ax in fig.axes)
    reasons_bottom = min(b.y0 for b in _boxes(columns))
    top, bottom = header.get_window_extent(renderer), caption.get_window_extent(renderer)
    assert 0.0 <= panels_bottom - top.y1 < 0.3 * dpi
    assert 0.0 <= reasons_bottom - bottom.y1 < 0.2 * dpi
    assert 0.0 <= bottom.y0 < 0.2 * dpi  # and the caption ends the figure


def test_outcome_against_each_drawn_parameter(clustered):
    """A column of three panels per parameter that varies (k_A, R_center, path_scale); each point is a trial's
    drawn value against its outcome, failing trials apart, the not run ones on the floor of the margin row."""
    from mmsim.output.sweep_sensitivity import swept_columns

    payload, fig = clustered
    rows = payload["trials"]
    assert [c.label for c in swept_columns(payload)] == ["k_A [1/s]", "R_center [m]", "path scale ×"]
    panels = fig.axes[3:]
    assert len(panels) == 3 * 3
    ran_ok = [r for r in rows if r["verdict"]["status"] == "ok"]
    failed = [r for r in rows if r["verdict"]["status"] not in ("ok", "infeasible")]
    for j, name in enumerate(("k_A", "R_center", "path_scale")):
        margin_ax, error_ax, time_ax = panels[j], panels[3 + j], panels[6 + j]
        assert time_ax.get_xlabel().startswith(name.split("_")[0])

        def points(ax, label):
            found = [c.get_offsets() for c in ax.collections if c.get_label() == label]
            return sorted(map(tuple, np.asarray(found[0]).tolist())) if found else []

        def same(found, expected):
            return np.asarray(found).shape == np.asarray(expected).shape and np.allclose(found, expected)

        def margins(rs):
            return sorted((r["parameters"][name], 1000 * r["min_margin_m"]) for r in rs)

        assert same(points(margin_ax, "held"), margins(ran_ok)) and same(points(margin_ax, "failed"), margins(failed))
        assert same(points(error_ax, "held"),
                    sorted((r["parameters"][name], 1000 * r["max_path_error_m"]) for r in ran_ok))
        assert same(points(time_ax, "held"), sorted((r["parameters"][name], r["completed_at_s"]) for r in ran_ok))
        assert same(points(time_ax, "not completed (at its end)"),
                    sorted((r["parameters"][name], r["sim_time_s"]) for r in failed))
        floor = points(margin_ax, "not run (infeasible)")
        assert same([x for x, _ in floor], sorted(rows[i]["parameters"][name] for i in (12, 27)))
        assert margin_ax.get_lines()[0].get_ydata()[0] == 0.0  # the bound: one trial went below it
    caption = next(t for t in fig.texts if "trials of base_stuck" in t.get_text()).get_text().replace("\n", " ")
    assert "k_A in [2, 6] 1/s" in caption and "path scale (about its start) in [1, 1.00004]" in caption
    assert "2 not run: infeasible" in fig._suptitle.get_text()
    assert math.isclose(fig.get_size_inches()[0], 15.0)


def test_crowded_tick_labels_are_thinned_until_none_overlap():
    """An axis 1.5 in wide with sixteen long labels (the default locator on a cluster) gets fewer ticks."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FixedLocator, MaxNLocator

    from mmsim.output.sweep_plot import _untangle_ticks

    fig = Figure(figsize=(2.5, 2.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot([0.590025, 0.590100], [0.0, 1.0])
    ax.xaxis.set_major_locator(FixedLocator(np.linspace(0.590025, 0.590100, 16)))
    ax.xaxis.get_major_formatter().set_useOffset(False)
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()

    def overlapping():
        boxes = [t.get_window_extent(renderer) for t in ax.xaxis.get_majorticklabels() if t.get_text()]
        return sum(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])

    assert overlapping()  # the case: labels run together
    _untangle_ticks(fig, [ax], MaxNLocator)
    assert not overlapping() and len([t for t in ax.xaxis.get_majorticklabels() if t.get_text()]) >= 2


def test_a_tool_task_sweep_adds_the_orientation_error_row():
    """A sweep of a tool task's rows (k_O drawn): a fourth row of panels, the largest orientation error [deg]
    against each drawn value, the drawn parameter's label on that bottom row; without a tool task, three."""
    rng = np.random.default_rng(0)
    rows = []
    for i in range(12):
        row = _row(i, margin=0.1 + 0.01 * rng.random())
        row.update(parameters={"k_O": 1.0 + i, "k_A": 2.0 + 0.3 * i}, completed_at_s=15.0 + rng.random(),
                   max_orientation_error_deg=0.5 / (1.0 + i))
        rows.append(row)
    fig = sweep_figure(_payload(rows))
    panels = fig.axes[3:]
    assert len(panels) == 4 * 2
    k_O_error = panels[7]  # row 4 (orientation), column 2 (k_O after k_A: SWEPT's order)
    assert k_O_error.get_ylabel() == "" and panels[6].get_ylabel() == "max orientation error [°]"
    assert k_O_error.get_xlabel() == "k_O [1/s]" and panels[2].get_xlabel() == ""
    held = next(c for c in k_O_error.collections if c.get_label() == "held").get_offsets()
    assert np.allclose(sorted(map(tuple, np.asarray(held))), [(1.0 + i, 0.5 / (1.0 + i)) for i in range(12)])
    for row in rows:
        row["max_orientation_error_deg"] = None
    assert len(sweep_figure(_payload(rows)).axes[3:]) == 3 * 2


def test_every_drawn_value_is_on_its_axis_and_a_sweep_that_ran_nothing_says_n_a():
    """The not run draws (their ticks in the axes' coordinates, which autoscaling leaves out) lie inside their
    column's x span, beyond the draws that ran (before, off the axis: the region the study is about); with no
    trial run the title says n/a, not nan, and each column spans its draws; no axis shows an offset."""
    rows = []
    for i in range(6):
        status = "infeasible" if i in (2, 3, 5) else "ok"
        row = _row(i, status, margin=None if status != "ok" else 0.1 + 0.001 * i,
                   rho=None if status != "ok" else 0.41055851 + 1e-9 * i)
        row.update(parameters={"k_O": (115.7, 111.9, 131.1)[(2, 3, 5).index(i)] if status != "ok" else 63.0 + i},
                   completed_at_s=1.0 if status == "ok" else None, max_orientation_error_deg=0.1 if status == "ok" else None,
                   max_path_error_m=0.41055851 + 1e-11 * i if status == "ok" else None)
        rows.append(row)
    payload = _payload(rows)
    payload["aggregate"]["infeasible_trials"] = 3
    fig = sweep_figure(payload)
    k_O_axes = [ax for ax in fig.axes[3:] if ax.get_xlabel() == "k_O [1/s]"]
    lo, hi = k_O_axes[0].get_xlim()
    assert lo < 63.0 and hi > 131.1
    fig.draw_without_rendering()
    for ax in fig.axes:
        assert not ax.xaxis.get_offset_text().get_text() and not ax.yaxis.get_offset_text().get_text()
    for row in rows:
        row.update(verdict={"status": "infeasible", "reason": "tool.k_O: too fast", "at_s": None},
                   min_margin_m=None, max_rho_A_m=None, completed=False, completed_at_s=None,
                   max_orientation_error_deg=None, max_path_error_m=None)
        row["parameters"]["k_O"] = 120.0 + row["index"]
    payload["aggregate"].update(infeasible_trials=6, completed_trials=0)
    fig = sweep_figure(payload)
    title = fig._suptitle.get_text()
    assert "nan" not in title and "min margin n/a, worst ρ_A n/a" in title
    lo, hi = next(ax for ax in fig.axes[3:] if ax.get_xlabel() == "k_O [1/s]").get_xlim()
    assert lo < 120.0 and hi > 125.0
