"""The shipped scenarios in closed loop (guarded mode, the default): the workspace holds at every physics
step and the path is completed; runs are reproducible from their seed; the Result and its summary carry
the paper's Figure 4 quantities and the summary keys of DESIGN.md."""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.output.files import write_json_atomic
from mmsim.sim.runner import Runner
from mmsim.scenario.loader import load_scenario, with_overrides

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
SCENARIO_FILES = sorted(SCENARIO_DIR.glob("*.toml"))
SEEDED_RUN_S = 10.0  # [s] long enough for the odometry noise to steer the run
SITE_TOL_M = 1e-9  # the per-tick float64 arrays against each other (the same MuJoCo state)
F32_TOL_M = 1e-7  # the float32 records (per-step distances, telemetry) against float64 values [m]
F32_POS_TOL_M = 1e-6  # float32 world positions (telemetry x_A, ... of up to ~6 m) against float64 ones [m]
# Summary keys DESIGN.md ("Summary JSON") promises, dotted for nested tables.
DESIGN_SUMMARY_KEYS = (
    "scenario", "controller", "ik", "seed", "sim_time_s", "wall_time_s", "physics_steps",
    "workspace.violations", "workspace.min_margin_m", "workspace.P_min_m", "workspace.P_max_m",
    "tracking.max_rho_A_m", "tracking.max_rho_B_m", "progress.fraction", "progress.completed",
)


@functools.cache
def _run(stem: str):
    sc = load_scenario(SCENARIO_DIR / f"{stem}.toml")
    runner = Runner(sc)  # the default: guarded
    return sc, runner, runner.run()


def test_every_scenario_is_collected():
    assert len(SCENARIO_FILES) >= 12


@pytest.mark.parametrize("stem", [p.stem for p in SCENARIO_FILES])
def test_scenario_holds_the_workspace_and_completes(stem):
    sc, _, r = _run(stem)
    assert r.controller == "guarded"
    assert r.fault is None and not r.interrupted
    assert np.all(np.isfinite(r.P_step))  # a NaN would escape `violations`
    assert r.P_step.size == r.t.size * sc.rates.steps_per_tick + 1  # every physics step, and the last state
    assert r.violations == 0, f"min margin {r.min_margin:.4f} m"
    assert np.all((r.P_step >= sc.workspace.P_min) & (r.P_step <= sc.workspace.P_max))
    assert r.completed and r.completed_at <= sc.duration
    assert r.progress_fraction == 1.0
    assert r.singular_ticks == 0
    # The controller keeps the actuators' ranges itself: nothing had to be clipped.
    assert all(n == 0 for n in r.clipped.values()), r.clipped
    # Completed: the wrist ended within the completion tolerance of the path's end.
    end = sc.path.position(sc.path.s_end)
    assert np.linalg.norm(r.wrist[-1] - end) < sc.completion_tolerance


# --- reproducibility -----------------------------------------------------------------------------


def _arrays(r) -> dict[str, bytes]:
    out = {"P_step": r.P_step, "ctrl": r.ctrl, "base_pose": r.base_pose, "wrist": r.wrist,
           "horizontal_step": r.horizontal_step, "t": r.t}
    out.update({f"telemetry.{k}": v for k, v in r.telemetry.items()})
    return {k: np.ascontiguousarray(v).tobytes() for k, v in out.items()}


def test_same_seed_gives_bit_identical_results_and_another_seed_differs():
    sc = with_overrides(load_scenario(SCENARIO_DIR / "noisy_odometry.toml"), duration=SEEDED_RUN_S)
    first, second = (_arrays(Runner(sc).run()) for _ in range(2))
    assert first.keys() == second.keys()
    for name in first:
        assert first[name] == second[name], name
    other = _arrays(Runner(with_overrides(sc, seed=sc.seed + 1)).run())
    for name in ("P_step", "ctrl", "base_pose", "telemetry.rho_B", "telemetry.v_B"):
        assert other[name] != first[name], name
    # Runner's seed argument overrides the scenario's the same way.
    assert _arrays(Runner(sc, seed=sc.seed + 1).run())["P_step"] == other["P_step"]


# --- the paper's Figure 4 quantities -------------------------------------------------------------


