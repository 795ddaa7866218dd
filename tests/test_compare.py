"""`mmsim compare`: its rows are the runs' own measurements, in the order asked, from worker processes;
the tables and the picture show them; the exit status is the worst verdict's; bad input is exit 2 before
anything runs; and README's controller table is the command's output (format, and a cheap subset of its
numbers: regenerating all of it takes minutes, `python benchmarks/compare_controllers.py`)."""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import operator
import re
import shlex
import sys
from pathlib import Path

import pytest

from mmsim.cli import main
from mmsim.compare import SERIES_DT_S, compare, controller_labels, run_cell, verdict_of
from mmsim.parallel import run_parallel
from mmsim.output.compare_table import (CSV_COLUMNS, ORIENTATION_TITLE, markdown, orientation_cell, path_error_cell,
                                        workspace_cell)
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.sim.runner import Runner

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from compare_controllers import section  # noqa: E402

# A 0.3 m line: done in about 3 s under every controller that holds.
SHORT = 'duration = 8.0\n[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [0.85, -0.15, 0.95]\n'
EIGHT_S = 3.5  # figure_eight under printed leaves the workspace at 3.0 s
CONTROLLERS = ["guarded", "printed"]


@pytest.fixture(scope="module")
def short_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("compare") / "short.toml"
    path.write_text(SHORT)
    return path


@pytest.fixture(scope="module")
def scenarios(short_path):
    # the longer one (8 s) second: compare runs it first, and must put its rows back in this order
    return [with_overrides(load_scenario("figure_eight"), duration=EIGHT_S), load_scenario(short_path)]


@pytest.fixture(scope="module")
def compared(scenarios):
    calls = []
    rows = compare(scenarios, CONTROLLERS, workers=2, progress=lambda done, total: calls.append((done, total)))
    return rows, calls


