"""The pytest plugin: `pytest --mmsim FOLDER_OR_FILE` runs each scenario file (`*.toml`) as a test that holds or
fails with the verdict's reason. Installed with mmsim (the `pytest11` entry point `mmsim`); off unless asked.

    pytest --mmsim scenarios/ --junitxml report.xml        # the scenarios alone
    pytest tests/ --mmsim scenarios/ -k u_turn -x -n 2 --mmsim-artifacts failed/   # with the tests in tests/

or `mmsim_scenarios = scenarios/` in the ini file, to run them with every plain `pytest`.

Each file is one item named after it (`scenarios/u_turn.toml::u_turn`, marked `mmsim`), found in the folders
and their subfolders. It is run and judged as `mmsim check` runs and judges it (`mmsim.testing`): by the
scenario's [check] table, with the `--mmsim-*` options in its place where given. A run that does not hold
fails with its status and reason as the whole report; a file that does not load fails with its one line.
With `--mmsim-artifacts DIR`, a scenario that does not hold leaves its rerun recording `DIR/<file name>.rrd`
and the paper's Figures 3 and 4 `DIR/<file name>.png` (every run is recorded; a held one's file is deleted);
files of one name in different folders keep their folders below the one they share (`DIR/a/line.rrd`,
`DIR/b/line.rrd`). The test's report lists the two in its section "mmsim artifacts".

This module imports nothing heavier than pytest until it is asked for, so a pytest run that does not ask
pays nothing for it.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
from pathlib import Path

import pytest

from mmsim import DISTRIBUTION
from mmsim.errors import MmsimError

PLUGIN = "mmsim-scenarios"  # the name the active part is registered under
MARKER = "mmsim"
ARTIFACTS = "mmsim artifacts"  # the report section that lists a scenario's recording and plot


def _number(minimum: float, inclusive: bool):
    """An argparse type: a finite number above minimum (or equal, when inclusive)."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not math.isfinite(x) or x < minimum or (x == minimum and not inclusive):
            raise argparse.ArgumentTypeError(f"must be {'>=' if inclusive else '>'} {minimum:g}, got {text!r}")
        return x

    return parse


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("mmsim", "mmsim scenarios as tests")
    group.addoption("--mmsim", action="append", default=[], metavar="PATH",
                    help="run each scenario file (*.toml) in PATH (a folder and its subfolders, or a file) as a "
                    "test; repeatable")
    group.addoption("--mmsim-controller", metavar="NAME|MODULE:CLASS",
                    help="the controller of every scenario (default: its [check] table's, else guarded)")
    group.addoption("--mmsim-ik", metavar="analytic|mink|both",
                    help="the IK of every scenario (default: its [check] table's, else analytic)")
    group.addoption("--mmsim-duration", type=_number(0.0, False), metavar="S",
                    help="simulated seconds of every run (default: [check] duration, else the scenario's)")
    group.addoption("--mmsim-max-path-error", type=_number(0.0, False), metavar="M",
                    help="also fail a run whose wrist strays more than M metres from the path")
    group.addoption("--mmsim-after", type=_number(0.0, True), metavar="S",
                    help="the path error counts from S seconds of simulated time on (default 0)")
    group.addoption("--mmsim-complete", action=argparse.BooleanOptionalAction, default=None,
                    help="require the path to be completed (the default); --no-mmsim-complete: only the "
                    "workspace, and no fault")
    group.addoption("--mmsim-artifacts", metavar="DIR",
                    help="write the .rrd recording and the plot (.png) of each scenario that does not hold into "
                    "DIR (made if needed)")
    parser.addini("mmsim_scenarios", type="paths", default=[],
                  help="scenario folders or files (relative to the ini file) run as tests, as with --mmsim")


def pytest_configure(config: pytest.Config) -> None:
    given = [(Path(config.invocation_params.dir, p), f"--mmsim {p}") for p in config.getoption("mmsim")]
    ini = [(Path(p), f"mmsim_scenarios {p}") for p in config.getini("mmsim_scenarios")]
    if given or ini:
        config.addinivalue_line("markers", f"{MARKER}: a scenario file run as a test (the mmsim plugin)")
        config.pluginmanager.register(Scenarios(config, given, ini), PLUGIN)


