"""mmsim's performance on this machine: closed loop against bare physics, analytic IK against mink, sweeps.

    python benchmarks/bench.py [--controller guarded|paper] [--repeats 5] [--out benchmarks/results/bench.json]
    python benchmarks/bench.py --readme       # and write README's speed table from this run
    python benchmarks/bench.py --sweep-500 [N]    # also N runs of the 500-trial base_stuck sweep (4 min each)

Prints a table and writes JSON. Every number is the median of `--repeats` runs in this one process (the
sweep's workers are child processes). See benchmarks/README.md for what each number means and the targets.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import cProfile
import datetime
import io
import json
import math
import os
import platform
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # run from a checkout without installing

from mmsim.model import kinematics as kin
from mmsim.paths import FigureEight
from mmsim.model.robot import Robot, load_scene
from mmsim.scenario.types import Scenario
from mmsim.sim.runner import Runner

DEFAULT_OUT = REPO / "benchmarks" / "results" / "bench.json"
# Targets (benchmarks/README.md).
TARGET_GUARDED_OVER_PHYSICS = 1.3  # guarded closed loop, analytic IK, no recording: at most this many times
TARGET_PAPER_OVER_PHYSICS = 1.2  # a Python loop of mj_step on the same model; paper's at most this
TARGET_RECORDING_SHARE = 0.3  # recording an .rrd at most this share of the recorded run's wall time
TARGET_MINK_OVER_ANALYTIC = 20.0  # the analytic inverse at least this many times faster than mink
TARGET_SWEEP_SPEEDUP_2 = 1.85  # 2 workers at least this many times the throughput of 1
TARGET_SWEEP_OVER_PHYSICS = 1.5  # the 500-trial base_stuck sweep: at most this many times its bare physics
IK_STATES = 2000  # states per timing of the IK paths
REGULAR_M = 0.05  # the IK states are this far from both singularities [m]
SWEEP_TRIALS = 24  # whole-scenario trials, so the pool start-up (about 0.3 s) weighs as in real use
SWEEP_TRIAL_S = 30.0  # simulated duration of one sweep trial [s]; shipped scenarios run 30-60 s
SWEEP_500 = ("base_stuck", 500, 2)  # the long sweep against bare physics: scenario, trials, workers
BARE_STEPS = 50_000  # physics steps of one timing of the bare loop on the long sweep's model
PROFILE_TOP = 15
LOOP_CONFIGS = (  # (row, controller, IK, recording an .rrd)
    ("closed_loop_guarded", "guarded", "analytic", False),
    ("closed_loop_paper", "paper", "analytic", False),
    ("closed_loop_guarded_mink", "guarded", "mink", False),
    ("closed_loop_guarded_recording", "guarded", "analytic", True),
)


def scenario(duration: float, seed: int = 0) -> Scenario:
    """The benchmark scenario: a figure eight at the default rates (sim_dt 1 ms, ctrl_dt 10 ms), built in code."""
    return Scenario(
        name="bench_figure_eight",
        source="",
        path=FigureEight((0.6, -0.15), 2.0, 1.2, 0.95),
        duration=duration,
        seed=seed,
    )


# --------------------------------------------------------------------------------------------------
# Environment


def environment() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        from importlib.metadata import version

        mink_version = version("mink")
    except Exception:
        mink_version = "not installed"
    return {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "cpu_model": cpu,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "mink": mink_version,
        "numpy": np.__version__,
        "load_average_at_start": os.getloadavg()[0],
        # Threads of numpy's BLAS: each sweep worker starts its own pool of them (see README).
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
    }


def make_recorder(path: Path):
    from mmsim.output.recording import make_recorder as make

    return make(rrd=str(path), spawn=False, connect=None)


# --------------------------------------------------------------------------------------------------
# 1. Closed loop against bare physics


def closed_loop(controller: str, ik: str, duration: float, recorder_dir: Path | None = None):
    """One run: (wall time of `Runner.run()` [s], physics steps, the Result).

    The time is the whole `run()` call (reset, loop, the recorder's end), not the runner's construction.
    """
    recorder = None
    if recorder_dir is not None:
        recorder = make_recorder(recorder_dir / f"run_{time.perf_counter_ns()}.rrd")
    runner = Runner(scenario(duration), controller=controller, ik=ik, recorder=recorder)
    t0 = time.perf_counter()
    res = runner.run()
    wall = time.perf_counter() - t0
    if res.fault is not None:
        raise RuntimeError(f"benchmark run faulted: {res.fault}")
    return wall, int(res.P_step.size - 1), res


def bare_physics(model: mujoco.MjModel, n_steps: int) -> float:
    """Wall time of n_steps mj_step on the scene from its home keyframe, zero ctrl [s]."""
    data = mujoco.MjData(model)
    Robot.from_model(model).reset(data, (0.0, 0.0, 0.0))
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(n_steps):
        step(model, data)
    return time.perf_counter() - t0


def replayed_physics(model: mujoco.MjModel, sc: Scenario, ctrl_ticks: np.ndarray) -> float:
    """Wall time of mj_step replaying a closed-loop run's recorded commands open loop [s].

    The same physics work as the closed loop (the same motion, the same contacts), without the controller
    and the runner's per-step bookkeeping.
    """
    robot = Robot.from_model(model)
    data = mujoco.MjData(model)
    robot.reset(data, sc.start.base_pose, sc.start.arm_q)
    act, n_sub, step = robot.actuator_id, sc.rates.steps_per_tick, mujoco.mj_step
    t0 = time.perf_counter()
    for ctrl in ctrl_ticks:
        data.ctrl[act] = ctrl
        for _ in range(n_sub):
            step(model, data)
    return time.perf_counter() - t0


def c_floor_physics(model: mujoco.MjModel, n_ticks: int, n_sub: int) -> float:
    """Wall time of n_ticks calls of mj_step(m, d, n_sub) [s]: the physics of a run with no Python between
    the steps of a control period, the floor a closed loop that steps once per tick cannot go below."""
    data = mujoco.MjData(model)
    Robot.from_model(model).reset(data, (0.0, 0.0, 0.0))
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        step(model, data, n_sub)
    return time.perf_counter() - t0


def controller_alone(controller: str, duration: float, repeats: int) -> float:
    """[us] per tick of the controller's `step` alone: a run's observations replayed into a fresh controller
    (the same arithmetic as in the closed loop), the best of `repeats`."""
    sc = scenario(duration)
    runner = Runner(sc, controller=controller, ik="analytic")
    runner.reset()
    seen, step = [], runner.parts.controller.step
    runner.parts.controller.step = lambda obs: (seen.append(obs), step(obs))[1]
    while runner.tick():
        pass
    best = math.inf
    for _ in range(repeats):
        fresh = Runner(sc, controller=controller, ik="analytic")
        fresh.reset()
        fresh_step = fresh.parts.controller.step
        t0 = time.perf_counter()
        for obs in seen:
            fresh_step(obs)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / len(seen)


def finish_alone(controller: str, duration: float, repeats: int) -> float:
    """[ms] of `Runner.finish()` (the result: the exact path error, the verdict, the arrays), best of repeats."""
    best = math.inf
    for _ in range(repeats):
        runner = Runner(scenario(duration), controller=controller, ik="analytic")
        runner.reset()
        while runner.tick():
            pass
        t0 = time.perf_counter()
        runner.finish()
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def bench_closed_loop(repeats: int, duration: float, notes: list[str]) -> dict:
    """Per-step cost of each configuration, of bare physics and of its C floor, interleaved round by round.

    Each round times every row once, so a change in the machine's load hits all rows alike; a row's ratio
    is the median over rounds of (row / bare mj_step) within the round, its spread the rounds' min and max.
    Then, for `guarded` and `paper`, where the microseconds above the C floor go: the controller's `step`
    alone, `finish()` per run, and the runner's own bookkeeping (the rest).
    """
    sc = scenario(duration)
    model = Runner(sc, controller="guarded").parts.model  # the scene the runner builds, same timestep
    n_sub = sc.rates.steps_per_tick
    _, steps, first = closed_loop("guarded", "analytic", duration)  # warm-up; its commands are replayed
    ctrl_ticks = first.ctrl
    n_ticks = steps // n_sub
    bare_physics(model, steps)  # warm-up of the bare loop too
    keys = ["bare_mj_step", "c_floor_mj_step_nstep", "replayed_mj_step"] + [k for k, *_ in LOOP_CONFIGS]
    per_step = {k: [] for k in keys}  # [us]
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            per_step["bare_mj_step"].append(1e6 * bare_physics(model, steps) / steps)
            per_step["c_floor_mj_step_nstep"].append(1e6 * c_floor_physics(model, n_ticks, n_sub) / (n_ticks * n_sub))
            n_replay = ctrl_ticks.shape[0] * n_sub
            per_step["replayed_mj_step"].append(1e6 * replayed_physics(model, sc, ctrl_ticks) / n_replay)
            for key, controller, ik, record in LOOP_CONFIGS:
                wall, n, _ = closed_loop(controller, ik, duration, Path(tmp) if record else None)
                per_step[key].append(1e6 * wall / n)
    bare = per_step["bare_mj_step"]
    rows = {}
    for key in keys:
        ratios = [x / b for x, b in zip(per_step[key], bare)]
        rows[key] = {
            "us_per_step": statistics.median(per_step[key]),
            "over_bare": statistics.median(ratios),
            "over_bare_min": min(ratios),
            "over_bare_max": max(ratios),
            "runs_us_per_step": per_step[key],
            "steps": steps,
        }
    for key, controller, ik, record in LOOP_CONFIGS:
        rows[key].update(controller=controller, ik=ik, recording=record)
    floor_tick = n_sub * rows["c_floor_mj_step_nstep"]["us_per_step"]
    for key, controller, ik, record in LOOP_CONFIGS:
        if ik != "analytic" or record:
            continue
        tick = n_sub * rows[key]["us_per_step"]
        ctrl_us = controller_alone(controller, duration, repeats)
        finish_ms = finish_alone(controller, duration, max(1, repeats // 2))
        rows[key]["above_c_floor_us_per_tick"] = {
            "total": tick - floor_tick,
            "controller_step": ctrl_us,
            "finish_per_tick": 1e3 * finish_ms / n_ticks,
            "runner": tick - floor_tick - ctrl_us - 1e3 * finish_ms / n_ticks,
        }
        rows[key]["finish_ms_per_run"] = finish_ms
    return rows


# --------------------------------------------------------------------------------------------------
# 2. Analytic inverse against mink, per control tick


def ik_states(robot: Robot, n: int, rng: np.random.Generator) -> list[tuple]:
    g = robot.geometry
    states = []
    while len(states) < n:
        q = rng.uniform(g.q_min, g.q_max)
        if min(kin.singularity_measures(g, q)) <= REGULAR_M:
            continue
        base = rng.uniform([-5.0, -5.0, -math.pi], [5.0, 5.0, math.pi])
        states.append((base, q, rng.uniform(-0.3, 0.3, 3), float(rng.uniform(-0.5, 0.5)),
                       float(rng.uniform(-0.8, 0.8))))
    return states


def bench_ik(repeats: int, dt: float) -> dict:
    from mmsim.control.ik_mink import MinkArmIK

    model = load_scene()
    robot = Robot.from_model(model)
    g = robot.geometry
    mink_ik = MinkArmIK(model, robot)
    states = ik_states(robot, IK_STATES, np.random.default_rng(0))
    out = np.empty(3)
    analytic_f, mink_f = kin.arm_joint_velocities, mink_ik.solve

    def time_analytic() -> float:
        t0 = time.perf_counter()
        for base, q, r_dot, v, w in states:
            analytic_f(g, base[2], q, r_dot, v, w, out)
        return (time.perf_counter() - t0) / len(states)

    def time_mink() -> float:
        t0 = time.perf_counter()
        for base, q, r_dot, v, w in states:
            mink_f(base, q, r_dot, v, w, dt, out)
        return (time.perf_counter() - t0) / len(states)

    time_analytic(), time_mink()  # warm-up
    rounds = [(time_analytic(), time_mink()) for _ in range(repeats)]  # interleaved, as the closed loop
    a = statistics.median(r[0] for r in rounds)
    m = statistics.median(r[1] for r in rounds)
    ratio = statistics.median(r[1] / r[0] for r in rounds)
    # Agreement on the same states, for the record.
    worst = 0.0
    ref = np.empty(3)
    for base, q, r_dot, v, w in states[:500]:
        analytic_f(g, base[2], q, r_dot, v, w, ref)
        mink_f(base, q, r_dot, v, w, dt, out)
        worst = max(worst, float(np.linalg.norm(out - ref) / np.linalg.norm(ref)))
    return {"analytic_us": 1e6 * a, "mink_us": 1e6 * m, "mink_over_analytic": ratio,
            "states": len(states), "worst_relative_difference": worst,
            "note": "relative difference includes states where a velocity or joint limit binds in mink"}


# --------------------------------------------------------------------------------------------------
# 3. Sweep throughput against workers


def _trial(args: tuple[str, int, float]) -> float:
    controller, seed, duration = args
    res = Runner(scenario(duration, seed=seed), controller=controller).run()
    return res.wall_time_s


def _warm(_: int) -> int:
    time.sleep(0.2)  # every worker starts and takes one of these before the timing begins
    return os.getpid()


def _local_pool_wall(trials: list[tuple[str, int, float]], workers: int) -> float:
    """Wall time of the trials in a warm ProcessPoolExecutor: the workers are started before the clock."""
    with cf.ProcessPoolExecutor(max_workers=workers) as pool:
        list(pool.map(_warm, range(workers)))
        t0 = time.perf_counter()
        list(pool.map(_trial, trials))
        return time.perf_counter() - t0


def _checkout_env() -> dict[str, str]:
    """The environment of a child process that must run this checkout's mmsim, its worker processes too (a
    forkserver imports from its own path, not from the sys.path of the process that started it)."""
    paths = [str(REPO)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return dict(os.environ, PYTHONPATH=os.pathsep.join(paths))


# Times mmsim.sweep.run_trials in a process of its own, as `mmsim sweep` does: nothing warm (no forkserver,
# no compiled scene); the clock starts after the imports, which cost 1 and 2 workers alike.
_FRESH_SWEEP = """
import json, sys, time
sys.path.insert(0, {benchmarks!r})
import bench
from mmsim.sweep import draw_trials, run_trials
sc = bench.scenario(bench.SWEEP_TRIAL_S)
trials = draw_trials(sc, bench.SWEEP_TRIALS, seed=0)
t0 = time.perf_counter()
run_trials(sc, trials, controller={controller!r}, duration=bench.SWEEP_TRIAL_S, workers={workers})
print(json.dumps(time.perf_counter() - t0))
"""


def _fresh_run_trials_wall(controller: str, workers: int) -> float:
    code = _FRESH_SWEEP.format(benchmarks=str(REPO / "benchmarks"), controller=controller, workers=workers)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_checkout_env(), cwd=REPO)
    if proc.returncode != 0:
        raise RuntimeError(f"the timed sweep failed: {proc.stderr.strip()[-2000:]}")
    return float(json.loads(proc.stdout.strip().splitlines()[-1]))


def _sweep_rows(walls: dict[int, list[float]]) -> dict:
    rows: dict = {}
    for workers in (1, 2):
        wall = statistics.median(walls[workers])
        rows[f"workers_{workers}"] = {"wall_s": wall, "trials_per_s": SWEEP_TRIALS / wall,
                                      "runs_wall_s": walls[workers]}
    ratios = [a / b for a, b in zip(walls[1], walls[2])]
    rows["speedup_2_over_1"] = statistics.median(ratios)
    rows["runs_speedup_2_over_1"] = ratios
    return rows


def bench_sweep(controller: str, repeats: int, notes: list[str], long_runs: int = 0) -> dict:
    """Trials per second at 1 and 2 workers; rounds alternate 1 and 2 so a change in load hits both alike.

    `mmsim.sweep.run_trials` is timed in a fresh process each time, the whole call (the pool's start
    included: what a user of `mmsim sweep` waits for); the local warm pool is timed as well, as the scaling
    without the start-up. long_runs: runs of the 500-trial base_stuck sweep against bare physics (0: none).
    """
    local_trials = [(controller, seed, SWEEP_TRIAL_S) for seed in range(SWEEP_TRIALS)]

    result: dict = {"trials": SWEEP_TRIALS, "trial_sim_s": SWEEP_TRIAL_S}
    walls: dict[int, list[float]] = {1: [], 2: []}
    for k in range(repeats):
        for workers in ((1, 2) if k % 2 == 0 else (2, 1)):
            walls[workers].append(_fresh_run_trials_wall(controller, workers))
    result["run_trials"] = _sweep_rows(walls)
    walls = {1: [], 2: []}
    for _ in range(repeats):
        for workers in (1, 2):
            walls[workers].append(_local_pool_wall(local_trials, workers))
    result["local_pool"] = _sweep_rows(walls)
    result["via"] = "mmsim.sweep.run_trials"
    # The target is judged on what `mmsim sweep` does.
    result["speedup_2_over_1"] = result["run_trials"]["speedup_2_over_1"]
    if long_runs:
        result["long_sweep"] = bench_long_sweep(controller, long_runs)
    else:
        notes.append(f"the {SWEEP_500[1]}-trial {SWEEP_500[0]} sweep against bare physics was not run "
                     "(--sweep-500: about 4 minutes a run)")
    return result


def _bare_us(model: mujoco.MjModel, times: int) -> list[float]:
    return [1e6 * bare_physics(model, BARE_STEPS) / BARE_STEPS for _ in range(times)]


def bench_long_sweep(controller: str, runs: int) -> dict:
    """`mmsim sweep scenarios/base_stuck.toml --trials 500 --workers 2` against its bare physics.

    The bare physics of the sweep: the mj_step calls its trials took (sum over trials of their simulated
    time over sim_dt) times the cost of one call in a bare Python mj_step loop on the same model (the
    median of timings in this process before and after each run), divided by the workers. The sweep's wall
    is the whole command's (interpreter start to exit). Also: the closed loop's own cost per step inside the
    workers (the rows' `wall_time_s`, so both workers computing at once), and how much of the workers' time
    the rows account for (the rest is the pool's start, each trial's setup and the tail).
    """
    from mmsim.scenario.loader import load_scenario

    name, n_trials, workers = SWEEP_500
    path = REPO / "scenarios" / f"{name}.toml"
    sc = load_scenario(path)
    model = Runner(sc, controller=controller).parts.model
    bare_physics(model, BARE_STEPS)  # warm-up
    runs_out = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "trials.json"
        for _ in range(runs):
            before = _bare_us(model, 3)
            cmd = [sys.executable, "-m", "mmsim", "sweep", str(path), "--trials", str(n_trials), "--workers",
                   str(workers), "--controller", controller, "--out", str(out)]
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, env=_checkout_env(), cwd=REPO)
            wall = time.perf_counter() - t0
            after = _bare_us(model, 3)
            if not out.exists():
                raise RuntimeError(f"the {name} sweep wrote nothing: {proc.stderr.strip()[-2000:]}")
            table = json.loads(out.read_text())
            out.unlink()
            rows = table["trials"]
            if table["interrupted"] or len(rows) != n_trials:
                raise RuntimeError(f"the {name} sweep did not run to the end: {proc.stderr.strip()[-2000:]}")
            steps = sum(round(r["sim_time_s"] / sc.rates.sim_dt) for r in rows)
            bare_us = statistics.median(before + after)
            bare_s = steps * bare_us * 1e-6 / workers
            in_rows = sum(r["wall_time_s"] for r in rows)
            runs_out.append({"wall_s": wall, "sweep_wall_s": table["wall_time_s"], "exit_status": proc.returncode,
                             "steps": steps, "bare_us_per_step": bare_us, "bare_runs_us": before + after,
                             "bare_physics_s": bare_s, "over_bare": wall / bare_s,
                             "loop_over_bare": in_rows / (steps * bare_us * 1e-6),
                             "rows_share_of_workers": in_rows / (workers * wall)})
    keys = ("over_bare", "wall_s", "bare_physics_s", "bare_us_per_step", "loop_over_bare", "rows_share_of_workers")
    summary = {key: statistics.median(r[key] for r in runs_out) for key in keys}
    return {"scenario": name, "trials": n_trials, "workers": workers, "controller": controller,
            **summary, "steps": runs_out[0]["steps"], "runs": runs_out}


# --------------------------------------------------------------------------------------------------
# 4. Profile of the closed loop


def profile_closed_loop(controller: str, duration: float) -> list[dict]:
    runner = Runner(scenario(duration), controller=controller, ik="analytic")
    prof = cProfile.Profile()
    prof.enable()
    runner.run()
    prof.disable()
    stats = pstats.Stats(prof, stream=io.StringIO())
    total = sum(v[2] for v in stats.stats.values())  # tottime summed
    rows = []
    for (file, line, func), (cc, nc, tt, ct, _) in sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:PROFILE_TOP]:
        where = f"{Path(file).name}:{line}" if line else file
        rows.append({"function": f"{where}({func})", "ncalls": nc, "tottime_s": tt, "cumtime_s": ct,
                     "share_of_total": tt / total if total else math.nan})
    return rows


# --------------------------------------------------------------------------------------------------
# Report


def targets(loop: dict, ik: dict, sweep: dict) -> list[dict]:
    guarded, paper = loop["closed_loop_guarded"]["over_bare"], loop["closed_loop_paper"]["over_bare"]
    recorded = loop["closed_loop_guarded_recording"]["us_per_step"]
    share = 1.0 - loop["closed_loop_guarded"]["us_per_step"] / recorded
    return [
        {"target": f"guarded closed loop (analytic IK, no recording) <= {TARGET_GUARDED_OVER_PHYSICS:g}x a Python "
                   "loop of mj_step", "ratio": guarded, "met": guarded <= TARGET_GUARDED_OVER_PHYSICS},
        {"target": f"paper closed loop (analytic IK, no recording) <= {TARGET_PAPER_OVER_PHYSICS:g}x a Python "
                   "loop of mj_step", "ratio": paper, "met": paper <= TARGET_PAPER_OVER_PHYSICS},
        {"target": f"recording an .rrd <= {TARGET_RECORDING_SHARE:.0%} of the recorded run's time",
         "ratio": share, "met": share <= TARGET_RECORDING_SHARE, "unit": "share"},
        {"target": f"analytic IK >= {TARGET_MINK_OVER_ANALYTIC:g}x faster than mink",
         "ratio": ik["mink_over_analytic"], "met": ik["mink_over_analytic"] >= TARGET_MINK_OVER_ANALYTIC},
        {"target": f"sweep ({sweep['via']}) on 2 workers >= {TARGET_SWEEP_SPEEDUP_2:g}x one worker",
         "ratio": sweep["speedup_2_over_1"], "met": sweep["speedup_2_over_1"] >= TARGET_SWEEP_SPEEDUP_2},
    ] + ([{"target": f"{long['trials']}-trial {long['scenario']} sweep on {long['workers']} workers <= "
                     f"{TARGET_SWEEP_OVER_PHYSICS:g}x its bare physics",
           "ratio": long["over_bare"], "met": long["over_bare"] <= TARGET_SWEEP_OVER_PHYSICS}]
         if (long := sweep.get("long_sweep")) else [])


def table(report: dict) -> str:
    env, loop, ik, sweep = report["environment"], report["closed_loop"], report["ik"], report["sweep"]
    lines = [
        f"mmsim benchmark  {env['date_utc']}",
        f"{env['cpu_model']} ({env['cpu_count']} CPUs), {env['platform']}",
        f"python {env['python']}, mujoco {env['mujoco']}, mink {env['mink']}, numpy {env['numpy']}",
        f"OPENBLAS_NUM_THREADS={env['OPENBLAS_NUM_THREADS']}, OMP_NUM_THREADS={env['OMP_NUM_THREADS']}; "
        f"1-min load average: {env['load_average_at_start']:.2f} at start, "
        f"{env.get('load_average_at_end', math.nan):.2f} at end (other work on the machine skews the numbers)",
        f"median of {report['repeats']} runs; closed loop: {report['duration_s']:g} s simulated, "
        f"closed loop under guarded and paper, sweep and profile under {report['controller']}, sim_dt 1 ms, ctrl_dt 10 ms",
        "",
        f"{'quantity':<44}{'median':>12}  {'unit':<10}{'ratio':>10}",
    ]
    for key in ("bare_mj_step", "c_floor_mj_step_nstep", "replayed_mj_step", *(k for k, *_ in LOOP_CONFIGS)):
        row = loop[key]
        lines.append(f"{key:<44}{row['us_per_step']:>12.2f}  {'us/step':<10}{row['over_bare']:>9.2f}x"
                     f"  ({row['over_bare_min']:.2f}-{row['over_bare_max']:.2f})")
    for key, controller, *_ in LOOP_CONFIGS:
        above = loop[key].get("above_c_floor_us_per_tick")
        if above:
            lines.append(f"{controller + ' above the C floor, per tick':<44}{above['total']:>12.1f}  {'us/tick':<10}"
                         f"  = step {above['controller_step']:.1f} + runner {above['runner']:.1f}"
                         f" + finish {above['finish_per_tick']:.1f} ({loop[key]['finish_ms_per_run']:.1f} ms a run)")
    lines.append(f"{'ik_analytic (arm_joint_velocities, out=)':<44}{ik['analytic_us']:>12.2f}  {'us/tick':<10}")
    lines.append(f"{'ik_mink (MinkArmIK.solve)':<44}{ik['mink_us']:>12.2f}  {'us/tick':<10}"
                 f"{ik['mink_over_analytic']:>9.1f}x")
    for how in ("run_trials", "local_pool"):
        if how not in sweep:
            continue
        for w in (1, 2):
            row = sweep[how][f"workers_{w}"]
            ratio = f"{sweep[how]['speedup_2_over_1']:>9.2f}x" if w == 2 else ""
            label = f"sweep {how}, {w} worker(s), {sweep['trials']} trials"
            lines.append(f"{label:<44}{row['trials_per_s']:>12.2f}  {'trials/s':<10}{ratio}")
    if long := sweep.get("long_sweep"):
        label = f"sweep {long['scenario']}, {long['trials']} trials, {long['workers']} workers"
        lines.append(f"{label:<44}{long['wall_s']:>12.1f}  {'s':<10}{long['over_bare']:>9.2f}x")
        lines.append(f"{'  its bare physics (steps x bare / workers)':<44}{long['bare_physics_s']:>12.1f}  {'s':<10}")
        lines.append(f"{'  its closed loop in the workers':<44}{'':>12}  {'':<10}{long['loop_over_bare']:>9.2f}x")
    lines += ["", "targets:"]
    for t in report["targets"]:
        value = f"{t['ratio']:.0%}" if t.get("unit") == "share" else f"{t['ratio']:.2f}x"
        lines.append(f"  [{'PASS' if t['met'] else 'MISSED':>6}] {t['target']}: {value}")
    if report["notes"]:
        lines += ["", "notes:"] + [f"  - {n}" for n in report["notes"]]
    if report.get("profile"):
        lines += ["", f"profile of one closed-loop run (top {PROFILE_TOP} by own time):",
                  f"  {'tottime s':>9} {'share':>6} {'ncalls':>8}  function"]
        for r in report["profile"]:
            lines.append(f"  {r['tottime_s']:>9.3f} {100 * r['share_of_total']:>5.1f}% {r['ncalls']:>8}  {r['function']}")
    return "\n".join(lines)


README = REPO / "README.md"
README_BEGIN, README_END = "<!-- bench.py speed table -->\n", "<!-- end of bench.py speed table -->\n"


def markdown(report: dict) -> str:
    """README's speed table: the machine, the closed loop's rows against bare physics, every target's verdict."""
    env, loop = report["environment"], report["closed_loop"]
    bare = loop["bare_mj_step"]["us_per_step"]
    lines = [f"Medians of {report['repeats']} interleaved rounds (spread: the rounds' lowest and highest ratio), "
             f"{report['duration_s']:g} s of a figure eight per run, on {env['cpu_count']} CPUs ({env['cpu_model']}), "
             f"Python {env['python']}, mujoco {env['mujoco']}, {env['date_utc'][:10]}:", "",
             "| per physics step (1 ms; control at 100 Hz) | µs | against a Python loop of `mj_step` |",
             "|---|---|---|"]
    labels = {"bare_mj_step": "a Python loop of `mj_step` (the reference)",
              "c_floor_mj_step_nstep": "`mj_step(m, d, 10)` once a tick (the C floor)",
              "closed_loop_guarded": "`guarded`, analytic IK", "closed_loop_paper": "`paper`, analytic IK",
              "closed_loop_guarded_mink": "`guarded`, mink IK",
              "closed_loop_guarded_recording": "`guarded`, analytic IK, recording an `.rrd`"}
    for key, label in labels.items():
        row = loop[key]
        spread = "" if key == "bare_mj_step" else f" ({row['over_bare_min']:.2f}-{row['over_bare_max']:.2f})"
        lines.append(f"| {label} | {row['us_per_step']:.2f} | {row['over_bare']:.2f}x{spread} |")
    lines += ["", "| above the C floor, per control tick | µs | of which the controller's `step` | the runner | "
              "`finish()` (per run) |", "|---|---|---|---|---|"]
    for key, controller, *_ in LOOP_CONFIGS:
        above = loop[key].get("above_c_floor_us_per_tick")
        if above:
            lines.append(f"| `{controller}` | {above['total']:.1f} | {above['controller_step']:.1f} | "
                         f"{above['runner']:.1f} | {above['finish_per_tick']:.1f} "
                         f"({loop[key]['finish_ms_per_run']:.1f} ms) |")
    lines += ["", "| target | this run | |", "|---|---|---|"]
    for t in report["targets"]:
        value = f"{t['ratio']:.0%}" if t.get("unit") == "share" else f"{t['ratio']:.2f}x"
        lines.append(f"| {t['target']} | {value} | {'PASS' if t['met'] else '**MISSED**'} |")
    lines.append(f"\n(bare `mj_step` {bare:.2f} µs a step in this run, one-minute load average "
                 f"{env['load_average_at_start']:.1f} at the start and {env.get('load_average_at_end', math.nan):.1f} "
                 "at the end: on this shared 2-CPU machine the bare step moves by a factor of two between days and "
                 "the ratios by about ±0.2 between rounds; a sweep's scaling needs both CPUs idle.)")
    return "\n".join(lines) + "\n"


def write_readme(report: dict) -> None:
    """Replace README's speed table (between its markers) with this run's."""
    text = README.read_text()
    a, b = text.find(README_BEGIN), text.find(README_END)
    if a < 0 or b < a:
        raise SystemExit(f"README.md has no {README_BEGIN.strip()} ... {README_END.strip()} section")
    README.write_text(text[:a + len(README_BEGIN)] + markdown(report) + text[b:])


def write_json(path: Path, report: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(report, indent=2) + "\n")
    os.replace(tmp, path)  # atomic: a reader never sees half a file


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", choices=("guarded", "paper"), default="guarded",
                    help="controller of the sweep and the profile (the closed loop times guarded and paper)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per number; the median is reported")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds of each closed-loop run")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON output")
    ap.add_argument("--no-profile", action="store_true", help="skip the cProfile of the closed loop")
    ap.add_argument("--readme", action="store_true", help="write the speed table into README.md (its markers)")
    ap.add_argument("--sweep-500", type=int, nargs="?", const=1, default=0, metavar="N",
                    help="also N runs (default 1) of the 500-trial base_stuck sweep against bare physics")
    args = ap.parse_args(argv)

    env = environment()
    notes: list[str] = []
    controller = args.controller
    t0 = time.perf_counter()
    loop = bench_closed_loop(args.repeats, args.duration, notes)
    ik = bench_ik(args.repeats, dt=scenario(1.0).rates.ctrl_dt)
    sweep = bench_sweep(controller, args.repeats, notes, long_runs=args.sweep_500)
    profile = [] if args.no_profile else profile_closed_loop(controller, args.duration)
    report = {
        "environment": env,
        "controller": controller,
        "repeats": args.repeats,
        "duration_s": args.duration,
        "closed_loop": loop,
        "ik": ik,
        "sweep": sweep,
        "profile": profile,
        "notes": notes,
    }
    report["targets"] = targets(loop, ik, sweep)
    report["bench_wall_s"] = time.perf_counter() - t0
    report["environment"]["load_average_at_end"] = os.getloadavg()[0]
    write_json(args.out, report)
    print(table(report))
    if args.readme:
        write_readme(report)
        print("README.md: the speed table written")
    print(f"\nwrote {args.out} ({report['bench_wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
