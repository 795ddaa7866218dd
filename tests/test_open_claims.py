"""The paper's open claims, answered in closed loop (docs/paper.md, section 4b): its height-dependent band,
S_BA's printed jump, "globally stable", and "robust to measurement errors". (The world frame is
tests/test_transform.py.) Full-length numbers for every shipped scenario: benchmarks/paper_claims.py.

The runs are short where the claim shows early; expected values come from the scenario's numbers, the
simulated state and independent formulas (mmsim.model.workspace's projected bounds)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mmsim.model import workspace as wsp
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.scenario.types import OdometryNoise, Printed, Scenario
from mmsim.sim.runner import Runner

from support import PUMA, SCENARIOS, shipped_run

STEADY = (12.0, 24.0)  # [s] the middle of `line`: references and robot at their steady state


def _height_band(sc: Scenario, margin: float) -> Scenario:
    return dataclasses.replace(sc, gains=dataclasses.replace(sc.gains, height_band_margin=margin))


# --- the height-dependent band R_min(z), R_max(z) (Sec. 3) ---------------------------------------


def test_the_papers_band_is_the_projected_workspace_at_the_gripper_references_height():
    """With gains.height_band_margin = 0 the coordination uses the paper's band: the workspace [P_min,
    P_max] outside the singular cylinder, projected at the gripper reference's height, tick by tick (on
    `line` the path rises 10 cm, and R_max(z) with it). `paper` still holds: the planner keeps the
    reference points at its own equilibrium, well inside the wider band."""
    sc = with_overrides(_height_band(load_scenario(SCENARIOS / "line.toml"), 0.0), duration=10.0)
    r = Runner(sc, controller="paper").run()
    tm, ws = r.telemetry, sc.workspace
    lo, hi = wsp.projected_bounds(ws.P_min, ws.P_max, tm["z_Ad"].astype(float) - PUMA.geometry.shoulder_height_m,
                                  PUMA.geometry.d3 + ws.shoulder_margin)
    np.testing.assert_allclose(tm["R_min"], lo, atol=1e-6)
    np.testing.assert_allclose(tm["R_max"], hi, atol=1e-6)
    assert np.ptp(tm["R_max"]) > 0.01
    assert r.violations == 0


def test_with_the_papers_band_the_paper_controller_loses_start_offset():
    """The paper's band lets the reference points use the whole projected workspace, with no room for the
    robot's own errors rho_A + rho_B: on `start_offset` (the base 0.4 m off its start) the wrist leaves
    the workspace in the first second, where the fixed band [0.45, 0.62] m holds the whole run."""
    sc = with_overrides(_height_band(load_scenario(SCENARIOS / "start_offset.toml"), 0.0), duration=2.0)
    r = Runner(sc, controller="paper").run()
    assert r.verdict.status == "violated" and r.first_violation_s < 1.0
    _, fixed = shipped_run("start_offset")
    assert fixed.violations == 0 and fixed.verdict.status == "ok"


def test_with_its_printed_band_the_printed_controller_loses_line():
    """`printed` takes the band as printed (C5): its inner bound is 0 at the bench's height, so S_AB never
    pushes the reference points apart; the uncalibrated gripper reference (C7) falls back onto the base
    reference, which runs 11.6 % fast, and the wrist folds out of the workspace, where the fixed band
    completes `line`."""
    sc = with_overrides(_height_band(load_scenario(SCENARIOS / "line.toml"), 0.0), duration=15.0)
    r = Runner(sc, controller="printed").run()
    assert np.all(r.telemetry["R_min"] == 0.0)
    assert r.verdict.status == "violated" and r.min_distance < sc.workspace.P_min
    assert np.min(r.telemetry["rho_r"]) < 0.2
    _, fixed = shipped_run("line", "printed")
    assert fixed.verdict.status == "ok"


# --- S_BA's printed jump ------------------------------------------------------------------------------

JUMP = 1.0  # a change of S_BA above this in one tick is a jump: its printed values differ by e^mu_B - e^-mu_B


def test_the_printed_S_BA_jumps_on_base_stuck():
    """printed.S_BA_jump: S_BA takes only its two printed values 1 + e^{-mu_B} and 1 + e^{mu_B} (1.14 and
    8.39) and jumps 14 times between 16.9 and 18.9 s, while the held base lets rho_r cross R_max. With the
    2 cm smoothing (here `paper`'s full run) it never changes by more than 0.02 in a tick."""
    sc = with_overrides(load_scenario(SCENARIOS / "base_stuck.toml"), duration=19.5)
    jumpy = Runner(dataclasses.replace(sc, printed=Printed(S_BA_jump=True)), controller="printed").run()
    g = sc.gains
    S = jumpy.telemetry["S_BA"].astype(float)
    assert np.allclose(np.unique(S), [1.0 + math.exp(-g.mu_B), 1.0 + math.exp(g.mu_B)], atol=1e-5)
    jumps = np.flatnonzero(np.abs(np.diff(S)) > JUMP)
    assert jumps.size == 14 and 16.5 < jumpy.t[jumps[0]] and jumpy.t[jumps[-1]] < 19.0
    _, smooth = shipped_run("base_stuck")
    assert np.max(np.abs(np.diff(smooth.telemetry["S_BA"].astype(float)))) < 0.02


# --- "globally stable" (Introduction, Conclusions; footnote 5) --------------------------------------


def test_from_a_start_turned_round_the_errors_settle_at_the_same_equilibria_but_the_wrist_leaves_the_workspace():
    """The base starting turned round (yaw 180 degrees, the arm pointing away from the path): rho_A, rho_B
    and dtheta_B stay bounded and settle at exactly the equilibria of the normal start (not at zero: the
    footnote's "no global asymptotic stability"), but on the way the wrist folds out of the workspace;
    "global" does not reach what coordination is for."""
    sc = load_scenario(SCENARIOS / "line.toml")
    turned = with_overrides(dataclasses.replace(sc, start=dataclasses.replace(sc.start, base_pose=(0.0, 0.0, math.pi))),
                            duration=STEADY[1] + 0.5)
    r = Runner(turned, controller="paper").run()
    _, ref = shipped_run("line")
    late, ref_late = ((x.t > STEADY[0]) & (x.t < STEADY[1]) for x in (r, ref))
    for key, tol in (("rho_A", 1e-4), ("rho_B", 1e-4), ("rho_r", 1e-3)):  # rho_r still creeps in by 0.3 mm
        assert np.mean(r.telemetry[key][late]) == pytest.approx(np.mean(ref.telemetry[key][ref_late]), abs=tol), key
    assert np.mean(r.telemetry["rho_B"][late]) > 0.05  # a lag, not zero
    assert np.max(np.abs(r.telemetry["dtheta_B"][late])) < 1e-3
    assert r.first_violation_s is not None and r.first_violation_s < 1.5 and r.min_margin < -0.05
    assert ref.violations == 0


# --- "robust to measurement errors" (Introduction, Sec. 3) ------------------------------------------


@pytest.mark.parametrize("bias_m", [0.03, 0.06])
def test_a_bias_in_the_base_pose_estimate_goes_whole_into_the_path_error(bias_m):
    """A constant error b in the base pose the controller sees moves the whole robot by -b: the error
    feedback cannot see it. On `line`, a bias across the path puts the wrist b beside it (to 0.1 mm)."""
    sc = load_scenario(SCENARIOS / "line.toml")
    sc = with_overrides(dataclasses.replace(sc, disturbances=(OdometryNoise(0.0, 100.0, bias=(0.0, bias_m, 0.0)),)),
                        duration=12.0)
    r = Runner(sc, controller="paper").run()
    late = r.t > 8.0
    np.testing.assert_allclose(r.path_error[late], bias_m, atol=1e-4)
    assert r.violations == 0


NOISE_RUN_S = 8.0  # [s] of `noisy_odometry`, its bias removed


def _noise_only(sc: Scenario, scale: float) -> Scenario:
    """The scenario's odometry noise with its sigmas multiplied by scale and no bias."""
    return dataclasses.replace(sc, disturbances=tuple(
        dataclasses.replace(d, sigma_xy=scale * d.sigma_xy, sigma_yaw=scale * d.sigma_yaw, bias=(0.0, 0.0, 0.0))
        if isinstance(d, OdometryNoise) else d for d in sc.disturbances))


def test_zero_mean_odometry_noise_is_filtered_until_it_is_several_times_the_shipped_one():
    """`noisy_odometry`'s noise (1 cm and 0.5 degrees per reading, bias removed) at 0, 1 and 8 times its
    level: the workspace holds at every level (its distances depend on the joints alone); at the shipped
    level the RMS path error is within 1 mm of the noise-free run's, at 8 times it is over 10 mm and
    growing. benchmarks/paper_claims.py noise gives the full-length table."""
    sc = with_overrides(load_scenario(SCENARIOS / "noisy_odometry.toml"), duration=NOISE_RUN_S)
    rms = {}
    for scale in (0.0, 1.0, 8.0):
        r = Runner(_noise_only(sc, scale), controller="paper").run()
        assert r.violations == 0, scale
        rms[scale] = float(np.sqrt(np.mean(np.square(r.path_error.astype(float)))))
    assert rms[1.0] - rms[0.0] < 0.001 and rms[8.0] > 0.010, rms
