"""docs/ci.md's GitHub Actions workflow and GitLab CI job: they parse, they run the two commands the page gives
(the pip install line, the pytest line), those commands install this distribution and name options the plugin
has, and the artifacts and the report they upload are the ones the pytest line writes."""

from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path

import pytest
import yaml

from mmsim import DISTRIBUTION

pytest_plugins = ("pytester",)

ROOT = Path(__file__).resolve().parent.parent
PAGE = (ROOT / "docs" / "ci.md").read_text()
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
TESTED_PYTHONS = {c.rsplit(" :: ", 1)[1] for c in PROJECT["classifiers"]
                  if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)}


def blocks(language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", PAGE, flags=re.S | re.M)


GITHUB, GITLAB = (yaml.safe_load(b) for b in blocks("yaml"))
INSTALL, PYTEST = blocks("sh")[0].strip().splitlines()  # what the page says a job runs


def option(command: str, name: str) -> str:
    words = shlex.split(command)
    return words[words.index(name) + 1]


def github_steps() -> list[dict]:
    (job,) = GITHUB["jobs"].values()
    return job["steps"]


def test_the_github_workflow_runs_the_pages_commands_and_uploads_what_they_write():
    triggers = GITHUB.get("on", GITHUB.get(True))  # YAML 1.1 reads a bare `on` as true
    assert {"push", "pull_request"} <= set(triggers)
    steps = github_steps()
    assert [s["run"] for s in steps if "run" in s] == [INSTALL, PYTEST]
    uses = {s["uses"].split("@")[0]: s for s in steps if "uses" in s}
    assert uses["actions/setup-python"]["with"]["python-version"] in TESTED_PYTHONS
    upload = uses["actions/upload-artifact"]
    assert upload["if"] == "failure()" and upload["with"]["path"].rstrip("/") == option(PYTEST, "--mmsim-artifacts")
    report = uses["mikepenz/action-junit-report"]
    assert report["if"] == "${{ !cancelled() }}" and report["with"]["report_paths"] == option(PYTEST, "--junitxml")
    assert GITHUB["permissions"]["checks"] == "write"  # the report's check run
    order = [s.get("run") or s["uses"].split("@")[0] for s in steps]
    assert order.index(PYTEST) < order.index("actions/upload-artifact") < order.index("mikepenz/action-junit-report")


def test_the_gitlab_job_runs_the_pages_commands_and_keeps_what_they_write():
    (job,) = GITLAB.values()
    assert job["image"].startswith("python:") and job["image"].split(":")[1] in TESTED_PYTHONS
    assert job["script"] == [INSTALL, PYTEST]
    artifacts = job["artifacts"]
    assert artifacts["when"] == "always"  # the report and the recordings of a failed job too
    assert artifacts["reports"]["junit"] == option(PYTEST, "--junitxml")
    assert [p.rstrip("/") for p in artifacts["paths"]] == [option(PYTEST, "--mmsim-artifacts")]


def test_the_install_line_installs_this_distribution_pytest_and_what_the_pytest_line_needs():
    words = shlex.split(INSTALL)
    assert words[:2] == ["pip", "install"]
    name, extras = re.fullmatch(r"([\w.-]+)(?:\[([\w,]+)\])?", words[2]).groups()
    assert name == DISTRIBUTION
    extras = set(extras.split(","))
    assert extras <= set(PROJECT["optional-dependencies"]) and "plot" in extras  # the artifacts' plots
    assert words[3:] == ["pytest", "pytest-xdist"] and "-n" in shlex.split(PYTEST)  # -n is pytest-xdist's


def test_the_pytest_line_names_options_that_exist(pytester):
    """The line as written, collecting (not running) a scenario folder like the page's: every option parses,
    the folder's scenario is collected, and the report and the artifacts folder are where the YAML looks."""
    words = shlex.split(PYTEST)
    assert words[0] == "pytest"
    folder = pytester.mkdir(words[words.index("--mmsim") + 1].rstrip("/"))
    (folder / "line.toml").write_text('[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [0.75, -0.15, 0.95]\n')
    result = pytester.runpytest(*words[1:], "--collect-only", "-q", "-p", "no:hypothesispytest")
    assert result.ret == 0, result.stdout.str() + result.stderr.str()
    result.stdout.fnmatch_lines([f"{folder.name}/line.toml::line"])
    assert (pytester.path / option(PYTEST, "--junitxml")).is_file()
    assert (pytester.path / option(PYTEST, "--mmsim-artifacts")).is_dir()


@pytest.mark.parametrize("command", [INSTALL, PYTEST])
def test_the_commands_appear_once_in_each_yaml_and_in_the_text(command):
    assert PAGE.count(command) == 3  # the sh block, the workflow, the job
