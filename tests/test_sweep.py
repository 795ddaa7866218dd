"""`mmsim sweep`: reproducible draws, their effect on the scenario, a 50-trial sweep that must never
violate the workspace, the same rows in-process, in a process pool and on Ray, and the command line."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from mmsim.cli import main
from mmsim.errors import MmsimError, UsageError
from mmsim.scenario.types import ActuatorWeakness, BaseHold, Obstacle, OdometryNoise, Push
from mmsim.scenario.loader import load_scenario, parse_scenario
from mmsim.cli.sweep_command import TABLE_ALL, WORST_SHOWN, format_table
from mmsim.output.verdict import Verdict
from mmsim.sweep import Trial, aggregate, apply_trial, draw_trials, run_trials

from conftest import SEED

ROOT = Path(__file__).resolve().parent.parent
BASE_STUCK = ROOT / "scenarios" / "base_stuck.toml"
N_SWEEP = 50
# base_stuck's hold is drawn to end by 10 + 6 + 8 * 2 = 32 s at the latest; 40 s covers it and 8 s after
# the release, when the base catches up with its reference.
SWEEP_DURATION_S = 40.0

EVERYTHING = """
name = "everything"
duration = 30.0

[path]
type = "line"
start = [0.55, -0.15, 0.95]
end = [4.55, -0.15, 0.95]

[start]
base = [0.1, 0.2, 30.0]
arm_deg = [0.0, 10.0, -170.0, 0.0, -20.0, 0.0]

[[disturbances]]
type = "base_hold"
start = 5.0
end = 7.0

[[disturbances]]
type = "push"
start = 12.0
end = 12.5
body = "link3"
force = [0.0, 20.0, 0.0]

[[disturbances]]
type = "odometry_noise"
start = 0.0
end = 40.0
sigma_xy = 0.002
sigma_yaw_deg = 0.2
bias = [0.01, 0.0, 1.0]

[[disturbances]]
type = "actuator_weakness"
start = 20.0
end = 25.0
joint = "j2"
fraction = 0.5

[[obstacles]]
name = "crate"
center = [2.0, 2.5, 0.3]
half_size = [0.3, 0.3, 0.3]

[[obstacles]]
name = "cart"
center = [3.0, -2.5, 0.3]
half_size = [0.3, 0.3, 0.3]
start = 5.0
end = 15.0

[[obstacles]]
name = "door"
center = [-3.0, 2.5, 0.3]
half_size = [0.3, 0.3, 0.3]
start = 10.0

