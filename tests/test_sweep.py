"""`mmsim sweep`: reproducible draws, their effect on the scenario, a 50-trial sweep that must never
violate the workspace, the same rows in-process, in a process pool and on Ray, and the command line."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mmsim.cli import main
from mmsim.errors import MmsimError, UsageError
from mmsim.scenario.types import ActuatorWeakness, BaseHold, Obstacle, OdometryNoise, Push
from mmsim.scenario.loader import load_scenario, parse_scenario, read_scenario
from mmsim.cli.sweep_command import TABLE_ALL, WORST_SHOWN, format_table
from mmsim.output.verdict import Verdict
from mmsim.scenario.parameters import SWEPT
from mmsim.sim.runner import Runner
from mmsim.sweep import Trial, aggregate, apply_trial, draw_trials, run_trials

from conftest import SEED

ROOT = Path(__file__).resolve().parent.parent
BASE_STUCK = ROOT / "scenarios" / "base_stuck.toml"
N_SWEEP = 20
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


def test_trials_that_move_an_obstacles_window_share_one_compiled_scene():
    """The cart's window is shifted and stretched trial by trial; the scene it is compiled into is the same."""
    from mmsim.sim.assembly import _compiled_scene

    text = (ROOT / "scenarios" / "obstacle_stuck.toml").read_text() + \
        "\n[sweep]\ndisturbance_shift = 2.0\ndisturbance_duration_scale = [0.5, 1.5]\n"
    sc = parse_scenario(text, "obstacle_sweep.toml")
    trials = draw_trials(sc, 3, SEED)
    assert len({apply_trial(sc, t).obstacles for t in trials}) == 3  # three windows
    _compiled_scene.cache_clear()
    rows = run_trials(sc, trials, duration=0.5, workers=1)
    assert [r["verdict"]["status"] for r in rows] == ["incomplete"] * 3  # all three ran
    assert _compiled_scene.cache_info().misses == 1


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


# --- sweeps over the controller and the task ------------------------------------------------------

# What draw_trials drew before [sweep.gains], ctrl_dt and path_scale existed (the code of that time, seeds 0
# and 7): old sweeps must reproduce, trial for trial.
BEFORE_EVERYTHING_SEED_0 = [
    Trial(0, 1722792823, (-0.07346513904580076, 0.08893703545993015, -0.19603376605522269),
          (-0.46214182491017963, 1.9135022184310744, 2.1280544213403747, 2.5277491864129926, None,
           -0.3386570794914876, -1.7989922807355467),
          (1.1480380975872828, 0.7686967205884168, 0.589974095648579, 0.6166438602320764, None, 0.9664679327573252,
           None),
          (None, 2.1981183921677454, 2.777163020386831, 1.7718738982494666)),
    Trial(2, 1409566257, (-0.16651022057395004, 0.04704611655304708, 0.10620551167133307),
          (-1.5230450907247928, 2.6858565704300608, -2.9648517746718963, 2.66219028935338, None, 1.793369221961548,
           -0.6084307458356957),
          (0.9869796046952206, 0.8410327007976773, 0.8621459448807814, 1.2270419259806982, None, 0.5297769929111151,
           None),
          (None, 1.2162049829934793, 2.626872338144998, 1.2299694879851844)),
]
BEFORE_BASE_STUCK_SEED_7 = [
    Trial(0, 655775176, (-0.08938122334871919, 0.01827022348597933, 0.12874426231203354), (2.752076002514956,),
          (0.5460319040070458,), (None,)),
    Trial(1, 1463287113, (-0.08809163866569157, -0.055462212001806836, -0.12791832168197417), (-4.866170647153642,),
          (0.9128029718958451,), (None,)),
    Trial(2, 851770634, (-0.002644345407121912, -0.09314720428144217, 0.06217955829831723), (1.714269428593897,),
          (0.3702962097035176,), (None,)),
]
STUDY = """
ctrl_dt = [0.004, 0.02]
path_scale = [0.8, 1.25]

[sweep.gains]
gamma = [1.0, 4.0]
k_B = [1.0, 4.0]
k_A = [2.0, 8.0]
alpha_A = [1.0, 4.0]
alpha_B = [1.0, 4.0]
mu_A = [10.0, 40.0]
mu_B = [1.0, 4.0]
v_A0 = [0.1, 0.2]
v_B0 = [0.1, 0.2]
R_center = [0.5, 0.56]
R_width = [0.1, 0.16]
"""