@pytest.mark.parametrize("stem", ["start_offset", "u_turn"])
def test_result_carries_the_figure_4_quantities(stem):
    """Figure 4: rho_A and rho_B (top), the shoulder-wrist distance against [P_min, P_max] (middle), the
    projected distance against the projected bounds (bottom); and rho_r against [R_min, R_max]."""
    sc, runner, r = _run(stem)
    n = r.t.size
    tm = r.telemetry
    assert set(runner.parts.controller.telemetry_fields) == set(tm)
    for name in ("rho_A", "rho_B", "rho_r", "R_min", "R_max"):
        assert tm[name].shape == (n,) and np.all(np.isfinite(tm[name])), name
    np.testing.assert_allclose(tm["R_min"], sc.gains.R_min, rtol=1e-7)  # telemetry is float32
    np.testing.assert_allclose(tm["R_max"], sc.gains.R_max, rtol=1e-7)
    assert (r.P_min, r.P_max) == (sc.workspace.P_min, sc.workspace.P_max)
    shell = wsp.dextrous_shell(runner.parts.robot.geometry)
    assert r.shell_P_min < r.P_min < r.P_max < r.shell_P_max
    assert (r.shell_P_min, r.shell_P_max) == (shell.P_min, shell.P_max)
    # P_step[k * steps_per_tick] is the state at t[k]: the distance from the shoulder (above the base pose)
    # to the wrist the controller computed from the same (noise-free) measurement.
    k = sc.rates.steps_per_tick
    shoulder = np.c_[r.base_pose[:, :2], np.full(n, runner.parts.robot.geometry.shoulder_height_m)]
    wrist_fk = np.c_[tm["x_A"], tm["y_A"], tm["z_A"]]
    np.testing.assert_allclose(r.P_step[:n * k:k], np.linalg.norm(wrist_fk - shoulder, axis=1), atol=F32_POS_TOL_M)
    np.testing.assert_allclose(r.horizontal_step[:n * k:k], np.linalg.norm((wrist_fk - shoulder)[:, :2], axis=1),
                               atol=F32_POS_TOL_M)
    projected = r.projected_distance()
    assert projected.shape == (n,) and np.all(np.isfinite(projected))
    # Inside [P_min, P_max] at every step means inside the projected bounds at every tick.
    lo, hi = r.projected_bounds()
    assert np.all(np.isfinite(lo) & np.isfinite(hi))
    assert np.all((lo <= projected + F32_TOL_M) & (projected <= hi + F32_TOL_M))
    dz = r.wrist[:, 2] - r.shoulder_height
    np.testing.assert_allclose(hi, np.sqrt(r.P_max**2 - dz**2), rtol=1e-12)
    np.testing.assert_allclose(lo, np.sqrt(np.maximum(r.shoulder_radius**2, r.P_min**2 - dz**2)), rtol=1e-12)
    # rho_A and rho_B are the telemetry's own errors: the measured (here exact) wrist and base to their references.
    np.testing.assert_allclose(tm["rho_A"], np.hypot(tm["x_Ad"] - tm["x_A"], tm["y_Ad"] - tm["y_A"]), atol=F32_POS_TOL_M)
    np.testing.assert_allclose(tm["rho_B"], np.hypot(tm["x_Bd"] - r.base_pose[:, 0], tm["y_Bd"] - r.base_pose[:, 1]),
                               atol=F32_POS_TOL_M)
    # The guarded controller brings the reference points' separation into [R_min, R_max] after the start.
    settled = r.t > 5.0
    assert np.all((tm["rho_r"][settled] >= sc.gains.R_min) & (tm["rho_r"][settled] <= sc.gains.R_max))


def _get(summary: dict, dotted: str):
    for key in dotted.split("."):
        summary = summary[key]
    return summary


def test_summary_has_the_design_keys_and_agrees_with_the_result(tmp_path):
    sc, _, r = _run("base_stuck")
    s = r.summary()
    for key in DESIGN_SUMMARY_KEYS:
        _get(s, key)  # KeyError names the missing key
    assert (s["scenario"], s["controller"], s["ik"], s["seed"]) == ("base_stuck", "guarded", "analytic", sc.seed)
    assert s["physics_steps"] == r.P_step.size
    assert s["sim_time_s"] == pytest.approx(r.t_step[-1])
    assert s["sim_time_s"] == pytest.approx((r.P_step.size - 1) * sc.rates.sim_dt)
    ws = s["workspace"]
    assert ws["violations"] == r.violations == 0
    assert (ws["P_min_m"], ws["P_max_m"]) == (sc.workspace.P_min, sc.workspace.P_max)
    assert ws["min_margin_m"] == pytest.approx(min(np.min(r.P_step) - r.P_min, r.P_max - np.max(r.P_step)))
    assert ws["min_margin_m"] > 0.0
    assert s["tracking"]["max_rho_A_m"] == np.max(r.telemetry["rho_A"])
    assert s["tracking"]["max_rho_B_m"] == np.max(r.telemetry["rho_B"])
    assert s["progress"]["fraction"] == 1.0 and s["progress"]["completed"] is True
    assert s["wall_time_s"] > 0.0
    # Strict JSON (no NaN) for a completed run, written atomically and read back unchanged.
    out = tmp_path / "summary.json"
    write_json_atomic(str(out), s)
    assert json.loads(out.read_text()) == json.loads(json.dumps(s, allow_nan=False))
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_summary_counts_violations_of_a_failing_run():
    """The summary of the paper's controller on base_stuck reports its violations (DESIGN: CI fails on them)."""
    sc = with_overrides(load_scenario(SCENARIO_DIR / "base_stuck.toml"), duration=20.0)
    r = Runner(sc, controller="paper").run()
    s = r.summary()
    bad = int(np.count_nonzero((r.P_step < r.P_min) | (r.P_step > r.P_max)))
    assert s["workspace"]["violations"] == r.violations == bad > 0
    assert s["workspace"]["min_margin_m"] < 0.0
    assert s["progress"]["completed"] is False and 0.0 < s["progress"]["fraction"] < 1.0
    assert math.isclose(s["workspace"]["max_distance_m"], float(np.max(r.P_step)), rel_tol=1e-7)  # exact vs float32


def test_per_tick_wrist_is_the_state_at_the_tick_time():
    sc = with_overrides(load_scenario(SCENARIO_DIR / "line.toml"), duration=3.0)
    r = Runner(sc).run()
    tm = r.telemetry
    np.testing.assert_allclose(r.wrist, np.c_[tm["x_A"], tm["y_A"], tm["z_A"]], atol=F32_POS_TOL_M)
    k = sc.rates.steps_per_tick
    np.testing.assert_allclose(r.projected_distance(), r.horizontal_step[:r.t.size * k:k], atol=F32_TOL_M)
