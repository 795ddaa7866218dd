"""Runs that end where the robot could have finished: the guarded controller finishes every path whose start it
accepts (or the loader says why it cannot), progress never says 100 % of a path not finished, and a run that
ran out of time says how far it got and at what pace."""

from __future__ import annotations

import pytest

from mmsim.errors import ScenarioError
from mmsim.scenario.loader import load_scenario
from mmsim.sim.runner import Runner

LINE = '[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [{end}, -0.15, 0.95]\n'


def _load(tmp_path, text: str):
    path = tmp_path / "case.toml"
    path.write_text(text)
    return load_scenario(path)


def test_a_short_path_far_from_the_start_is_finished(tmp_path):
    """A 1 degree arc 3.4 m away: the gripper reference reaches its end at once, and the base still comes."""
    sc = _load(tmp_path, 'duration = 40\n[path]\ntype = "arc"\ncenter = [2.0, 0.0]\nradius = 2.0\n'
                         'start_angle_deg = 0\nsweep_deg = 1\nz = 0.95\n')
    r = Runner(sc).run()
    assert r.verdict.status == "ok", r.verdict
    assert r.violations == 0


def test_a_start_at_the_paths_end_far_from_the_wrist_is_finished_and_not_called_done_before(tmp_path):
    sc = _load(tmp_path, "duration = 40\n[start]\ns_A = 1.9999\n" + LINE.format(end=2.55))
    r = Runner(sc).run(duration=3.0)
    assert r.verdict.status == "incomplete" and r.progress_fraction < 1.0  # not at the end yet: not 100 %
    assert "100 %" not in r.verdict.reason
    r = Runner(sc).run()
    assert r.verdict.status == "ok" and r.progress_fraction == 1.0, r.verdict


def test_a_band_that_would_make_the_reference_creep_is_refused(tmp_path):
    """The band at the outer edge of the projected bounds: R_d plus the base's steady lag is out of the guard's
    reach, so the governor would hold the gripper reference back the whole way (it crept 44 % of a 4 m line in
    60 s before): refused, naming the band."""
    with pytest.raises(ScenarioError, match="gains.R_max: .* trails its own reference by 0.075 m"):
        _load(tmp_path, LINE.format(end=4.55) + "[gains]\nR_min = 0.70\nR_max = 0.753\n")


def test_the_widest_band_accepted_finishes_in_time(tmp_path):
    """Just inside that bound, the path is done at about its speed (2 m at 0.15 m/s: 13 s, plus the start)."""
    sc = _load(tmp_path, "duration = 25\n" + LINE.format(end=2.55) + "[gains]\nR_min = 0.603\nR_max = 0.73\n")
    r = Runner(sc).run()
    assert r.verdict.status == "ok" and r.completed_at < 20.0, r.verdict


def test_a_run_out_of_time_says_its_pace(tmp_path):
    sc = _load(tmp_path, "duration = 12\n" + LINE.format(end=4.55))
    r = Runner(sc).run()
    assert r.verdict.status == "incomplete"
    assert "at its pace of the last 10 s" in r.verdict.reason and "s more" in r.verdict.reason