def _with_sweep(text: str, extra: str, name: str = "study.toml"):
    """The scenario text with `extra` added to its [sweep] table (sub-tables after it)."""
    i = extra.find("[sweep.")
    keys, tables = (extra, "") if i < 0 else (extra[:i], extra[i:])
    return parse_scenario(text.replace("[sweep]\n", "[sweep]\n" + keys, 1) + "\n" + tables, name)


@pytest.fixture(scope="module")
def study():
    """EVERYTHING with every controller and task parameter swept as well."""
    return _with_sweep(EVERYTHING, STUDY)


def _old_fields(t: Trial) -> Trial:
    return dataclasses.replace(t, parameters=())


def test_old_sweeps_draw_what_they_drew_before_and_the_new_ranges_change_none_of_it(everything, study):
    assert draw_trials(everything, 3, 0)[0::2] == BEFORE_EVERYTHING_SEED_0
    assert draw_trials(read_scenario(BASE_STUCK), 3, 7) == BEFORE_BASE_STUCK_SEED_7
    # sweeping every parameter as well leaves the offsets, windows, magnitudes and seeds as they were
    assert [_old_fields(t) for t in draw_trials(study, 3, 0)[0::2]] == BEFORE_EVERYTHING_SEED_0
    stuck = _with_sweep(BASE_STUCK.read_text(), "[sweep.gains]\nk_A = [2.0, 8.0]\n")
    assert [_old_fields(t) for t in draw_trials(stuck, 3, 7)] == BEFORE_BASE_STUCK_SEED_7


def test_parameters_are_drawn_in_their_ranges_and_trial_k_does_not_depend_on_n(study):
    ranges = {name: (lo, hi) for name, lo, hi in study.sweep.parameters}
    assert list(ranges) == [n for n in SWEPT if n != "k_O"]  # all but the tool task's, in SWEPT's order
    trials = draw_trials(study, 200, SEED)
    assert draw_trials(study, 7, SEED) == trials[:7] and draw_trials(study, 300, SEED)[:200] == trials
    for name, (lo, hi) in ranges.items():
        values = np.array([t.values[name] for t in trials])
        assert lo <= values.min() and values.max() <= hi, name
        assert values.min() < lo + 0.1 * (hi - lo) and values.max() > hi - 0.1 * (hi - lo), name  # the range is used


def test_each_parameter_has_a_stream_of_its_own(everything, study):
    """A parameter's draws depend neither on which others are swept nor on the disturbances, and are
    independent of the other draws."""
    trials = draw_trials(study, 400, SEED)
    k_A = [t.values["k_A"] for t in trials]
    alone = _with_sweep(EVERYTHING, "[sweep.gains]\nk_A = [2.0, 8.0]\n")
    assert [t.values["k_A"] for t in draw_trials(alone, 400, SEED)] == k_A
    no_disturbances = dataclasses.replace(alone, disturbances=(), obstacles=())
    assert [t.values["k_A"] for t in draw_trials(no_disturbances, 400, SEED)] == k_A
    columns = {name: [t.values[name] for t in trials] for name in SWEPT if name not in ("ctrl_dt", "k_O")}
    columns.update(dx=[t.base_offset[0] for t in trials], shift=[t.window_shift[0] for t in trials])
    corr = np.corrcoef(np.array(list(columns.values())))
    off_diagonal = np.abs(corr[~np.eye(len(columns), dtype=bool)])
    worst = dict(zip(columns, np.round(np.abs(corr - np.eye(len(columns))).max(1), 2)))
    assert off_diagonal.max() < 0.25, worst  # 5 standard deviations of the correlation of 400 independent pairs


def test_ctrl_dt_is_drawn_among_the_whole_multiples_of_sim_dt():
    sc = parse_scenario(EVERYTHING.replace("[path]", "[rates]\nsim_dt = 0.002\nlog_dt = 0.05\n\n[path]")
                        .replace("[sweep]\n", "[sweep]\nctrl_dt = [0.005, 0.013]\n"), "dt.toml")
    drawn = [t.values["ctrl_dt"] for t in draw_trials(sc, 400, SEED)]
    steps = [round(dt / 0.002) for dt in drawn]
    assert all(dt == n * 0.002 for dt, n in zip(drawn, steps))  # exactly n sim_dt, as the loader wants
    counts = {n: steps.count(n) for n in set(steps)}
    assert set(counts) == {3, 4, 5, 6}  # 6, 8, 10, 12 ms: every multiple in [5, 13] ms, no other
    assert min(counts.values()) > 400 / 4 * 0.6  # each about equally often (4.6 standard deviations)


