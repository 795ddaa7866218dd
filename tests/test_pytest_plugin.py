"""The pytest plugin (mmsim/pytest_plugin.py): `pytest --mmsim PATH` makes each scenario file a test that fails
with the verdict's reason alone; -k, -x, --lf and -n 2 work on them; the options take the place of a
scenario's [check] table; a failing run leaves its recording and plot; nothing happens unless asked.

Each test builds a small project with pytester: a 20 cm line that the guarded controller completes in 1.4 s
of simulated time, and a controller of the project's own that opens the elbow until the wrist leaves the
workspace (at 0.86 s).
"""

from __future__ import annotations

import importlib.metadata
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import xmlschema

from mmsim.errors import ScenarioError
from mmsim.scenario.loader import load_scenario
from mmsim.sim.runner import Runner

pytest_plugins = ("pytester",)

ROOT = Path(__file__).resolve().parent.parent
START, END = (0.55, -0.15, 0.95), (0.75, -0.15, 0.95)  # [m] from about where the home keyframe puts the wrist
LINE = f'[path]\ntype = "line"\nstart = {list(START)}\nend = {list(END)}\n'
FOLD = '''
from mmsim.control import Controller
from mmsim.control.api import Command, Tick


class Fold(Controller):
    """Opens the elbow (j3) at 1 rad/s: the wrist leaves the workspace through P_max."""

    def reset(self, observation):
        pass

    def step(self, observation):
        return Tick(Command(0.0, 0.0, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)), ())
'''
SCENARIOS = {
    "ok": "duration = 5.0\n" + LINE,  # holds
    "short": "duration = 0.3\n" + LINE,  # incomplete: the path takes longer than 0.3 s
    "fold": "duration = 1.5\n" + LINE + '[check]\ncontroller = "../fold.py:Fold"\n',  # violated
    "bad": "duration = -1.0\n" + LINE,  # does not load
    "typo": LINE + '[check]\nik = "fast"\n',  # names an IK that does not exist
}


def project(pytester, *names: str) -> Path:
    """scen/<name>.toml for each name, and fold.py beside the folder; returns the folder."""
    pytester.makepyfile(fold=FOLD)
    folder = pytester.mkdir("scen")
    for name in names:
        (folder / f"{name}.toml").write_text(SCENARIOS[name])
    return folder


# Not hypothesis's plugin in the inner runs: it would import hypothesis afresh in each (seconds), as pytester
# gives every inline run a clean copy of sys.modules.
QUIET = ("-p", "no:hypothesispytest")


def inline(pytester, *args: str):
    """An inline pytest run in the project (its HookRecorder)."""
    return pytester.inline_run(*args, *QUIET)


def ran(reprec) -> list[str]:
    """The node ids an inline run ran, in order."""
    return [r.nodeid for r in reprec.getreports("pytest_runtest_logreport") if r.when == "call"]


def failures(reprec) -> dict[str, str]:
    """{node id: the failure's whole report} of an inline run."""
    return {r.nodeid: r.longreprtext for r in reprec.getfailures()}


def test_the_plugin_is_installed_through_the_pytest11_entry_point():
    eps = importlib.metadata.entry_points(group="pytest11", name="mmsim")
    assert [ep.value for ep in eps] == ["mmsim.pytest_plugin"]


def test_each_scenario_file_is_a_test_that_fails_with_the_verdicts_reason_alone(pytester):
    folder = project(pytester, "ok", "fold", "bad", "typo")
    reprec = inline(pytester, "--mmsim", "scen", "--junitxml", "report.xml")
    reprec.assertoutcome(passed=1, failed=3)
    assert ran(reprec) == ["scen/bad.toml::bad", "scen/fold.toml::fold", "scen/ok.toml::ok", "scen/typo.toml::typo"]
    # The reason the same run gives outside pytest, and the loader's own line for the file that does not load.
    verdict = Runner(load_scenario(folder / "fold.toml"), controller=f"{pytester.path / 'fold.py'}:Fold").run().verdict
    assert verdict.status == "violated"
    with pytest.raises(ScenarioError) as bad:
        load_scenario(folder / "bad.toml")
    assert failures(reprec) == {
        "scen/fold.toml::fold": f"violated: {verdict.reason}",
        "scen/bad.toml::bad": str(bad.value),
        "scen/typo.toml::typo": f"{folder / 'typo.toml'}: check.ik: unknown IK 'fast'; one of analytic, mink, both"}
    # pytest's own report of them is valid JUnit: the plugin adds nothing the schema does not allow.
    report = pytester.path / "report.xml"
    xmlschema.XMLSchema(ROOT / "tests" / "data" / "junit-10.xsd").validate(str(report))
    assert f'message="violated: {verdict.reason}"' in report.read_text()


