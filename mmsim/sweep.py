"""`mmsim sweep`: randomized trials of one scenario over the ranges its [sweep] table declares.

The trials and the scenario each one runs are `mmsim.scenario.trials` (`Trial`, `draw_trials`,
`apply_trial`, re-exported here): trial k is the same whatever the number of trials and whichever process
runs it. `run_trial` runs one and returns a JSON-ready row (a trial whose drawn values the loader would
refuse is `infeasible`, with the loader's reason, and is not run); `run_trials` runs many in worker
processes (or on Ray) and returns the rows ordered by trial index.

Each row carries its trial's verdict (`mmsim.output.verdict`); `aggregate` gives the totals and the worst
verdict, whose exit status is the sweep's. The command line's table is `mmsim.cli.sweep_command`.
"""

from __future__ import annotations

import concurrent.futures
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Sequence

from mmsim import DISTRIBUTION
from mmsim.errors import MmsimError, ScenarioError, UsageError
from mmsim.output.verdict import Verdict, worst
from mmsim.scenario.trials import MIN_WINDOW_S, SEED_BOUND, Trial, apply_trial, draw_trials, window_names
from mmsim.scenario.types import Scenario

__all__ = ["MIN_WINDOW_S", "SEED_BOUND", "Trial", "aggregate", "apply_trial", "draw_trials", "row_verdict",
           "run_trial", "run_trials", "window_names"]

RAY_HINT = f"pip install '{DISTRIBUTION}[cluster]'"

Progress = Callable[[int, int], None]  # (trials done, trials in all)