def test_apply_trial_puts_the_drawn_parameters_in(everything):
    values = {"gamma": 3.0, "k_B": 1.5, "k_A": 6.0, "alpha_A": 1.2, "alpha_B": 3.5, "mu_A": 30.0, "mu_B": 1.5,
              "v_A0": 0.12, "v_B0": 0.18, "R_center": 0.53, "R_width": 0.12, "ctrl_dt": 0.025, "path_scale": 1.2}
    base = draw_trials(everything, 1, SEED)[0]
    sc = apply_trial(everything, dataclasses.replace(base, parameters=tuple(values.items())))
    g = sc.gains
    for name in ("gamma", "k_B", "k_A", "alpha_A", "alpha_B", "mu_A", "mu_B", "v_A0", "v_B0"):
        assert getattr(g, name) == values[name], name
    assert (g.R_min, g.R_max) == pytest.approx((0.53 - 0.06, 0.53 + 0.06))
    assert sc.guard.R_d is None  # the guard's separation follows the band's centre
    assert sc.rates.ctrl_dt == 0.025 and sc.rates.log_dt == 0.025  # log_dt (0.02) rises to the period
    assert sc.rates.sim_dt == everything.rates.sim_dt
    # the path: 1.2 times larger about its start, horizontally; heights, start state, obstacles unchanged
    start, end = np.array(everything.path.start), np.array(everything.path.end)
    assert sc.path.position(0.0) == pytest.approx(start)
    assert sc.path.position(sc.path.s_end) == pytest.approx(np.r_[start[:2] + 1.2 * (end - start)[:2], end[2]])
    assert sc.start == apply_trial(everything, base).start and sc.obstacles == apply_trial(everything, base).obstacles
    # only the band's centre: the file's width stays
    centre_only = apply_trial(everything, dataclasses.replace(base, parameters=(("R_center", 0.52),)))
    width = everything.gains.R_max - everything.gains.R_min
    assert (centre_only.gains.R_min, centre_only.gains.R_max) == pytest.approx((0.52 - width / 2, 0.52 + width / 2))
    assert apply_trial(everything, base).gains == everything.gains  # nothing drawn, nothing changed


def test_a_scaled_path_has_the_derivatives_of_its_positions(everything):
    """Scaled's first and second derivatives against central differences of its own positions, on a curved
    path (a spline with height changes)."""
    from mmsim.paths import Scaled, Spline

    spline = Spline(((0.5, -0.2, 0.9), (1.5, 0.3, 1.0), (2.5, 0.1, 0.95), (3.0, 1.0, 1.05)))
    path, h = Scaled(spline, 0.7), 1e-5
    for s in np.linspace(0.1, spline.s_end - 0.1, 9):
        ev = path.evaluate(s)
        d1 = (path.position(s + h) - path.position(s - h)) / (2 * h)
        d2 = (path.position(s + h) - 2 * path.position(s) + path.position(s - h)) / h**2
        assert ev[1] == pytest.approx(d1, abs=1e-6) and ev[2] == pytest.approx(d2, abs=1e-3)
        assert ev[0][2] == spline.position(s)[2]  # heights kept
        assert np.hypot(*ev[1][:2]) == pytest.approx(0.7 * np.hypot(*spline.first_derivative(s)[:2]))


SWEEP_REJECTIONS = {
    "unknown gain": ("[sweep.gains]\ngama = [1.0, 2.0]\n", "sweep.gains.gama", "did you mean 'gamma'?"),
    "the band by its edges": ("[sweep.gains]\nR_max = [0.6, 0.7]\n", "sweep.gains.R_max", "R_center"),
    "reversed": ("[sweep.gains]\nk_B = [3.0, 2.0]\n", "sweep.gains.k_B", "lo <= hi"),
    "not positive": ("[sweep.gains]\nmu_A = [0.0, 2.0]\n", "sweep.gains.mu_A[0]", "must be > 0"),
    "one number": ("[sweep.gains]\nv_A0 = 0.1\n", "sweep.gains.v_A0", "array of 2 numbers"),
    "no multiple of sim_dt": ("ctrl_dt = [0.0101, 0.0109]\n", "sweep.ctrl_dt", "no whole multiple of rates.sim_dt"),
    "scale not positive": ("path_scale = [-1.0, 1.0]\n", "sweep.path_scale[0]", "must be > 0"),
    "scale reversed": ("path_scale = [1.5, 1.0]\n", "sweep.path_scale", "lo <= hi"),
    "gains not a table": ("gains = 2.0\n", "sweep.gains", "must be a table"),
    "k_O without a tool task": ("[sweep.tool]\nk_O = [1.0, 8.0]\n", "sweep.tool.k_O", "no [tool] table"),
}