[sweep]
base_offset_xy = 0.2
base_offset_yaw_deg = 15.0
disturbance_shift = 3.0
disturbance_duration_scale = [0.5, 1.5]
disturbance_magnitude_scale = [0.5, 3.0]
"""


@pytest.fixture(scope="module")
def everything():
    return parse_scenario(EVERYTHING, "everything.toml")


@pytest.fixture(scope="module")
def base_stuck():
    return load_scenario(BASE_STUCK)


def _without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


# --- draws --------------------------------------------------------------------------------------


def test_draws_are_reproducible_and_trial_k_does_not_depend_on_n(everything):
    trials = draw_trials(everything, 20, SEED)
    assert trials == draw_trials(everything, 20, SEED)
    assert draw_trials(everything, 5, SEED) == trials[:5]
    assert draw_trials(everything, 50, SEED)[:20] == trials
    assert [t.index for t in trials] == list(range(20))
    assert len({t.seed for t in trials}) == 20 and len({t.base_offset for t in trials}) == 20
    other = draw_trials(everything, 20, SEED + 1)
    assert all(a.seed != b.seed and a.base_offset != b.base_offset for a, b in zip(trials, other))


def test_drawn_values_lie_in_the_declared_ranges(everything):
    sw = everything.sweep
    for t in draw_trials(everything, 200, SEED):
        assert 0 <= t.seed < 2**31
        assert all(abs(d) <= sw.base_offset_xy for d in t.base_offset[:2])
        assert abs(t.base_offset[2]) <= sw.base_offset_yaw
        # disturbances (4), then obstacles: crate (always there), cart (timed), door (from 10 s on)
        assert len(t.window_shift) == len(t.window_scale) == 7 and len(t.magnitude_scale) == 4
        assert t.window_shift[4] is None and t.window_scale[4] is None and t.window_scale[6] is None
        assert all(abs(s) <= sw.disturbance_shift for s in t.window_shift if s is not None)
        lo, hi = sw.disturbance_duration_scale
        assert all(lo <= k <= hi for k in t.window_scale if k is not None)
        assert t.magnitude_scale[0] is None  # a base hold has no magnitude
        lo, hi = sw.disturbance_magnitude_scale
        assert all(lo <= m <= hi for m in t.magnitude_scale[1:])
    trials = draw_trials(everything, 200, SEED)
    # the ranges are used, not only respected
    assert max(abs(t.base_offset[0]) for t in trials) > 0.9 * sw.base_offset_xy
    assert max(t.magnitude_scale[1] for t in trials) > 2.5


def test_no_ranges_draw_no_perturbation_but_distinct_seeds():
    sc = load_scenario(ROOT / "scenarios" / "line.toml")
    trials = draw_trials(sc, 10, SEED)
    assert all(t.base_offset == (0.0, 0.0, 0.0) for t in trials)
    assert len({t.seed for t in trials}) == 10
    assert apply_trial(sc, trials[0]).start.base_pose == sc.start.base_pose


def test_apply_trial_moves_the_base_and_every_window_as_given(everything):
    trial = Trial(index=3, seed=1234, base_offset=(0.1, -0.05, 0.2),
                  window_shift=(-20.0, 1.0, 0.5, -0.5, None, 2.0, -3.0),
                  window_scale=(0.01, 2.0, 0.5, 1.0, None, 0.5, None),
                  magnitude_scale=(None, 1.5, 2.0, 3.0))
    sc = apply_trial(everything, trial)
    assert sc.seed == 1234
    x, y, yaw = everything.start.base_pose
    assert sc.start.base_pose == pytest.approx((x + 0.1, y - 0.05, yaw + 0.2))
    assert sc.start.arm_q == everything.start.arm_q  # the arm's joint angles are kept
    assert sc.start.base_reference == (x, y)  # the reference stays where the base was
    hold, push, noise, weak = sc.disturbances
    assert hold == BaseHold(0.0, 0.1)  # clamped at t = 0, at least 0.1 s long
    assert push == Push(13.0, 14.0, "link3", pytest.approx((0.0, 30.0, 0.0)))
    n0 = everything.disturbances[2]
    assert isinstance(noise, OdometryNoise) and (noise.start, noise.end) == (0.5, 20.5)
    assert noise.sigma_xy == pytest.approx(2 * n0.sigma_xy) and noise.sigma_yaw == pytest.approx(2 * n0.sigma_yaw)
    assert noise.bias == pytest.approx(tuple(2 * b for b in n0.bias))
    assert weak == ActuatorWeakness(19.5, 24.5, "j2", 0.0)  # missing 0.5 * 3 clamped to 1
    crate, cart, door = sc.obstacles
    assert crate == everything.obstacles[0]
    assert (cart.start, cart.end) == (7.0, 12.0)
    assert door.start == 7.0 and door.end == math.inf
    assert isinstance(door, Obstacle) and door.pos == everything.obstacles[2].pos


def test_apply_a_drawn_trial_to_base_stuck(base_stuck):
    (hold0,) = base_stuck.disturbances
    for t in draw_trials(base_stuck, 10, SEED):
        sc = apply_trial(base_stuck, t)
        assert sc.start.base_pose == pytest.approx(t.base_offset)  # base_stuck starts at the origin
        (hold,) = sc.disturbances
        assert hold.start == pytest.approx(max(0.0, hold0.start + t.window_shift[0]))
        assert hold.end - hold.start == pytest.approx(max(0.1, 8.0 * t.window_scale[0]))
        assert dataclasses.replace(sc, start=base_stuck.start, disturbances=base_stuck.disturbances,
                                   seed=base_stuck.seed) == base_stuck


def test_a_trial_of_another_scenario_is_refused(everything, base_stuck):
    with pytest.raises(UsageError, match="drawn for another scenario"):
        apply_trial(everything, draw_trials(base_stuck, 1, SEED)[0])


def test_actuator_weakness_never_amplifies(everything):
    weak = everything
    trial = Trial(0, 1, (0.0, 0.0, 0.0), (0.0,) * 4 + (None, 0.0, 0.0), (1.0,) * 4 + (None, 1.0, None),
                  (None, 1.0, 1.0, 0.0))
    assert apply_trial(weak, trial).disturbances[3].fraction == 1.0  # nothing missing
    assert apply_trial(weak, dataclasses.replace(trial, magnitude_scale=(None, 1.0, 1.0, 1.0))).disturbances[3] \
        == weak.disturbances[3]


# --- running --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sweep_run(base_stuck) -> tuple[list[dict], list[tuple[int, int]]]:
    """N_SWEEP trials of base_stuck, guarded, in a pool of two worker processes: rows, progress calls."""
    calls = []
    rows = run_trials(base_stuck, draw_trials(base_stuck, N_SWEEP, SEED), duration=SWEEP_DURATION_S,
                      workers=2, progress=lambda done, total: calls.append((done, total)))
    return rows, calls


@pytest.fixture(scope="module")
def sweep_rows(sweep_run) -> list[dict]:
    return sweep_run[0]


def test_a_sweep_of_base_stuck_never_leaves_the_workspace(sweep_run):
    sweep_rows, calls = sweep_run
    assert calls == [(k, N_SWEEP) for k in range(1, N_SWEEP + 1)]
    assert [r["index"] for r in sweep_rows] == list(range(N_SWEEP))
    out_of_time = {"status": "incomplete", "reason": "the path was not finished by the end of the run"}

    def cut_short(v):  # the sweep's duration cuts a trial short: the only way one may end not ok
        return v["status"] == "incomplete" and v["reason"].startswith(out_of_time["reason"]) and v["at_s"] == 40.0

    bad = [(r["index"], r["violations"], r["min_margin_m"], r["verdict"]) for r in sweep_rows
           if r["violations"] or not (r["verdict"]["status"] == "ok" or cut_short(r["verdict"]))
           or not r["min_margin_m"] > 0.0]
    assert not bad, f"(trial, violating steps, min margin [m], verdict): {bad}"
    assert all(r["sim_time_s"] == pytest.approx(SWEEP_DURATION_S, abs=0.011) or r["completed"] for r in sweep_rows)
    holds = [tuple(r["windows_s"][0]) for r in sweep_rows]
    assert len(set(holds)) == N_SWEEP and max(b - a for a, b in holds) > 12.0  # the holds did vary
    json.dumps(sweep_rows, allow_nan=False)  # strict JSON


def test_process_pool_gives_the_in_process_rows(base_stuck, sweep_rows):
    trials = draw_trials(base_stuck, 6, SEED)  # the first 6 of the sweep's trials
    rows = run_trials(base_stuck, trials, duration=SWEEP_DURATION_S, workers=1)
    assert _without_wall_time(rows) == _without_wall_time(sweep_rows[:6])


@pytest.fixture(scope="module")
def ray():
    """Ray, or a skip when it is not importable (before the sweep fixture runs, in this scope's order)."""
    return pytest.importorskip("ray")


def test_ray_gives_the_process_pool_rows(ray, base_stuck, sweep_rows):
    trials = draw_trials(base_stuck, 4, SEED)
    calls = []
    rows = run_trials(base_stuck, trials, duration=SWEEP_DURATION_S, workers=2, ray_address="",
                      progress=lambda done, total: calls.append(done))
    assert not ray.is_initialized()  # the runtime it started is shut down
    assert calls == [1, 2, 3, 4]
    assert _without_wall_time(rows) == _without_wall_time(sweep_rows[:4])


def test_without_ray_the_error_says_what_to_install(base_stuck, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(MmsimError, match=r"pip install 'mmsim-xr4000\[cluster\]'"):
        run_trials(base_stuck, draw_trials(base_stuck, 1, SEED), ray_address="")


def _row(index: int, violations: int = 0, margin: float = 0.1, completed: bool = True, fault=None) -> dict:
    if violations:
        verdict = Verdict("violated", "the wrist left the workspace", 1.0)
    elif fault:
        verdict = Verdict("fault", fault, 1.0)
    else:
        verdict = Verdict("ok", None, None) if completed else Verdict("incomplete", "not finished", 1.0)
    return {"index": index, "seed": index, "base_dx_m": 0.0, "base_dy_m": 0.0, "base_dyaw_deg": 0.0,
            "violations": violations, "min_margin_m": margin, "completed": completed, "progress_fraction": 1.0,
            "max_rho_A_m": 0.1, "max_rho_B_m": 0.1, "max_path_error_m": 0.01, "sim_time_s": 1.0,
            "verdict": verdict.as_dict()}


def _exit(rows) -> int:
    return Verdict(**aggregate(rows)["verdict"]).exit_status


def test_exit_status_ranks_violations_then_faults_then_incomplete():
    assert _exit([_row(0), _row(1)]) == 0
    assert _exit([_row(0), _row(1, completed=False)]) == 1
    assert _exit([_row(0, completed=False, fault="boom"), _row(1, completed=False)]) == 3
    assert _exit([_row(0, completed=False, fault="boom"), _row(1, violations=5, margin=-0.01)]) == 1


def test_a_long_table_shows_the_worst_trials_first():
    rows = [_row(k, margin=0.1 + 0.001 * k) for k in range(30)]
    rows[17] = _row(17, violations=3, margin=-0.02)
    rows[23] = _row(23, margin=0.05)
    lines = format_table(rows)
    assert len(lines) == 2 + WORST_SHOWN and lines[0].startswith(f"the {WORST_SHOWN} worst of 30")
    assert [int(ln.split()[0]) for ln in lines[2:5]] == [17, 23, 0]
    assert len(format_table(rows[:TABLE_ALL])) == 1 + TABLE_ALL


# --- the command line -----------------------------------------------------------------------------


def test_cli_sweep_writes_the_table(tmp_path, capsys):
    out = tmp_path / "trials.json"
    code = main(["sweep", str(BASE_STUCK), "--trials", "3", "--workers", "2", "--seed", str(SEED), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    table = json.loads(out.read_text())
    assert (table["scenario"], table["controller"], table["ik"], table["seed"], table["n_trials"]) == \
        ("base_stuck", "guarded", "analytic", SEED, 3)
    assert table["aggregate"]["violating_trials"] == 0 and table["aggregate"]["completed_trials"] == 3
    assert table["aggregate"]["min_margin_m"] == min(r["min_margin_m"] for r in table["trials"])
    assert [r["index"] for r in table["trials"]] == [0, 1, 2]
    assert table["windows"] == ["disturbances[0] base_hold"] and table["exit_status"] == 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]  # written atomically
    lines = printed.splitlines()
    assert lines[0].startswith("trial") and len(lines) == 5 and "3 trials, 0 violating" in lines[-1]
    assert table["aggregate"]["verdict"] == {"status": "ok", "reason": None, "at_s": None}


def test_cli_sweep_of_the_paper_controller_violates(tmp_path, capsys):
    out = tmp_path / "trials.json"
    code = main(["sweep", str(BASE_STUCK), "--trials", "2", "--workers", "1", "--controller", "paper",
                 "--duration", "30", "--out", str(out)])
    assert code == 1
    table = json.loads(out.read_text())
    assert table["aggregate"]["violating_trials"] == 2 and table["aggregate"]["min_margin_m"] < 0
    printed = capsys.readouterr()
    assert "VIOLATED" in printed.out and "the wrist left the workspace at t =" in printed.out
    assert printed.err.splitlines()[-1].startswith("mmsim: 2 of 2 trials failed; worst: violated: the wrist left")


def test_cli_sweep_exit_3_for_a_fault(tmp_path):
    from test_verdicts import NAN_AFTER_1_S

    module = tmp_path / "nan_after.py"
    module.write_text(NAN_AFTER_1_S)
    path = ROOT / "scenarios" / "line.toml"
    out = tmp_path / "trials.json"
    assert main(["sweep", str(path), "--trials", "1", "--workers", "1", "--duration", "3", "--out", str(out),
                 "--controller", f"{module}:NaNAfter1s"]) == 3
    (row,) = json.loads(out.read_text())["trials"]
    assert row["verdict"]["status"] == "fault" and "simulation fault at t = 1.0" in row["verdict"]["reason"]
    assert row["violations"] == 0


def test_cli_sweep_bad_input_exits_2(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml"), "--trials", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope.toml" in err and "file not found" in err
    assert main(["sweep", str(BASE_STUCK), "--trials", "2", "--out", str(tmp_path / "no" / "t.json")]) == 2


def test_cli_sweep_in_a_subprocess_notes_missing_ranges_and_draws_no_progress_bar():
    """`python -m mmsim` as the main module of the worker pool; stderr a pipe, not a terminal."""
    proc = subprocess.run([sys.executable, "-m", "mmsim", "sweep", str(ROOT / "scenarios" / "line.toml"),
                           "--trials", "2", "--workers", "2", "--duration", "2"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 1, proc.stderr  # the path is not completed in 2 s
    assert "declares no [sweep] ranges" in proc.stderr and "\r" not in proc.stderr
    assert len(proc.stdout.splitlines()) == 4 + 2  # the table, the totals, a reason per failed trial
    assert proc.stderr.splitlines()[-1].startswith("mmsim: 2 of 2 trials failed; worst: incomplete:")
