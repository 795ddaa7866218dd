"""`mmsim sweep --plot`: the picture exists, shows the margins and rho_A of every trial, and marks a failing
trial with its reason; bad input is exit 2 before any trial runs."""

from __future__ import annotations

import json
from pathlib import Path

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
    assert "1 trials without a margin" in text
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
    """Three short trials (3 s: the path is not finished, so every trial fails) drawn by the command."""
    out, trials = tmp_path / "sweep.png", tmp_path / "trials.json"
    status = main(["sweep", BASE_STUCK, "--trials", "3", "--workers", "1", "--duration", "3",
                   "--plot", str(out), "--out", str(trials)])
    assert status == 1
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (1500, 620)
    payload = json.loads(trials.read_text())
    fig = sweep_figure(payload)  # the picture is a function of what --out wrote
    assert sorted(fig.failing_marked) == [0, 1, 2] and "incomplete: the path was not finished" in _texts(fig)
    plot_sweep(payload, str(tmp_path / "again.png"))
    assert (tmp_path / "again.png").stat().st_size > 10_000


def test_bad_plot_output_exits_2_before_the_trials(tmp_path, capsys, monkeypatch):
    import mmsim.sweep

    monkeypatch.setattr(mmsim.sweep, "run_trials", lambda *a, **k: pytest.fail("the trials ran"))
    assert main(["sweep", BASE_STUCK, "--trials", "2", "--plot", str(tmp_path / "no" / "s.png")]) == 2
    err = capsys.readouterr().err
    assert "--plot" in err and "does not exist" in err and err.count("\n") == 1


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