@pytest.mark.parametrize("extra, field, words", SWEEP_REJECTIONS.values(), ids=SWEEP_REJECTIONS)
def test_bad_parameter_ranges_name_the_field(extra, field, words):
    from mmsim.errors import ScenarioError

    with pytest.raises(ScenarioError) as info:
        _with_sweep(EVERYTHING, extra)
    assert info.value.field == field and words in info.value.message
    assert str(info.value).startswith("study.toml: ")


INFEASIBLE = """
name = "infeasible"
duration = 30.0

[path]
type = "line"
start = [0.55, -0.15, 0.95]
end = [4.55, -0.15, 0.95]

[guard]
margin = 0.0005

[sweep]
"""


def test_a_drawn_trial_the_loader_would_refuse_is_infeasible_and_the_sweep_goes_on():
    """k_A ctrl_dt >= 1 (the loader's own check), and a ctrl_dt whose guard margin the robot's feasibility
    check refuses: rows with the loader's reason, not run; a feasible trial between them runs."""
    from mmsim.scenario.feasibility import minimum_guard_margin
    from mmsim.model.robot import shipped_robot

    sc = parse_scenario(INFEASIBLE, "infeasible.toml")
    robot = shipped_robot()
    slow = 0.1  # [s] 10 Hz: the 0.5 mm margin is too small there, and large enough at 100 Hz
    assert minimum_guard_margin(robot.geometry, robot.limits, 0.42, slow, 5.0) > 0.0005
    assert minimum_guard_margin(robot.geometry, robot.limits, 0.42, 0.01, 5.0) < 0.0005
    base = draw_trials(sc, 3, SEED)
    trials = [dataclasses.replace(base[0], parameters=(("k_A", 150.0),)),
              dataclasses.replace(base[1], parameters=(("k_A", 5.0),)),
              dataclasses.replace(base[2], parameters=(("ctrl_dt", slow),))]
    rows = run_trials(sc, trials, duration=0.2, workers=1)
    assert [r["verdict"]["status"] for r in rows] == ["infeasible", "incomplete", "infeasible"]
    assert rows[0]["verdict"]["reason"].startswith("gains.k_A: k_A * rates.ctrl_dt must be < 1")
    assert rows[2]["verdict"]["reason"].startswith("guard.margin: 0.0005 m is below")
    assert all("not run" in r["verdict"]["reason"] for r in rows[0::2])
    assert [r["sim_time_s"] for r in rows] == [0.0, pytest.approx(0.2), 0.0]
    assert [r["parameters"] for r in rows] == [{"k_A": 150.0}, {"k_A": 5.0}, {"ctrl_dt": slow}]
    totals = aggregate(rows)
    assert totals["infeasible_trials"] == 2 and totals["verdict"]["status"] == "incomplete"  # precedence kept
    assert _exit(rows[0::2]) == 1  # not run is not ok
    json.dumps(rows, allow_nan=False)


def test_cli_sweep_of_gains_writes_the_drawn_values_in_every_row(tmp_path, capsys):
    path = tmp_path / "gains.toml"
    path.write_text(INFEASIBLE + "\n[sweep.gains]\nk_A = [60.0, 140.0]\nmu_B = [1.0, 3.0]\n")
    out = tmp_path / "trials.json"
    assert main(["sweep", str(path), "--trials", "4", "--workers", "1", "--duration", "0.2", "--out", str(out)]) == 1
    table = json.loads(out.read_text())
    drawn = [t.values for t in draw_trials(load_scenario(path), 4, 0)]
    assert [r["parameters"] for r in table["trials"]] == drawn
    assert table["sweep"]["parameters"] == {"k_A": [60.0, 140.0], "mu_B": [1.0, 3.0]}
    expected = ["infeasible" if d["k_A"] >= 100.0 else "incomplete" for d in drawn]  # k_A * 0.01 s >= 1
    assert [r["verdict"]["status"] for r in table["trials"]] == expected and len(set(expected)) == 2
    assert table["aggregate"]["infeasible_trials"] == expected.count("infeasible")
    printed = capsys.readouterr()
    assert f"{expected.count('infeasible')} infeasible (not run)" in printed.out
    assert "declares no [sweep] ranges" not in printed.err
    header, *lines = printed.out.splitlines()[:5]  # the table: the drawn values before each trial's status
    assert header.split()[-3:] == ["k_A", "mu_B", "status"]
    assert [[float(x) for x in ln.split()[-3:-1]] for ln in lines] == \
        [pytest.approx([d["k_A"], d["mu_B"]], rel=1e-3) for d in drawn]


