"""Rough edges a new user met: a did-you-mean that ignored the subscript's case, a default the user never wrote
that failed, closing lines that did not name every file written, `--ik both`'s difference only in the
summary, a `.gif` said to need a package it does not."""

from __future__ import annotations

import importlib.util

import pytest

from mmsim.cli import main
from mmsim.errors import ScenarioError
from mmsim.output.video.writers import missing_dependency
from mmsim.scenario.loader import parse_scenario

PATH = '[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [3.55, -0.15, 0.95]\n'


@pytest.mark.parametrize("typed, meant", [("v_a0", "v_A0"), ("k_a", "k_A"), ("alpha_a", "alpha_A"), ("MU_B", "mu_B"),
                                          ("gama", "gamma")])
def test_did_you_mean_keeps_the_subscripts_case(typed, meant):
    with pytest.raises(ScenarioError, match=f"gains.{typed}: unknown key; did you mean '{meant}'"):
        parse_scenario(PATH + f"[gains]\n{typed} = 1.0\n", "x.toml")


def test_a_longer_control_period_alone_needs_no_logging_period():
    rates = parse_scenario(PATH + "[rates]\nctrl_dt = 0.1\n", "x.toml").rates
    assert rates.ctrl_dt == 0.1 and rates.log_dt == 0.1
    assert parse_scenario(PATH, "x.toml").rates.log_dt == 0.02  # the default otherwise
    with pytest.raises(ScenarioError, match="rates.log_dt: must be >= rates.ctrl_dt"):
        parse_scenario(PATH + "[rates]\nctrl_dt = 0.1\nlog_dt = 0.05\n", "x.toml")


def test_the_closing_lines_name_every_file_written_and_the_ik_difference(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text("duration = 0.5\n" + PATH)
    summary, plot = tmp_path / "s.json", tmp_path / "p.png"
    main(["run", str(scenario), "--summary", str(summary), "--plot", str(plot), "--ik", "both"])
    out = capsys.readouterr().out
    assert f"  summary: {summary}" in out and f"  plot: {plot}" in out
    assert "ik both: mink minus analytic joint rates, largest " in out


def test_a_gif_needs_only_pillow(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "av" else real(name, *a))
    assert missing_dependency("x.gif") is None
    assert "PyAV" in missing_dependency("x.mp4")