class DidNotHold(Exception):
    """A scenario's run did not hold: the message is its status and reason."""


class Scenarios:
    """The plugin's active part: which files are scenarios, the options, and running one."""

    def __init__(self, config: pytest.Config, given: list[tuple[Path, str]], ini: list[tuple[Path, str]]):
        for path, where in given + ini:
            if not path.exists():
                raise pytest.UsageError(f"{where}: no such file or folder")
            if path.is_file() and path.suffix != ".toml":
                raise pytest.UsageError(f"{where}: not a scenario file (*.toml)")
        self.roots = [path.resolve() for path, _ in given + ini]
        opt = config.getoption
        self.overrides = {"controller": opt("mmsim_controller"), "ik": opt("mmsim_ik"),
                          "duration": opt("mmsim_duration"), "complete": opt("mmsim_complete"),
                          "max_path_error_m": opt("mmsim_max_path_error"), "after_s": opt("mmsim_after")}
        self._check_names()
        self.artifacts = self._artifacts_folder(config, opt("mmsim_artifacts"))
        self._collect_from(config, [p for p, _ in given], [p for p, _ in ini])

    @staticmethod
    def _collect_from(config: pytest.Config, given: list[Path], ini: list[Path]) -> None:
        """`pytest --mmsim DIR` collects DIR alone, `pytest tests/ --mmsim DIR` both; the ini file's folders
        join the default collection (as testpaths do), and not one that names its own paths."""
        explicit = config.args_source == config.ArgsSource.ARGS
        if given and not explicit:
            config.args[:] = [str(p) for p in given]
            return
        collected = [Path(config.invocation_params.dir, a.split("::")[0]).resolve() for a in config.args]
        for path in given if explicit else ini:
            if not any(path.resolve() == c or c in path.resolve().parents for c in collected):
                config.args.append(str(path))

    def _check_names(self) -> None:
        """A controller or IK that does not exist is a usage error before anything runs."""
        from mmsim.control.registry import check_ik, controller_class

        for flag, key, resolve in (("--mmsim-controller", "controller", controller_class), ("--mmsim-ik", "ik", check_ik)):
            if self.overrides[key] is not None:
                try:
                    resolve(self.overrides[key])
                except MmsimError as err:
                    raise pytest.UsageError(f"{flag}: {err}") from None

    @staticmethod
    def _artifacts_folder(config: pytest.Config, folder: str | None) -> Path | None:
        if folder is None:
            return None
        path = Path(config.invocation_params.dir, folder)
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise pytest.UsageError(f"--mmsim-artifacts {folder}: cannot make the folder: {err.strerror or err}") from None
        if not os.access(path, os.W_OK):
            raise pytest.UsageError(f"--mmsim-artifacts {folder}: the folder is not writable")
        if importlib.util.find_spec("matplotlib") is None:
            raise pytest.UsageError(f"--mmsim-artifacts {folder}: the plots need matplotlib: "
                                    f"pip install '{DISTRIBUTION}[plot]'")
        os.environ["RUST_LOG"] = os.environ.get("MMSIM_RERUN_LOG", "off")  # rerun's own log lines, as the CLI
        return path

    def is_scenario(self, path: Path) -> bool:
        path = path.resolve()
        return path.suffix == ".toml" and any(root == path or root in path.parents for root in self.roots)

    def pytest_collect_file(self, file_path: Path, parent: pytest.Collector):
        if self.is_scenario(file_path):
            return ScenarioFile.from_parent(parent, path=file_path)
        return None

    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:
        """Each scenario's artifacts' name below DIR: its file's name, or, for files of one name, their paths
        below the folder they share (the same in every xdist worker: it depends on the collection alone)."""
        by_stem: dict[str, list[ScenarioItem]] = {}
        for item in items:
            if isinstance(item, ScenarioItem):
                by_stem.setdefault(item.path.stem, []).append(item)
        for stem, same in by_stem.items():
            paths = {item.path.resolve() for item in same}
            common = Path(os.path.commonpath([p.parent for p in paths])) if len(paths) > 1 else None
            for item in same:
                item.artifact = (Path(stem) if common is None
                                 else item.path.resolve().relative_to(common).with_suffix(""))

    def run(self, item: ScenarioItem) -> None:
        """Load, run and judge the item's scenario; DidNotHold (or MmsimError) when it does not hold."""
        from mmsim.scenario.loader import load_scenario
        from mmsim.testing import check_settings, judge, runner_for

        scenario = load_scenario(item.path)
        check = check_settings(scenario, **self.overrides)
        pending, recorder = self._recording(item) if self.artifacts else (None, None)
        try:
            runner = runner_for(scenario, check, recorder=recorder)
        except BaseException:  # nothing ran: nothing to keep
            if pending:
                recorder.close()
                pending.discard()
            raise
        try:
            outcome = judge(runner.run(), check)
        except BaseException:
            if pending:
                pending.commit()  # what was recorded up to the error
            raise
        s = outcome.result.summary()
        ws, tr, pr = s["workspace"], s["tracking"], s["progress"]
        print(f"{scenario.name} [{s['controller']}, ik {s['ik']}]: {s['verdict']['status']}; {ws['violations']} "
              f"violating physics steps of {s['physics_steps']}, min margin {_mm(ws['min_margin_m'])}, max path error "
              f"{_mm(tr['max_path_error_m'])}, {100 * pr['fraction']:.0f} % of the path in {s['sim_time_s']:.1f} s simulated")
        if outcome.held or outcome.result.interrupted:
            if pending:
                pending.discard()
            if outcome.result.interrupted:
                raise KeyboardInterrupt  # Ctrl-C stops the session, as in any test
            return
        if pending:
            from mmsim.output.plotting import plot_result

            pending.commit()
            plot = Path(pending.path).with_suffix(".png")
            plot_result(outcome.result, scenario, str(plot))
            item.add_report_section("call", ARTIFACTS, f"{pending.path}\n{plot}")  # shown with the failure
        raise DidNotHold(f"{outcome.failure}: {outcome.reason}")

    def _recording(self, item: ScenarioItem):
        """(the .rrd file being written, beside its final name, and the recorder writing it)."""
        from mmsim.output.files import PendingFile
        from mmsim.output.recording import make_recorder

        rrd = self.artifacts / f"{item.artifact}.rrd"
        rrd.parent.mkdir(parents=True, exist_ok=True)
        pending = PendingFile(rrd)
        try:
            return pending, make_recorder(rrd=pending.tmp, spawn=False, connect=None)
        except BaseException:
            pending.discard()
            raise

    def pytest_terminal_summary(self, terminalreporter) -> None:
        if self.artifacts is None:
            return
        failed = [r for r in terminalreporter.stats.get("failed", [])
                  if MARKER in r.keywords and any(ARTIFACTS in title for title, _ in r.sections)]
        if failed:
            n = len(failed)
            terminalreporter.write_line(f"mmsim: the recordings and plots of the {n} scenario{'s' * (n != 1)} that "
                                        f"did not hold are in {self.artifacts}{os.sep}")


def _mm(x: float | None) -> str:
    return "n/a" if x is None else f"{1000 * x:.1f} mm"


class ScenarioFile(pytest.File):
    """A scenario file: one item, named after the file."""

    def collect(self):
        yield ScenarioItem.from_parent(self, name=self.path.stem)


class ScenarioItem(pytest.Item):
    """One scenario run as a test."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_marker(MARKER)
        self.artifact = Path(self.path.stem)  # below --mmsim-artifacts DIR, without the suffix (see the plugin)

    def runtest(self) -> None:
        self.config.pluginmanager.get_plugin(PLUGIN).run(self)

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, (DidNotHold, MmsimError)):
            return str(excinfo.value)  # the reason alone: no traceback through mmsim
        return super().repr_failure(excinfo, style)

    def reportinfo(self):
        return self.path, None, f"mmsim scenario {self.name}"