def test_gamma_sets_the_paper_controllers_lag_and_with_it_the_margin():
    """docs/paper.md section 8: on paper_figures the base lags its reference by the root of eq. (12)'s ODE at
    steady state, gamma rho = S_BA c_B e^(-alpha_B rho) v_B0 with S_BA = 1 + e^(-mu_B) (the planner's) and
    c_B = e^(alpha_B v_B0 / gamma), so a quarter of gamma is about four times the lag and much less margin.
    Two trials of the sweep machinery, gamma = 1 and 4 (the ends of the shipped gains study), 12 s each."""
    sc = load_scenario(ROOT / "scenarios" / "paper_figures.toml")
    g = sc.gains
    base = dataclasses.replace(draw_trials(sc, 1, SEED)[0], parameters=())
    rows = run_trials(sc, [dataclasses.replace(base, index=k, parameters=(("gamma", gamma),))
                           for k, gamma in enumerate((1.0, 4.0))], controller="paper", duration=12.0, workers=1)

    def lag(gamma):  # the fixed point of rho = S_BA c_B e^(-alpha_B rho) v_B0 / gamma
        rho = 0.0
        for _ in range(100):
            rho = (1 + math.exp(-g.mu_B)) * math.exp(g.alpha_B * g.v_B0 / gamma - g.alpha_B * rho) * g.v_B0 / gamma
        return rho

    slow, fast = rows
    assert slow["max_rho_B_m"] == pytest.approx(lag(1.0), rel=0.05)  # 0.165 m
    assert fast["max_rho_B_m"] == pytest.approx(lag(4.0), rel=0.10)  # 0.042 m (the transient adds a little)
    assert slow["min_margin_m"] < fast["min_margin_m"] - 0.05 and slow["violations"] == fast["violations"] == 0


@pytest.mark.parametrize("name", ["table_wipe", "roll_keyframes"])
def test_a_tool_tasks_path_scale_scales_the_tool_points_path_for_the_coordination_and_the_orientation_alike(name):
    """With a tool task, path_scale scales the tool point's path about its start (the orientation kept, or
    following the scaled path); the scenario's path and the task's path are the one new wrist path."""
    from mmsim.scenario.parameters import with_parameters

    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scaled = with_parameters(sc, {"path_scale": 1.2})
    assert scaled.path is scaled.tool.path  # one path for the coordination and the orientation law
    tool0, tool1 = sc.tool.path.tool, scaled.tool.path.tool
    start = np.array(tool0.position(0.0))
    for s in np.linspace(0.0, tool0.s_end, 7):
        p0, p1 = np.array(tool0.position(s)), np.array(tool1.position(s))
        assert p1 == pytest.approx(np.r_[start[:2] + 1.2 * (p0 - start)[:2], p0[2]], abs=1e-12)
        R = scaled.tool.path.rotation(s)
        wrist = np.array(scaled.path.position(s))
        assert wrist == pytest.approx(p1 - R @ np.array(scaled.tool.path.offset), abs=1e-12)
    assert np.allclose(scaled.tool.path.tool.third_derivative(1.0),
                       np.array(tool0.third_derivative(1.0)) * (1.2, 1.2, 1.0))
    Runner(scaled, controller="guarded").run(0.5)  # accepted and runs