def test_run_parallel_gives_the_results_in_the_tasks_order():
    """The first task takes the longest, so the others finish before it in the second worker."""
    tasks = [(range(2_000_000), 0), (range(10), 1), (range(10), 2)]
    expected = [n * (n - 1) // 2 + k for n, k in ((2_000_000, 0), (10, 1), (10, 2))]
    assert run_parallel(functools.reduce, operator.add, tasks, workers=2) == expected
    assert run_parallel(functools.reduce, operator.add, tasks[1:], workers=1) == expected[1:]


def test_the_rows_are_the_runs_own_measurements_in_the_order_asked(scenarios, compared):
    """From two worker processes (mmsim.parallel, the longest runs first), back in the order asked, each row
    what the same run gives in this process."""
    rows, calls = compared
    assert calls == [(k, 4) for k in range(1, 5)]
    assert [(r["scenario"], r["controller"]) for r in rows] == [(sc.name, c) for sc in scenarios for c in CONTROLLERS]
    for row in rows:
        sc = scenarios[[s.name for s in scenarios].index(row["scenario"])]
        result = Runner(sc, controller=row["controller"]).run()  # the same run, here, in this process
        s = result.summary()
        assert row["verdict"] == s["verdict"]
        assert (row["violations"], row["min_margin_m"], row["completed_at_s"], row["sim_time_s"]) == \
            (result.violations, result.min_margin, s["progress"]["completed_at_s"], s["sim_time_s"])
        assert (row["max_path_error_m"], row["rms_path_error_m"]) == \
            (s["tracking"]["max_path_error_m"], s["tracking"]["rms_path_error_m"])
        assert row["worst_excursion_m"] == (-result.min_margin if result.violations else None)
        series = row["series"]  # 0.1 s bins of the physics steps: their extremes are the run's
        assert len(series["P_lo_m"]) == len(series["P_hi_m"]) == math.ceil(result.P_step.size * sc.rates.sim_dt
                                                                            / SERIES_DT_S - 1e-9)
        assert min(series["P_lo_m"]) == pytest.approx(float(result.P_step.min()), abs=1e-5)
        assert max(series["P_hi_m"]) == pytest.approx(float(result.P_step.max()), abs=1e-5)
        assert max(series["path_error_m"]) == pytest.approx(float(result.path_error.max()), abs=1e-5)
    by = {(r["scenario"], r["controller"]): r["verdict"]["status"] for r in rows}
    assert by["short", "guarded"] == "ok"
    assert by["figure_eight", "printed"] == "violated"
    assert verdict_of(rows).status == "violated"
    json.dumps(rows, allow_nan=False)


def _row(status: str, **kw) -> dict:
    base = {"scenario": "s", "controller": "c", "verdict": {"status": status, "reason": "why", "at_s": 1.0},
            "violations": 0, "min_margin_m": 0.0991, "worst_excursion_m": None, "completed_at_s": None,
            "progress_fraction": 0.57, "max_path_error_m": 0.0182, "rms_path_error_m": 0.00614}
    return {**base, **kw}


def test_a_cell_gives_the_verdict_and_its_numbers():
    assert workspace_cell(_row("ok", completed_at_s=42.06)) == "ok: margin 99 mm, done at 42.1 s"
    assert workspace_cell(_row("violated", violations=6548, min_margin_m=-0.037, worst_excursion_m=0.037)) == \
        "**violated**: 6548 steps, 37 mm out"
    assert workspace_cell(_row("incomplete", min_margin_m=0.012)) == "**incomplete**: margin 12 mm, 57 %"
    assert workspace_cell(_row("fault", min_margin_m=None, progress_fraction=0.0)) == "**fault**: margin n/a, 0 %"
    assert path_error_cell(_row("ok")) == "max 18.2 / RMS 6.1 mm"
    rows = [_row("ok", scenario=s, controller=c, completed_at_s=1.0) for s in ("b", "a") for c in ("y", "x")]
    lines = markdown(rows).splitlines()
    assert lines[2:4] == ["| scenario | y | x |", "|---|---|---|"] and lines[4].startswith("| b | ok: ")
    assert ORIENTATION_TITLE not in markdown(rows)  # no tool task: no orientation table


def test_a_bar_in_a_name_ends_no_cell():
    """A scenario's or a controller's name with `|` is escaped (it split the row: a column's verdict moved)."""
    import re

    rows = [_row("ok", scenario="bench | left", controller=c, completed_at_s=1.0) for c in ("ct|l.py:Base", "x")]
    for line in markdown(rows).splitlines():
        if line.startswith("|"):
            assert len(re.findall(r"(?<!\\)\|", line)) == 4, line  # three cells: scenario and two controllers
    assert "| bench \\| left | ok: " in markdown(rows)


def test_a_tool_task_adds_the_orientation_table_of_its_scenarios_only():
    rows = [_row("ok", scenario=s, controller=c, completed_at_s=1.0, tool_task=s == "wipe",
                 max_orientation_error_deg=0.0574 if s == "wipe" else None,
                 rms_orientation_error_deg=0.025 if s == "wipe" else None) for s in ("line", "wipe") for c in ("y", "x")]
    assert orientation_cell(rows[2]) == "max 0.06 / RMS 0.03 deg" and orientation_cell(rows[0]) == "n/a"
    text = markdown(rows)
    table = text.split(f"**{ORIENTATION_TITLE}**")[1].strip().splitlines()
    assert table == ["| scenario | y | x |", "|---|---|---|", "| wipe | max 0.06 / RMS 0.03 deg | max 0.06 / RMS 0.03 deg |"]


def test_a_tool_scenarios_row_holds_its_runs_orientation_and_tool_point_errors():
    sc = with_overrides(load_scenario("wall_seam"), duration=2.0)
    row = run_cell((sc,), 0, "guarded", "guarded", "analytic", None)
    tr = Runner(sc, controller="guarded").run().summary()["tracking"]
    assert row["tool_task"] is True
    assert (row["max_orientation_error_deg"], row["rms_orientation_error_deg"], row["max_tool_path_error_m"]) == \
        (tr["max_orientation_error_deg"], tr["rms_orientation_error_deg"], tr["max_tool_path_error_m"])
    assert row["max_orientation_error_deg"] > 0.0
    plain = run_cell((with_overrides(load_scenario("line"), duration=0.5),), 0, "guarded", "guarded", "analytic", None)
    assert plain["tool_task"] is False and plain["max_orientation_error_deg"] is None


def test_labels_are_the_names_or_the_class():
    assert controller_labels(["guarded", "my.mod:Mine", "a:Same", "b:Same"]) == ["guarded", "Mine", "a:Same", "b:Same"]


def test_the_command_writes_each_format_and_exits_with_the_worst_verdict(tmp_path, short_path, capsys):
    csv_out = tmp_path / "t.csv"
    assert main(["compare", str(short_path), "--controllers", "guarded,paper", "--duration", str(EIGHT_S),
                 "--workers", "1", "--out", str(csv_out)]) == 0
    lines = list(csv.reader(io.StringIO(csv_out.read_text())))
    assert lines[0] == list(CSV_COLUMNS) and [ln[:2] for ln in lines[1:]] == [["short", "guarded"], ["short", "paper"]]
    assert [ln[CSV_COLUMNS.index("status")] for ln in lines[1:]] == ["ok", "ok"]
    capsys.readouterr()

    json_out, md_out, png = tmp_path / "t.json", tmp_path / "t.md", tmp_path / "p.png"
    assert main(["compare", str(short_path), "figure_eight", "--controllers", "printed,guarded", "--duration",
                 str(EIGHT_S), "--workers", "1", "--plot", str(png), "--out", str(json_out)]) == 1
    out, err = capsys.readouterr()
    # printed violates on figure_eight; guarded there is cut short by the duration
    assert err.strip().splitlines()[-1].startswith("mmsim: 2 of 4 runs failed; worst: figure_eight under printed: "
                                                   "violated: ")
    payload = json.loads(json_out.read_text())
    assert payload["exit_status"] == 1 and payload["scenarios"] == ["short", "figure_eight"]
    assert [r["verdict"]["status"] for r in payload["runs"]] == ["ok", "ok", "violated", "incomplete"]
    assert markdown(payload["runs"]) in out  # what it prints is the Markdown table of its rows
    from PIL import Image

    with Image.open(png) as im:  # one row per scenario: 2 rows of 2.4 in and the title's 0.8 in, at 100 dpi
        assert im.format == "PNG" and im.size == (1500, 560)
    assert main(["compare", str(short_path), "--controllers", "guarded", "--duration", str(EIGHT_S), "--workers",
                 "1", "--out", str(md_out)]) == 0
    out = capsys.readouterr().out
    assert md_out.read_text() in out and md_out.read_text().startswith("**Workspace and completion**")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]  # written whole


