"""The baseline without coordination (`mmsim.control.resolved_rate`): its whole-body least-norm split, the
wrist velocity it commands, and the comparison it exists for: it follows the path closely and still leaves
the workspace, where the guarded controller does not."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mmsim.control.resolved_rate import ResolvedRateController, least_norm_rates, whole_body_jacobian
from mmsim.model import kinematics as kin
from mmsim.paths import Line
from mmsim.scenario.loader import load_scenario
from mmsim.scenario.types import Start
from mmsim.sim.runner import Runner

from conftest import random_arm_q, random_base_pose
from support import make_setup, observe, telemetry

SPEC = "mmsim.control.resolved_rate:ResolvedRateController"


def test_whole_body_jacobian_and_the_least_norm_split(arm, rng):
    inv_w = np.array([1.0, 2.25, 1.0, 1.0, 1.0])
    for base, q in zip(random_base_pose(rng, 50), random_arm_q(rng, arm, 50)):
        if min(kin.singularity_measures(arm.geometry, q)) < 0.05:
            continue
        J = whole_body_jacobian(arm.geometry, base, q)
        u = rng.normal(size=5)
        # The wrist's velocity of base rates (v, omega) and joint rates is J u (eq. 3 and eq. 4).
        F = kin.base_motion_term(arm.geometry, base[2], q, u[0], u[1])
        np.testing.assert_allclose(J @ u, F + kin.world_jacobian(arm.geometry, base[2], q) @ u[2:], atol=1e-12)
        x_dot = rng.normal(size=3)
        best = least_norm_rates(J, inv_w, x_dot, damping=0.0)
        np.testing.assert_allclose(J @ best, x_dot, atol=1e-9)
        null = np.linalg.svd(J)[2][3:]  # (2, 5) rates that do not move the wrist
        for z in rng.normal(size=(5, 2)):
            other = best + z @ null
            assert best @ (best / inv_w) <= other @ (other / inv_w) + 1e-12


def test_the_commanded_wrist_velocity_is_the_reference_feedback(arm, rng):
    path = Line((0.55, -0.15, 0.95), (4.0, 0.5, 0.95))
    ctl = ResolvedRateController(make_setup(arm, path, start=Start(base_pose=(0.05, 0.02, 0.1))))
    q = np.array([0.1, 0.3, -2.8, 0.0, -0.3, 0.0])
    base = (0.05, 0.02, 0.1)
    ctl.reset(observe(base, q))
    tick = ctl.step(observe(base, q))
    tm, cmd = telemetry(ctl, tick), tick.command
    r_A = kin.wrist_in_world(arm.geometry, np.array(base), q)
    pe = path.evaluate(0.0)
    x_dot = pe[1] * tm["s_A_dot"] + ctl.gains.k_A * (pe[0] - r_A)
    wrist_velocity = (kin.base_motion_term(arm.geometry, base[2], q, cmd.v_B, cmd.omega_B)
                      + kin.world_jacobian(arm.geometry, base[2], q) @ np.array(cmd.q_dot[:3]))
    np.testing.assert_allclose(wrist_velocity, x_dot, atol=1e-9)
    assert abs(cmd.v_B) <= ctl.setup.limits.accel_max * ctl.dt + 1e-12  # from rest: the acceleration limit


@pytest.fixture(scope="module")
def line_runs():
    sc = load_scenario(Path(__file__).resolve().parent.parent / "scenarios" / "line.toml")
    return {kind: Runner(sc, controller=kind).run() for kind in (SPEC, "guarded")}


def test_the_baseline_follows_the_path_but_leaves_the_workspace(line_runs):
    base, guarded = line_runs[SPEC], line_runs["guarded"]
    assert base.verdict.status == "violated" and "above P_max" in base.verdict.reason
    assert base.violations > 1000 and base.max_distance > base.P_max
    settled = base.t > 2.0
    assert np.max(base.telemetry["rho_A"][settled]) < 0.02  # it tracks its reference closely...
    assert guarded.verdict.status == "ok" and guarded.violations == 0  # ...and coordination is what holds