def test_a_tool_task_trial_reports_its_orientation_error_and_the_sweep_its_worst():
    """A sweep of a tool scenario: each row has the run's own largest orientation error [deg], the totals the
    worst of them; a scenario without a tool task has none (null)."""
    from mmsim.sweep import run_trial

    sc = load_scenario("wall_seam")
    rows = [run_trial(sc, t, duration=1.5) for t in draw_trials(sc, 2, SEED)]
    for row, t in zip(rows, draw_trials(sc, 2, SEED)):
        want = Runner(apply_trial(sc, t), controller="guarded").run(1.5).summary()["tracking"]
        assert row["max_orientation_error_deg"] == want["max_orientation_error_deg"] > 0.0
    assert aggregate(rows)["worst_max_orientation_error_deg"] == max(r["max_orientation_error_deg"] for r in rows)
    line = load_scenario("line")
    plain = run_trial(line, draw_trials(line, 1, SEED)[0], duration=0.2)
    assert plain["max_orientation_error_deg"] is None and aggregate([plain])["worst_max_orientation_error_deg"] is None


TOOL_SWEEP = "[sweep.tool]\nk_O = [1.0, 20.0]\n"


def test_a_tool_tasks_orientation_gain_is_drawn_on_a_stream_of_its_own():
    """[sweep.tool] k_O: drawn in its range, put into the tool task the controller follows, on its own stream
    (the other draws as without it), and its range checked like the others'."""
    from mmsim.errors import ScenarioError
    from mmsim.scenario.parameters import with_parameters

    text = (ROOT / "scenarios" / "wall_seam.toml").read_text()
    plain = parse_scenario(text, "wall_seam.toml")
    swept = parse_scenario(text + "\n" + TOOL_SWEEP, "wall_seam.toml")
    assert swept.sweep.parameters == (("k_O", 1.0, 20.0),)
    trials = draw_trials(swept, 300, SEED)
    k_O = np.array([t.values["k_O"] for t in trials])
    assert 1.0 <= k_O.min() < 2.9 and 18.1 < k_O.max() <= 20.0
    assert [dataclasses.replace(t, parameters=()) for t in trials] == draw_trials(plain, 300, SEED)
    assert apply_trial(swept, trials[0]).tool.k_O == trials[0].values["k_O"]
    assert with_parameters(swept, {"k_O": 7.5}).tool.path is swept.tool.path
    for extra, field in (("[sweep.tool]\nk_O = [3.0, 2.0]\n", "sweep.tool.k_O"),
                         ("[sweep.tool]\nk_A = [1.0, 2.0]\n", "sweep.tool.k_A")):
        with pytest.raises(ScenarioError) as info:
            parse_scenario(text + "\n" + extra, "wall_seam.toml")
        assert info.value.field == field


def test_a_drawn_orientation_gain_too_fast_for_the_control_period_is_infeasible():
    """k_O ctrl_dt >= 1 (the [tool] table's own check), from a drawn k_O or a drawn ctrl_dt: not run, the
    loader's reason; the orientation error falls as k_O rises."""
    text = (ROOT / "scenarios" / "wall_seam.toml").read_text()
    sc = parse_scenario(text + "\n" + TOOL_SWEEP, "wall_seam.toml")
    base = draw_trials(sc, 3, SEED)
    trials = [dataclasses.replace(base[0], parameters=(("k_O", 150.0),)),
              dataclasses.replace(base[1], parameters=(("k_O", 1.0),)),
              dataclasses.replace(base[2], parameters=(("k_O", 16.0),))]
    rows = run_trials(sc, trials, duration=2.0, workers=1)
    assert [r["verdict"]["status"] for r in rows] == ["infeasible", "incomplete", "incomplete"]
    assert rows[0]["verdict"]["reason"].startswith("tool.k_O: k_O * rates.ctrl_dt must be < 1")
    assert rows[1]["max_orientation_error_deg"] > rows[2]["max_orientation_error_deg"] > 0.0


PUSHED = INFEASIBLE.replace("margin = 0.0005", "margin = 0.005").replace("[sweep]\n", """
[start]
base = [0.0, 0.0, 179.0]

[[disturbances]]
type = "push"
body = "base"
force = [0.0, 40.0, 0.0]
start = 0.1
end = 0.3

[[disturbances]]
type = "odometry_noise"
sigma_xy = 0.01
sigma_yaw_deg = 1.0
bias = [0.0, 0.0, 10.0]
start = 0.0
end = 1.0

[[obstacles]]
name = "box"
center = [3.0, 1.0, 0.2]
half_size = [0.1, 0.1, 0.2]
start = 0.5
end = 2.0

[sweep]
""")