BAD = {
    "table format": (["--out", "{tmp}/t.txt"], "--out {tmp}/t.txt: unknown table format '.txt'"),
    "plot format": (["--plot", "{tmp}/p.gif"], "--plot {tmp}/p.gif: the extension names the format"),
    "out folder": (["--out", "{tmp}/no/t.md"], "folder {tmp}/no does not exist"),
    "controller": (["--controllers", "guarded,magic"], "unknown controller 'magic'"),
    "twice": (["--controllers", "guarded,paper,guarded"], "--controllers: guarded is named twice"),
    "twice by two names": (["--controllers", "guarded,mmsim.control.guarded:GuardedController"],
                           "--controllers: mmsim.control.guarded:GuardedController is named twice (as guarded)"),
    "empty name": (["--controllers", "guarded,,paper"], "an empty name"),
    "scenario": (["no_such_scenario"], "no_such_scenario: no scenario of that name"),
    "infeasible": (["{tmp}/far.toml"], "far.toml: path"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_exit_2_with_one_line_before_anything_runs(tmp_path, monkeypatch, capsys, case):
    import mmsim.compare

    monkeypatch.setattr(mmsim.compare, "run_parallel", lambda *a, **k: pytest.fail("the runs started"))
    (tmp_path / "far.toml").write_text('[path]\ntype="line"\nstart=[0.55,-0.15,2.5]\nend=[3,0,2.5]\n')
    args, message = BAD[case]
    argv = ["compare", "line", *[a.format(tmp=tmp_path) for a in args]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message.format(tmp=tmp_path) in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["far.toml"]


def test_without_matplotlib_the_plot_is_exit_2_before_anything_runs(tmp_path, monkeypatch, capsys):
    import mmsim.compare

    monkeypatch.setattr(mmsim.compare, "run_parallel", lambda *a, **k: pytest.fail("the runs started"))
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)  # makes the import fail
    assert main(["compare", "line", "--plot", str(tmp_path / "p.png")]) == 2
    assert "pip install 'mmsim-xr4000[plot]'" in capsys.readouterr().err


# --- README's table -------------------------------------------------------------------------------

README_CELLS = (("push", "guarded"), ("sharp_turn", "paper"), ("wall_seam", "guarded"))  # cheap ones (0.5-2 s)


@pytest.fixture(scope="module")
def readme_table():
    text = (ROOT / "README.md").read_text()
    command, start, end = section(text)
    assert f"`{command} --out TABLE.md`" in " ".join(text.split())  # the prose names the marker's command
    args = shlex.split(command)
    controllers = args[args.index("--controllers") + 1].split(",")
    return controllers, text[start:end]


def _grid(block: str) -> dict[tuple[str, str], str]:
    lines = [ln for ln in block.splitlines() if ln.startswith("| ") and not ln.startswith("| scenario")]
    header = [ln for ln in block.splitlines() if ln.startswith("| scenario")][0]
    columns = [c.strip() for c in header.strip("|").split("|")][1:]
    cells = {}
    for ln in lines:
        name, *values = [c.strip() for c in ln.strip("|").split("|")]
        cells.update({(name, c): v for c, v in zip(columns, values, strict=True)})
    return cells


def _parts(block: str) -> tuple[str, str, str]:
    """README's table: the workspace, path error and orientation parts."""
    workspace, rest = block.split("**Path error")
    path_error, orientation = rest.split(f"**{ORIENTATION_TITLE}**")
    return workspace, path_error, orientation


def test_readme_table_has_the_commands_format_for_every_shipped_scenario(readme_table):
    controllers, block = readme_table
    workspace, path_error, orientation = _parts(block)
    labels = controller_labels(controllers)
    shipped = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))
    with_tool = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml") if load_scenario(p).tool is not None)
    assert with_tool
    for part, names, pattern in (
            (workspace, shipped, r"ok: margin -?\d+ mm, done at \d+\.\d s|\*\*violated\*\*: \d+ steps, \d+ mm out"
                                 r"|\*\*[a-z]+\*\*: margin (-?\d+ mm|n/a), \d+ %"),
            (path_error, shipped, r"max \d+\.\d / RMS \d+\.\d mm|n/a"),
            (orientation, with_tool, r"max \d+\.\d\d / RMS \d+\.\d\d deg|n/a")):
        cells = _grid(part)
        assert sorted({s for s, _ in cells}) == names
        assert sorted({c for _, c in cells}) == sorted(labels) and len(cells) == len(names) * len(labels)
        bad = {k: v for k, v in cells.items() if not re.fullmatch(pattern, v)}
        assert not bad, bad
    assert block.startswith("**Workspace and completion**")


@pytest.mark.parametrize("scenario, controller", README_CELLS)
def test_readme_table_has_what_a_run_measures(readme_table, scenario, controller):
    controllers, block = readme_table
    workspace, path_error, orientation = (_grid(part) for part in _parts(block))
    sc = load_scenario(ROOT / "scenarios" / f"{scenario}.toml")
    row = run_cell((sc,), 0, controller, controller, "analytic", None)
    assert workspace[scenario, controller] == workspace_cell(row)
    assert path_error[scenario, controller] == path_error_cell(row)
    if sc.tool is not None:
        assert orientation[scenario, controller] == orientation_cell(row)
