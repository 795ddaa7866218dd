"""JUnit reports (mmsim/output/junit.py): `mmsim check --junit` and `mmsim sweep --junit` write what CI systems
read, valid against the junit-10 schema (tests/data/junit-10.xsd), a case a scenario or a trial with its
reason and the run's numbers; `mmsim check` honours each scenario's [check] table and ends with one line
saying how many held and which did not.
"""

from __future__ import annotations

import io
import json
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

import pytest
import xmlschema

from mmsim.cli import main
from mmsim.cli.check_command import closing_line
from mmsim.output.junit import Case, Suite, report_xml
from mmsim.scenario.loader import load_scenario
from mmsim.sim.runner import Runner

SCHEMA = xmlschema.XMLSchema(Path(__file__).resolve().parent / "data" / "junit-10.xsd")
LINE = '[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [0.75, -0.15, 0.95]\n'  # done in 1.4 s
CONTROLLERS = '''
from mmsim.control import Controller
from mmsim.control.api import Command, Tick


class Fold(Controller):
    """Opens the elbow (j3) at 1 rad/s: the wrist leaves the workspace through P_max at 0.86 s."""

    def reset(self, observation):
        pass

    def step(self, observation):
        return Tick(Command(0.0, 0.0, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)), ())


class CtrlC(Fold):
    """Ctrl-C at t = 0.1 s, as a user's keyboard would."""

    def step(self, observation):
        if observation.t >= 0.1:
            raise KeyboardInterrupt
        return super().step(observation)


RUNS = []


class CtrlCInTheSecondRun(Fold):
    """Folds the arm in its first run; Ctrl-C at t = 0.1 s in the second (the runs of one process)."""

    def reset(self, observation):
        RUNS.append(observation.t)

    def step(self, observation):
        if len(RUNS) >= 2 and observation.t >= 0.1:
            raise KeyboardInterrupt
        return super().step(observation)
'''


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.fixture
def files(tmp_path):
    """ok.toml (holds), fold.toml (its [check] table names a controller that violates the workspace),
    strict.toml (ok's run, with a path-error bound it cannot meet), and the controllers' module."""
    (tmp_path / "ctrl.py").write_text(CONTROLLERS)
    return SimpleNamespace(
        folder=tmp_path, ok=write(tmp_path, "ok", "duration = 5.0\n" + LINE),
        fold=write(tmp_path, "fold", "duration = 1.5\n" + LINE + '[check]\ncontroller = "ctrl.py:Fold"\n'),
        strict=write(tmp_path, "strict", "duration = 5.0\n" + LINE + "[check]\nmax_path_error_m = 0.001\n"))


def cases(report: Path) -> dict[str, ET.Element]:
    return {tc.get("name"): tc for tc in ET.parse(report).getroot().iter("testcase")}


def properties(report: Path, suite: str) -> dict[str, str]:
    node = next(s for s in ET.parse(report).getroot().iter("testsuite") if s.get("name") == suite)
    return {p.get("name"): p.get("value") for p in node.iter("property")}


def test_check_reports_a_case_a_scenario_with_its_reason_and_numbers(files, capsys):
    report = files.folder / "report.xml"
    assert main(["check", str(files.ok), str(files.fold), str(files.strict), "--junit", str(report)]) == 1
    out, err = capsys.readouterr()
    SCHEMA.validate(str(report))
    root = ET.parse(report).getroot()
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("3", "2", "0")
    # fold.toml's table chose its controller, for the check as for a run of it with that controller by hand.
    alone = Runner(load_scenario(files.fold), controller=f"{files.folder / 'ctrl.py'}:Fold").run().summary()
    assert alone["verdict"]["status"] == "violated"
    tc = cases(report)
    assert tc["ok"].find("failure") is None and tc["ok"].find("skipped") is None
    failure = tc["fold"].find("failure")
    assert (failure.get("type"), failure.get("message")) == ("violated", alone["verdict"]["reason"])
    props = properties(report, "fold")
    assert props["workspace.violations"] == str(alone["workspace"]["violations"]) != "0"
    assert float(props["workspace.min_margin_m"]) == pytest.approx(alone["workspace"]["min_margin_m"], abs=1e-12)
    assert props["check.controller"] == f"{files.folder / 'ctrl.py'}:Fold" and props["verdict.status"] == "violated"
    strict = tc["strict"].find("failure")
    assert strict.get("type") == "path_error" and strict.get("message").startswith("the wrist was ")
    assert "PATH_ERROR  strict" in out and "VIOLATED    fold" in out
    assert err.splitlines()[-1] == "mmsim: 1 of 3 scenarios held; fold (violated) and strict (path_error) did not"