@pytest.mark.parametrize("sweep, push_N, field", [
    ("disturbance_magnitude_scale = [300.0, 300.0]", 40.0, "disturbances[0].force"),  # 12 kN: a file may push 10
    ("disturbance_magnitude_scale = [1e300, 1e300]", 40.0, "disturbances[0].force"),
    ("disturbance_magnitude_scale = [2e5, 2e5]", 1e-6, "disturbances[1].sigma_xy"),  # 2 km of noise: a file, 1 km
    ("disturbance_magnitude_scale = [400.0, 400.0]", 1e-6, "disturbances[1].sigma_yaw_deg"),  # 400 deg: 360
    ("disturbance_shift = 1e8", 40.0, ("disturbances[0].start", "disturbances[1].start", "obstacles[0].start")),
    ("ctrl_dt = [0.001, 1e16]", 40.0, "rates.ctrl_dt"),  # more steps than numpy's integers hold: drawn all the same
    ("ctrl_dt = [0.001, 1e300]", 40.0, "rates.ctrl_dt"),
    ("ctrl_dt = [0.001, 1e308]", 40.0, "rates.ctrl_dt"),  # hi / sim_dt overflows a float: the loader raised
])
def test_a_drawn_window_or_magnitude_the_loader_would_refuse_is_infeasible(sweep, push_N, field):
    """What a trial moves and scales (the windows, the pushes' forces, the noise) is held to the loader's bounds
    as a file's values are: the trial is infeasible with the field named, not run (before, a 12 kN push ran,
    1e300 faulted in MuJoCo, and a ctrl_dt range past 2^63 steps was a traceback)."""
    sc = parse_scenario(PUSHED.replace("force = [0.0, 40.0, 0.0]", f"force = [0.0, {push_N}, 0.0]") + sweep + "\n",
                        "pushed.toml")
    trials = draw_trials(sc, 4, SEED)
    rows = run_trials(sc, trials, duration=0.2, workers=1)
    fields = (field,) if isinstance(field, str) else field
    for trial, row in zip(trials, rows):
        run = apply_trial(sc, trial)
        if "shift" in sweep and max(w.start for w in run.disturbances + run.obstacles) <= 1e8:
            assert row["verdict"]["status"] == "incomplete", row["verdict"]  # every window shifted back: it runs
            continue
        assert row["verdict"]["status"] == "infeasible", row["verdict"]
        assert row["verdict"]["reason"].startswith(tuple(f"{f}: " for f in fields)), row["verdict"]["reason"]
        assert row["sim_time_s"] == 0.0
    json.dumps(rows, allow_nan=False)


@pytest.mark.parametrize("half_width_deg", [90.0, 1e12, 1e300])
def test_a_drawn_yaw_is_a_direction_as_a_files_yaw_is(half_width_deg):
    """The start yaw and a scaled odometry bias's yaw are reduced to [-180, 180] deg, as the loader reads a
    file's (before, a yaw offset of 1e300 deg faulted every trial at t = 0); one already there is kept to the
    bit."""
    sc = parse_scenario(PUSHED.replace("force = [0.0, 40.0, 0.0]", "force = [0.0, 0.001, 0.0]")
                        + f"base_offset_yaw_deg = {half_width_deg}\ndisturbance_magnitude_scale = [40.0, 40.0]\n",
                        "pushed.toml")
    yaw0 = sc.start.base_pose[2]
    for trial in draw_trials(sc, 8, SEED):
        run = apply_trial(sc, trial)
        yaw = run.start.base_pose[2]
        assert -math.pi <= yaw <= math.pi
        raw = yaw0 + trial.base_offset[2]
        if -math.pi <= raw <= math.pi:
            assert yaw == raw
        elif abs(raw) < 1e3:  # the same direction (far beyond, float(2 pi)'s rounding shifts it: any direction)
            assert math.cos(yaw) == pytest.approx(math.cos(raw), abs=1e-9)
            assert math.sin(yaw) == pytest.approx(math.sin(raw), abs=1e-9)
        bias_yaw = run.disturbances[1].bias[2]
        assert -math.pi <= bias_yaw <= math.pi  # 40 x 10 deg = 400 deg: 40 deg
        assert bias_yaw == pytest.approx(math.radians(40.0))
    rows = run_trials(sc, draw_trials(sc, 2, SEED), duration=0.2, workers=1)
    assert [r["verdict"]["status"] for r in rows] == ["incomplete", "incomplete"], [r["verdict"] for r in rows]