def test_k_x_and_lf_select_scenarios_as_tests(pytester):
    project(pytester, "fold", "ok", "short")
    reprec = inline(pytester, "--mmsim", "scen", "-k", "ok")
    assert ran(reprec) == ["scen/ok.toml::ok"]
    reprec = inline(pytester, "--mmsim", "scen", "-x")  # fold, the first, fails: nothing after it runs
    assert ran(reprec) == ["scen/fold.toml::fold"]
    reprec = inline(pytester, "--mmsim", "scen", "--lf")  # the one that failed last time, alone
    assert ran(reprec) == ["scen/fold.toml::fold"] and list(failures(reprec)) == ["scen/fold.toml::fold"]


def test_the_options_take_the_place_of_the_scenarios_check_table(pytester):
    folder = project(pytester, "fold", "ok", "short")
    # fold.toml names its own controller: guarded in its place completes the path in 3 s.
    inline(pytester, "--mmsim", "scen", "-k", "fold", "--mmsim-controller", "guarded",
                        "--mmsim-duration", "3").assertoutcome(passed=1)
    inline(pytester, "--mmsim", "scen", "-k", "short", "--no-mmsim-complete").assertoutcome(passed=1)
    reprec = inline(pytester, "--mmsim", "scen", "-k", "ok", "--mmsim-max-path-error", "0.001")
    message = failures(reprec)["scen/ok.toml::ok"]
    # The wrist's worst distance from the segment, from the simulated wrist of the same run outside pytest.
    r = Runner(load_scenario(folder / "ok.toml")).run()
    a, ab, w = np.array(START), np.subtract(END, START), r.wrist.astype(np.float64)
    u = np.clip((w - a) @ ab / (ab @ ab), 0.0, 1.0)
    d = np.linalg.norm(w - (a + u[:, None] * ab), axis=1)
    found = re.fullmatch(r"path_error: the wrist was (\S+) mm from the path at t = (\S+) s, more than 1\.0 mm", message)
    assert found, message
    assert float(found[1]) == pytest.approx(1000 * d.max(), abs=0.06)
    assert float(found[2]) == pytest.approx(r.t[np.argmax(d)], abs=0.006)


def test_nothing_is_collected_unless_asked_and_the_ini_option_names_folders(pytester):
    project(pytester, "ok")
    pytester.mkdir("tests")
    pytester.makepyfile(**{"tests/test_unit": "def test_unit():\n    pass\n"})
    assert ran(inline(pytester)) == ["tests/test_unit.py::test_unit"]  # scen/ok.toml is no test by itself
    assert ran(inline(pytester, "--mmsim", "scen")) == ["scen/ok.toml::ok"]  # --mmsim alone: the scenarios
    assert ran(inline(pytester, "tests", "--mmsim", "scen")) == ["tests/test_unit.py::test_unit", "scen/ok.toml::ok"]
    pytester.makeini("[pytest]\ntestpaths = tests\nmmsim_scenarios = scen\n")
    assert ran(inline(pytester)) == ["tests/test_unit.py::test_unit", "scen/ok.toml::ok"]
    assert ran(inline(pytester, "tests")) == ["tests/test_unit.py::test_unit"]  # paths given: those alone


@pytest.mark.parametrize("args, message", [
    (["--mmsim", "nowhere"], "--mmsim nowhere: no such file or folder"),
    (["--mmsim", "fold.py"], "--mmsim fold.py: not a scenario file (*.toml)"),
    (["--mmsim", "scen", "--mmsim-controller", "nope"], "--mmsim-controller: unknown controller 'nope'"),
    (["--mmsim", "scen", "--mmsim-ik", "fast"], "--mmsim-ik: unknown IK 'fast'; one of analytic, mink, both"),
    (["--mmsim", "scen", "--mmsim-duration", "-1"], "argument --mmsim-duration: must be > 0, got '-1'"),
    (["--mmsim", "scen", "--mmsim-max-path-error", "nan"], "argument --mmsim-max-path-error: must be > 0, got 'nan'"),
    (["--mmsim", "scen", "--mmsim-artifacts", "fold.py/art"], "--mmsim-artifacts fold.py/art: cannot make the folder"),
], ids=["missing", "not_toml", "controller", "ik", "duration", "path_error", "artifacts"])
def test_a_bad_option_stops_pytest_with_one_line(pytester, args, message):
    project(pytester, "ok")
    result = pytester.runpytest(*args, *QUIET)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    assert message in result.stderr.str() and "Traceback" not in result.stderr.str()