def _num(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def run_trial(scenario: Scenario, trial: Trial, controller: str = "guarded", ik: str = "analytic",
              duration: float | None = None) -> dict:
    """Run one trial (duration [s]: None for the scenario's) and return its row (strict JSON values)."""
    from mmsim.sim.runner import Runner

    from mmsim.scenario.loader import check_values

    sc = apply_trial(scenario, trial)
    row = {"index": trial.index, "seed": trial.seed,
           "base_dx_m": trial.base_offset[0], "base_dy_m": trial.base_offset[1],
           "base_dyaw_deg": math.degrees(trial.base_offset[2]),
           "window_shift_s": list(trial.window_shift), "window_scale": list(trial.window_scale),
           "magnitude_scale": list(trial.magnitude_scale), "parameters": trial.values,
           "windows_s": [[w.start, _num(w.end)] for w in sc.disturbances + sc.obstacles]}
    wall0 = time.perf_counter()
    try:
        check_values(sc)  # what the loader checks of a file; the Runner checks the rest against the robot
        summary = Runner(sc, controller=controller, ik=ik).run(duration).summary()
    except UsageError:
        raise
    except ScenarioError as err:  # the drawn trial is one the loader would refuse: not run, the sweep goes on
        where = f"{err.field}: " if err.field else ""
        reason = f"{where}{err.message} (the loader refuses these drawn values; the trial was not run)"
        return _not_run(row, Verdict("infeasible", reason, None), wall0)
    except MmsimError as err:  # the trial could not run
        return _not_run(row, Verdict("fault", f"{type(err).__name__}: {err}", 0.0), wall0)
    if summary["interrupted"]:  # Ctrl-C in this process: stop the sweep, not only this trial
        raise KeyboardInterrupt
    ws, tr, pr = summary["workspace"], summary["tracking"], summary["progress"]
    return {**row, "verdict": summary["verdict"], "violations": ws["violations"], "min_margin_m": ws["min_margin_m"],
            "completed": pr["completed"], "progress_fraction": pr["fraction"],
            "max_rho_A_m": tr["max_rho_A_m"], "max_rho_B_m": tr["max_rho_B_m"],
            "max_path_error_m": tr["max_path_error_m"], "completed_at_s": pr["completed_at_s"],
            "sim_time_s": summary["sim_time_s"], "wall_time_s": summary["wall_time_s"]}


def _not_run(row: dict, verdict: Verdict, wall0: float) -> dict:
    return {**row, "verdict": verdict.as_dict(), "violations": 0, "min_margin_m": None, "completed": False,
            "progress_fraction": 0.0, "max_rho_A_m": None, "max_rho_B_m": None, "max_path_error_m": None,
            "completed_at_s": None, "sim_time_s": 0.0, "wall_time_s": time.perf_counter() - wall0}


def row_verdict(row: dict) -> Verdict:
    v = row["verdict"]
    return Verdict(v["status"], v["reason"], v["at_s"])


def run_trials(scenario: Scenario, trials: Sequence[Trial], *, controller: str = "guarded",
               ik: str = "analytic", duration: float | None = None, workers: int | None = None,
               ray_address: str | None = None, progress: Progress | None = None) -> list[dict]:
    """Rows of run_trial for every trial, ordered by trial index.

    controller: a name or MODULE:CLASS (a file path is made absolute, so workers find it); workers:
    processes (default os.cpu_count(); 1 runs in this process). ray_address: None for local processes;
    "" for a local Ray runtime; otherwise the address of a Ray cluster. progress(done, total) is called as
    trials finish. Raises UsageError for a controller or IK that does not exist.
    """
    from mmsim.control.registry import check_ik, controller_class, portable_spec

    controller_class(controller)  # fail here, once, not in every worker
    check_ik(ik)
    controller = portable_spec(controller)
    workers = max(1, min(workers or os.cpu_count() or 1, len(trials) or 1))
    report = progress or (lambda done, total: None)
    job = (controller, ik, duration)
    if ray_address is not None:
        rows = _run_on_ray(scenario, trials, job, workers, ray_address, report)
    elif workers == 1:
        rows = []
        for trial in trials:
            rows.append(run_trial(scenario, trial, *job))
            report(len(rows), len(trials))
    else:
        rows = _run_in_pool(scenario, trials, job, workers, report)
    return sorted(rows, key=lambda r: r["index"])


def _pool_context() -> multiprocessing.context.BaseContext:
    """forkserver where there is one (no fork of a process that may hold MuJoCo or threads), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" not in methods:
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    # The server imports mmsim (numpy, MuJoCo) once; every worker forks from it ready to run.
    ctx.set_forkserver_preload(["mmsim.sim.runner", "mmsim.sweep"])
    return ctx


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which cancels the trials not started and waits for the others."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_in_pool(scenario, trials, job, workers, report) -> list[dict]:
    rows = []
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=_pool_context(),
                                                initializer=_ignore_sigint) as pool:
        futures = [pool.submit(run_trial, scenario, trial, *job) for trial in trials]
        try:
            for future in concurrent.futures.as_completed(futures):
                rows.append(future.result())
                report(len(rows), len(trials))
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return rows


def _run_on_ray(scenario, trials, job, workers, address, report) -> list[dict]:
    try:
        import ray
    except ImportError:
        raise MmsimError(f"--ray needs Ray, which is not installed: {RAY_HINT}") from None
    started = not ray.is_initialized()
    if started:
        local = {"num_cpus": workers} if not address else {}
        ray.init(address=address or None, include_dashboard=False, log_to_driver=False,
                 logging_level="WARNING", **local)
    try:
        remote = ray.remote(num_cpus=1)(run_trial)
        scenario_ref = ray.put(scenario)
        pending = [remote.remote(scenario_ref, trial, *job) for trial in trials]
        rows = []
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                rows.append(ray.get(done[0]))
            except ray.exceptions.RayError as err:
                raise MmsimError(f"a trial failed on Ray: {_last_line(str(err))}") from err
            report(len(rows), len(trials))
        return rows
    finally:
        if started:
            ray.shutdown()


def _last_line(text: str) -> str:
    """The exception at the end of a Ray task's traceback, with a hint when the worker lacks mmsim."""
    last = [ln.strip() for ln in text.splitlines() if ln.strip()][-1]
    missing = "No module named 'mmsim" in last
    return last + (" (the Ray workers need mmsim installed, or the driver's folder on their path)" if missing else "")


def aggregate(rows: Sequence[dict]) -> dict:
    """Totals over a sweep's rows (margins and tracking errors in [m], null where no trial has one) and the
    worst verdict (the shared precedence), whose exit status is the sweep's."""
    def finite(key):
        return [r[key] for r in rows if r[key] is not None]

    verdicts = [row_verdict(r) for r in rows]
    counts = {status: sum(1 for v in verdicts if v.status == status)
              for status in ("violated", "fault", "incomplete", "infeasible")}
    return {"violating_trials": sum(1 for r in rows if r["violations"]),
            "faulted_trials": counts["fault"], "incomplete_trials": counts["incomplete"],
            "infeasible_trials": counts["infeasible"],
            "completed_trials": sum(1 for r in rows if r["completed"]),
            "min_margin_m": min(finite("min_margin_m"), default=None),
            "worst_max_rho_A_m": max(finite("max_rho_A_m"), default=None),
            "worst_max_rho_B_m": max(finite("max_rho_B_m"), default=None),
            "worst_max_path_error_m": max(finite("max_path_error_m"), default=None),
            "verdict": worst(verdicts).as_dict()}