def test_the_flags_take_the_place_of_the_check_table(files, capsys):
    assert main(["check", str(files.fold), "--controller", "guarded", "--duration", "3"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "mmsim: 1 of 1 scenario held"


def test_an_interrupted_check_reports_the_scenarios_it_did_not_run(files, capsys):
    first = write(files.folder, "first", "duration = 1.5\n" + LINE + '[check]\ncontroller = "ctrl.py:CtrlC"\n')
    report = files.folder / "report.xml"
    assert main(["check", str(first), str(files.ok), "--junit", str(report)]) == 130
    SCHEMA.validate(str(report))
    tc = cases(report)
    assert tc["first"].find("failure").get("type") == "interrupted"
    assert tc["ok"].find("skipped").get("message") == "not run: the check was interrupted"
    assert capsys.readouterr().err.splitlines()[-1] == "mmsim: 0 of 2 scenarios held; first did not (interrupted); 1 not run"


def _sweep(files, controller: str, trials: int) -> tuple[int, Path, Path]:
    """(exit status, the report, the trials' JSON) of a short swept line under one of ctrl.py's controllers."""
    swept = write(files.folder, "swept", "duration = 1.5\n" + LINE + "[sweep]\nbase_offset_xy = 0.01\n")
    report, out = files.folder / "report.xml", files.folder / "trials.json"
    code = main(["sweep", str(swept), "--trials", str(trials), "--workers", "1", "--controller",
                 f"{files.folder / 'ctrl.py'}:{controller}", "--out", str(out), "--junit", str(report)])
    return code, report, out


def test_sweep_reports_a_case_a_trial(files):
    code, report, out = _sweep(files, "Fold", 2)
    assert code == 1
    SCHEMA.validate(str(report))
    rows = json.loads(out.read_text())["trials"]
    tc = cases(report)
    assert sorted(tc) == ["trial 0", "trial 1"]
    for row in rows:
        failure = tc[f"trial {row['index']}"].find("failure")
        assert (failure.get("type"), failure.get("message")) == ("violated", row["verdict"]["reason"])
        assert f"seed {row['seed']}, base offset dx {1000 * row['base_dx_m']:+.1f} mm" in tc[f"trial {row['index']}"].find(
            "system-out").text
    props = properties(report, "swept sweep")
    assert props["aggregate.violating_trials"] == "2" and props["n_trials"] == "2" and props["sweep.base_offset_xy_m"] == "0.01"


def test_an_interrupted_sweep_reports_the_trials_it_did_not_finish_as_skipped(files, capsys):
    """Still a case a trial: the finished one with its outcome, the one interrupted and those never begun
    skipped (before, they had no case at all)."""
    code, report, out = _sweep(files, "CtrlCInTheSecondRun", 4)
    assert code == 130
    SCHEMA.validate(str(report))
    table = json.loads(out.read_text())
    assert [r["index"] for r in table["trials"]] == [0] and table["unfinished_trials"] == [1, 2, 3]
    tc = cases(report)
    assert list(tc) == ["trial 0", "trial 1", "trial 2", "trial 3"]
    assert tc["trial 0"].find("failure").get("type") == "violated"
    for name in ("trial 1", "trial 2", "trial 3"):
        assert tc[name].find("skipped").get("message") == "not run to the end: the sweep was interrupted"
    root = ET.parse(report).getroot()
    suite = root if root.tag == "testsuite" else root.find("testsuite")
    assert (suite.get("tests"), suite.get("failures"), suite.get("skipped")) == ("4", "1", "3")


@pytest.mark.parametrize("command", [["check"], ["sweep", "--trials", "1"]])
def test_a_report_that_cannot_be_written_stops_before_the_run(files, capsys, command):
    target = files.folder / "no" / "report.xml"
    assert main([command[0], str(files.ok), *command[1:], "--junit", str(target)]) == 2
    out, err = capsys.readouterr()
    assert "--junit" in err and "does not exist" in err and not out and not target.parent.exists()


def test_what_xml_cannot_hold_is_written_escaped():
    reason = "NaN in \x00 the command \x1b[31m, \ud800 & <more> \ufffe"
    data = report_xml("r", [Suite("s", [Case("c\x07", "k", 1.5, "fault", reason)], [("note", "a\x0bb")])])
    SCHEMA.validate(io.BytesIO(data))
    failure = ET.fromstring(data).find("testsuite/testcase/failure")
    # as Python writes them (\xfffe read as \xff and "fe" before)
    assert failure.get("message") == "NaN in \\x00 the command \\x1b[31m, \\ud800 & <more> \\ufffe"


def test_the_closing_line_names_each_scenario_that_did_not_hold():
    def o(failure):
        return SimpleNamespace(held=failure is None, failure=failure)

    names = ["a", "b", "c", "d"]
    assert closing_line(names, [o(None)] * 4) == "mmsim: 4 of 4 scenarios held"
    assert closing_line(names, [o("violated"), o(None), o("fault"), o("incomplete")]) == (
        "mmsim: 1 of 4 scenarios held; a (violated), c (fault) and d (incomplete) did not")
