"""A corpus of hard cases for the guarded controller, each with either IK: long and overlapping holds,
holds at turns, pushes near what the actuators resist, noise with weakness, a tight workspace, high gains,
10 Hz control, hairpins, a helix, odd start poses. None may leave the workspace at any physics step; each
ends ok or with a reason, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from mmsim.scenario.loader import load_scenario
from mmsim.sim.runner import Runner

LINE = '[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [4.55, -0.15, 0.95]\n'
U_TURN = ('[path]\ntype = "polyline"\ncorner_radius = 0.15\n'
          'waypoints = [[0.55, -0.15, 0.95], [2.55, -0.15, 0.95], [2.55, 0.15, 0.95], [-0.5, 0.15, 0.95]]\n')
HAIRPIN = ('[path]\ntype = "polyline"\ncorner_radius = 0.1\n'
           'waypoints = [[0.55, -0.15, 0.95], [2.3, -0.15, 0.95], [0.8, 0.55, 0.95]]\n')
HELIX = ('[path]\ntype = "arc"\ncenter = [0.55, 0.6]\nradius = 0.75\nstart_angle_deg = -90\nsweep_deg = 540\n'
         'z = 0.85\nz_end = 1.15\n')


def _hold(a: float, b: float) -> str:
    return f'[[disturbances]]\ntype = "base_hold"\nstart = {a}\nend = {b}\n'


def _push(a: float, b: float, body: str, force: str) -> str:
    return f'[[disturbances]]\ntype = "push"\nstart = {a}\nend = {b}\nbody = "{body}"\nforce = {force}\n'


CORPUS = {
    "long_overlapping_holds": "duration = 45\n" + LINE + _hold(3, 15) + _hold(10, 22),
    "hold_in_the_u_turn": "duration = 50\n" + U_TURN + _hold(12, 22),
    "hold_in_the_hairpin": "duration = 40\n" + HAIRPIN + _hold(9, 16),
    "push_on_the_base_near_its_force_limit": "duration = 30\n" + LINE + _push(4, 5, "base", "[0, 240, 0]")
                                             + _push(8, 8.5, "base", "[-240, 0, 0]"),
    "push_on_the_forearm": "duration = 30\n" + LINE + _push(5, 5.4, "link3", "[0, 0, -150]"),
    "noise_with_a_weak_base": ("duration = 40\nseed = 3\n" + U_TURN
                               + '[[disturbances]]\ntype = "odometry_noise"\nstart = 0\nend = 100\nsigma_xy = 0.01\n'
                                 'sigma_yaw_deg = 0.5\nbias = [0.03, -0.02, 1.5]\n'
                               + '[[disturbances]]\ntype = "actuator_weakness"\nstart = 5\nend = 20\njoint = "base"\n'
                                 'fraction = 0.3\n'),
    "tight_workspace": "duration = 40\n" + U_TURN + "[workspace]\nP_min = 0.55\nP_max = 0.72\n[gains]\nR_min = 0.5\nR_max = 0.55\n",
    "high_gains_and_speed": "duration = 25\n" + U_TURN + "[gains]\nk_A = 60\ngamma = 6\nk_B = 6\nv_A0 = 0.5\nv_B0 = 0.5\n",
    "control_at_10_Hz": "duration = 45\n" + U_TURN + "[rates]\nctrl_dt = 0.1\nlog_dt = 0.1\n[gains]\nk_A = 3\nk_B = 3\n",
    "helix": "duration = 70\n" + HELIX,
    "start_facing_away_far_off": "duration = 40\n" + LINE + "[start]\nbase = [-0.7, 0.6, 180]\n",
    "start_folded_and_turned": "duration = 40\n" + HAIRPIN + "[start]\nbase = [0.2, -0.4, -70]\narm_deg = [60, 40, -200, 30, -60, 90]\n",
}


@pytest.mark.parametrize("ik", ["analytic", "mink"])
@pytest.mark.parametrize("case", CORPUS)
def test_the_guarded_controller_holds_the_workspace(tmp_path: Path, case: str, ik: str):
    path = tmp_path / f"{case}.toml"
    path.write_text(CORPUS[case])
    result = Runner(load_scenario(path), ik=ik).run()
    v = result.verdict
    assert result.violations == 0, (v, result.min_margin)
    assert v.status in ("ok", "incomplete") and (v.reason is None) == (v.status == "ok"), v
    assert result.min_margin > 0.0