@pytest.fixture(scope="module")
def outputs_imported():
    """rerun and matplotlib imported in this process: an inline run then keeps them (pytester drops the modules
    a run imports), and matplotlib finds its font cache before pytester points HOME at an empty folder."""
    import matplotlib.font_manager  # noqa: F401
    import matplotlib.backends.backend_agg  # noqa: F401  (the plot's own imports, made inside its function)
    import matplotlib.figure  # noqa: F401
    import matplotlib.patches  # noqa: F401

    import mmsim.output.plotting  # noqa: F401
    import mmsim.output.recording  # noqa: F401


def test_a_scenario_that_does_not_hold_leaves_its_recording_and_plot(outputs_imported, pytester, monkeypatch):
    from rerun.chunk import RrdReader

    project(pytester, "fold", "ok")
    monkeypatch.delenv("RUST_LOG", raising=False)  # the plugin sets it, as the command line does; undone after
    result = pytester.runpytest("--mmsim", "scen", "--mmsim-artifacts", "art", *QUIET)
    result.assert_outcomes(passed=1, failed=1)
    result.stdout.fnmatch_lines(["mmsim: the recordings and plots of the 1 scenario that did not hold are in *art/"])
    art = pytester.path / "art"
    assert sorted(p.name for p in art.iterdir()) == ["fold.png", "fold.rrd"]  # the held run's are gone, no temporary
    assert (art / "fold.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    times = [chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_numpy()
             for chunk in RrdReader(str(art / "fold.rrd")).stream().collect().stream()
             if "sim_time" in chunk.timeline_names]
    assert np.max(np.concatenate(times)) / 1e9 == pytest.approx(1.5, abs=0.03)  # the whole run, to its end


def test_under_xdist_in_a_fresh_process(pytester, monkeypatch):
    pytest.importorskip("xdist")
    project(pytester, "fold", "ok")
    monkeypatch.setenv("PYTHONPATH", str(ROOT))  # this checkout's mmsim, loaded by the installed entry point
    result = pytester.runpytest_subprocess("--mmsim", "scen", "-n", "2", *QUIET)
    result.assert_outcomes(passed=1, failed=1)
    result.stdout.fnmatch_lines(["*created: 2/2 workers*", "violated: the wrist left the workspace at t = *",
                                 "FAILED scen/fold.toml::fold*"])


def test_files_of_one_name_in_two_folders_keep_both_recordings(outputs_imported, pytester, monkeypatch):
    """Two failing `fold.toml`s (and one with `::` in its name): each leaves its own recording and plot, below
    the folders the files do not share, and the closing line counts every one (before, one overwrote the other
    and the line counted a `::` name out)."""
    pytester.makepyfile(fold=FOLD)
    fold = SCENARIOS["fold"].replace("../fold.py", "../../fold.py")
    for sub in ("a", "b"):
        pytester.path.joinpath("scen", sub).mkdir(parents=True)
        (pytester.path / "scen" / sub / "fold.toml").write_text(fold)
    (pytester.path / "scen" / "a" / "x::y.toml").write_text(fold)
    monkeypatch.delenv("RUST_LOG", raising=False)
    result = pytester.runpytest("--mmsim", "scen", "--mmsim-artifacts", "art", *QUIET)
    result.assert_outcomes(failed=3)
    result.stdout.fnmatch_lines(["*mmsim artifacts*", "mmsim: the recordings and plots of the 3 scenarios that "
                                 "did not hold are in *art/"])
    art = pytester.path / "art"
    assert sorted(str(p.relative_to(art)) for p in art.rglob("*.*")) == [
        "a/fold.png", "a/fold.rrd", "b/fold.png", "b/fold.rrd", "x::y.png", "x::y.rrd"]
