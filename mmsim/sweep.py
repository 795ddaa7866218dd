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

import math
import time
from collections.abc import Sequence

from mmsim.errors import ScenarioError, UsageError
from mmsim.output.verdict import Verdict, worst
from mmsim.parallel import Interrupted, Progress, run_parallel
from mmsim.scenario.trials import MIN_WINDOW_S, SEED_BOUND, Trial, apply_trial, draw_trials, window_names
from mmsim.scenario.types import Scenario

__all__ = ["MIN_WINDOW_S", "SEED_BOUND", "SweepInterrupted", "Trial", "aggregate", "apply_trial", "draw_trials",
           "row_verdict", "run_trial", "run_trials", "window_names"]


def _num(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def run_trial(scenario: Scenario, trial: Trial, controller: str = "guarded", ik: str = "analytic",
              duration: float | None = None) -> dict:
    """Run one trial (duration [s]: None for the scenario's) and return its row (strict JSON values)."""
    from mmsim.sim.runner import Runner

    from mmsim.scenario.loader import check_values

    sc = apply_trial(scenario, trial)
    row = _trial_row(sc, trial)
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
    except Exception as err:  # the trial could not run (an error of mmsim's own): its row, the sweep goes on
        return _not_run(row, Verdict("fault", f"{type(err).__name__}: {' '.join(str(err).split())}", 0.0), wall0)
    if summary["interrupted"]:  # Ctrl-C in this process: stop the sweep, not only this trial
        raise KeyboardInterrupt
    ws, tr, pr = summary["workspace"], summary["tracking"], summary["progress"]
    return {**row, "verdict": summary["verdict"], "violations": ws["violations"], "min_margin_m": ws["min_margin_m"],
            "completed": pr["completed"], "progress_fraction": pr["fraction"],
            "max_rho_A_m": tr["max_rho_A_m"], "max_rho_B_m": tr["max_rho_B_m"],
            "max_path_error_m": tr["max_path_error_m"], "completed_at_s": pr["completed_at_s"],
            "max_orientation_error_deg": tr.get("max_orientation_error_deg"),  # a tool task's, else null
            "sim_time_s": summary["sim_time_s"], "wall_time_s": summary["wall_time_s"],
            "controller_error": summary["controller_error"]}


def _trial_row(sc: Scenario, trial: Trial) -> dict:
    """What a row says of its trial, whatever became of it (sc: the scenario the trial runs)."""
    return {"index": trial.index, "seed": trial.seed,
            "base_dx_m": trial.base_offset[0], "base_dy_m": trial.base_offset[1],
            "base_dyaw_deg": math.degrees(trial.base_offset[2]),
            "window_shift_s": list(trial.window_shift), "window_scale": list(trial.window_scale),
            "magnitude_scale": list(trial.magnitude_scale), "parameters": trial.values,
            "windows_s": [[w.start, _num(w.end)] for w in sc.disturbances + sc.obstacles]}


def lost_trial(scenario: Scenario, task: tuple, reason: str) -> dict:
    """The row of a trial whose worker process died (`mmsim.parallel`): a fault, with how it died."""
    trial = task[0]
    return _not_run(_trial_row(apply_trial(scenario, trial), trial), Verdict("fault", reason, None),
                    time.perf_counter())


def _not_run(row: dict, verdict: Verdict, wall0: float) -> dict:
    return {**row, "verdict": verdict.as_dict(), "violations": 0, "min_margin_m": None, "completed": False,
            "progress_fraction": 0.0, "max_rho_A_m": None, "max_rho_B_m": None, "max_path_error_m": None,
            "completed_at_s": None, "max_orientation_error_deg": None, "sim_time_s": 0.0, "wall_time_s": time.perf_counter() - wall0,
            "controller_error": None}


def row_verdict(row: dict) -> Verdict:
    v = row["verdict"]
    return Verdict(v["status"], v["reason"], v["at_s"])


def run_trials(scenario: Scenario, trials: Sequence[Trial], *, controller: str = "guarded",
               ik: str = "analytic", duration: float | None = None, workers: int | None = None,
               ray_address: str | None = None, progress: Progress | None = None) -> list[dict]:
    """Rows of run_trial for every trial, ordered by trial index.

    controller: a name or MODULE:CLASS (a file path is made absolute, so workers find it); workers:
    processes (default os.cpu_count(); 1 runs in this process). ray_address: None for local processes;
    "" for a local Ray runtime; otherwise the address of a Ray cluster (`mmsim.parallel`). progress(done,
    total) is called as trials finish; a trial whose worker process died is a `fault` row (`lost_trial`).
    Raises UsageError for a controller or IK that does not exist.
    """
    from mmsim.control.registry import check_ik, controller_class, portable_spec

    controller_class(controller)  # fail here, once, not in every worker
    check_ik(ik)
    controller = portable_spec(controller)
    tasks = [(trial, controller, ik, duration) for trial in trials]
    try:
        rows = run_parallel(run_trial, scenario, tasks, workers=workers, ray_address=ray_address,
                            progress=progress, what="trial", lost=lost_trial)
    except Interrupted as stop:
        raise SweepInterrupted(sorted((r for r in stop.results if r is not None), key=lambda r: r["index"])) from None
    return sorted(rows, key=lambda r: r["index"])


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a sweep; `rows` are the trials that had finished (ordered by index)."""

    def __init__(self, rows: list[dict]):
        super().__init__()
        self.rows = rows


def aggregate(rows: Sequence[dict]) -> dict:
    """Totals over a sweep's rows (margins and tracking errors in [m], a tool task's orientation error in
    [deg], null where no trial has one) and the
    worst verdict (the shared precedence), whose exit status is the sweep's."""
    def finite(key):
        return [r[key] for r in rows if r.get(key) is not None]

    verdicts = [row_verdict(r) for r in rows]
    counts = {status: sum(1 for v in verdicts if v.status == status)
              for status in ("violated", "fault", "controller_error", "incomplete", "infeasible")}
    return {"violating_trials": sum(1 for r in rows if r["violations"]),
            "faulted_trials": counts["fault"], "controller_error_trials": counts["controller_error"],
            "incomplete_trials": counts["incomplete"], "infeasible_trials": counts["infeasible"],
            "completed_trials": sum(1 for r in rows if r["completed"]),
            "min_margin_m": min(finite("min_margin_m"), default=None),
            "worst_max_rho_A_m": max(finite("max_rho_A_m"), default=None),
            "worst_max_rho_B_m": max(finite("max_rho_B_m"), default=None),
            "worst_max_path_error_m": max(finite("max_path_error_m"), default=None),
            "worst_max_orientation_error_deg": max(finite("max_orientation_error_deg"), default=None),
            "verdict": worst(verdicts).as_dict()}
