"""Scenarios by name, and the folder `mmsim check` runs: a checkout's scenarios/, else the installed ones."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from mmsim import DISTRIBUTION, load_scenario
from mmsim.cli import main
from mmsim.errors import ScenarioError
from mmsim.scenario import shipped

ROOT = Path(__file__).resolve().parent.parent
LINE = ROOT / "scenarios" / "line.toml"


def _checkout(folder: Path, name: str = DISTRIBUTION, scenarios: tuple[str, ...] = ("mine",)) -> Path:
    """A folder laid out like an mmsim checkout whose scenarios/ holds copies of line.toml."""
    (folder / "scenarios").mkdir(parents=True)
    (folder / "pyproject.toml").write_text(f'[project]\nname = "{name}"\n')
    for stem in scenarios:
        shutil.copy(LINE, folder / "scenarios" / f"{stem}.toml")
    return folder


@pytest.mark.parametrize("text, expected", [
    ("u_turn", True), (Path("u_turn"), True), ("my.scenario", True),
    ("u_turn.toml", False), ("./u_turn", False), ("scenarios/u_turn", False), ("", False), ("..", False),
])
def test_what_is_a_bare_name(text, expected):
    assert shipped.is_name(text) is expected


def test_a_bare_name_outside_a_checkout_is_an_installed_scenario(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert shipped.checkout_root() is None
    sc = load_scenario("u_turn")
    assert sc.name == "u_turn" and Path(sc.source) == shipped.installed_dir() / "u_turn.toml"


def test_in_a_checkout_names_and_check_mean_its_scenarios(tmp_path, monkeypatch, capsys):
    root = _checkout(tmp_path / "repo")
    (root / "docs").mkdir()
    monkeypatch.chdir(root / "docs")  # a folder below the checkout's top counts too
    assert shipped.checkout_root() == root.resolve() and shipped.scenario_dir() == root.resolve() / "scenarios"
    assert Path(load_scenario("mine").source) == root.resolve() / "scenarios" / "mine.toml"
    with pytest.raises(ScenarioError, match="no scenario of that name"):
        load_scenario("u_turn")  # a shipped one the checkout does not have
    assert main(["check", "--duration", "0.1"]) == 1  # 0.1 s: not done
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"mmsim: checking 1 scenario in {root.resolve() / 'scenarios'}/"
    assert lines[1].split()[:2] == ["INCOMPLETE", "line"]  # the copy keeps the name line.toml gives


def test_check_says_the_folder_relative_to_the_current_one(tmp_path, monkeypatch, capsys):
    root = _checkout(tmp_path, scenarios=("a", "b"))
    monkeypatch.chdir(root)
    assert main(["check", "--duration", "0.1"]) == 1
    assert capsys.readouterr().out.splitlines()[0] == "mmsim: checking 2 scenarios in scenarios/"


@pytest.mark.parametrize("pyproject", ['[project]\nname = "someone-else"\n', "not toml [", None])
def test_another_project_is_not_a_checkout(tmp_path, monkeypatch, pyproject):
    (tmp_path / "scenarios").mkdir()
    if pyproject is not None:
        (tmp_path / "pyproject.toml").write_text(pyproject)
    monkeypatch.chdir(tmp_path)
    assert shipped.checkout_root() is None and shipped.scenario_dir() == shipped.installed_dir()


def test_this_repository_is_a_checkout():
    assert shipped.checkout_root(ROOT / "tests") == ROOT


def test_an_unknown_name_is_one_line_listing_the_scenarios(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario("u_trun")
    message = str(info.value)
    assert message.startswith("u_trun: no scenario of that name in ") and "did you mean 'u_turn'?" in message
    assert "base_stuck, circle" in message and "\n" not in message
    assert main(["run", "u_trun"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean 'u_turn'?" in err


def test_check_of_an_empty_scenarios_folder_is_bad_input(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(_checkout(tmp_path, scenarios=()))
    assert main(["check"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no scenario files (*.toml) in" in err
