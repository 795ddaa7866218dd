"""`mmsim sweep`: randomized trials of one scenario over the ranges its [sweep] table declares.

A `Trial` is drawn from its own random stream, `SeedSequence(seed).spawn(n)[index]`, so trial k is the
same whatever the number of trials and whichever process runs it. `apply_trial` turns it into a scenario;
`run_trial` runs one and returns a JSON-ready row; `run_trials` runs many in worker processes (or on Ray)
and returns the rows ordered by trial index.

Each row carries its trial's verdict (`mmsim.output.verdict`); `aggregate` gives the totals and the worst
verdict, whose exit status is the sweep's. The command line's table is `mmsim.cli.sweep_command`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np

from mmsim.errors import UsageError
from mmsim.output.verdict import Verdict, worst
from mmsim.parallel import Interrupted, Progress, run_parallel
from mmsim.scenario.types import ActuatorWeakness, Disturbance, Obstacle, OdometryNoise, Push, Scenario

MIN_WINDOW_S = 0.1  # [s] a scaled disturbance window is never shorter than this
SEED_BOUND = 2**31  # trial run seeds are drawn from [0, SEED_BOUND)


@dataclasses.dataclass(frozen=True)
class Trial:
    """One draw of a sweep. Per-window tuples list the scenario's disturbances, then its obstacles;
    None where the value does not apply (an obstacle that is always there; a base hold's magnitude)."""

    index: int
    seed: int  # the run's seed (odometry noise)
    base_offset: tuple[float, float, float]  # added to the start pose: dx [m], dy [m], dyaw [rad]
    window_shift: tuple[float | None, ...]  # [s] added to the window's start
    window_scale: tuple[float | None, ...]  # factor on the window's length
    magnitude_scale: tuple[float | None, ...]  # factor per disturbance (force, noise, missing fraction)


def window_names(scenario: Scenario) -> list[str]:
    """Names of the windows in a Trial's per-window tuples, in their order."""
    return ([f"disturbances[{i}] {d.kind}" for i, d in enumerate(scenario.disturbances)]
            + [f"obstacles[{i}] {ob.name}" for i, ob in enumerate(scenario.obstacles)])


def draw_trials(scenario: Scenario, n: int, seed: int) -> list[Trial]:
    """n trials of the scenario's [sweep] ranges; trial k depends only on (seed, k) and the scenario."""
    sw = scenario.sweep
    trials = []
    for index, stream in enumerate(np.random.SeedSequence(seed).spawn(n)):
        rng = np.random.default_rng(stream)
        # A fixed order of draws: every value is drawn, applicable or not, so streams stay aligned.
        run_seed = int(rng.integers(SEED_BOUND))
        a, b = sw.base_offset_xy, sw.base_offset_yaw
        offset = (float(rng.uniform(-a, a)), float(rng.uniform(-a, a)), float(rng.uniform(-b, b)))
        shift, scale, magnitude = [], [], []
        for d in scenario.disturbances:
            shift.append(float(rng.uniform(-sw.disturbance_shift, sw.disturbance_shift)))
            scale.append(float(rng.uniform(*sw.disturbance_duration_scale)))
            m = float(rng.uniform(*sw.disturbance_magnitude_scale))
            magnitude.append(m if isinstance(d, (Push, OdometryNoise, ActuatorWeakness)) else None)
        for ob in scenario.obstacles:
            s = float(rng.uniform(-sw.disturbance_shift, sw.disturbance_shift))
            k = float(rng.uniform(*sw.disturbance_duration_scale))
            shift.append(s if ob.timed else None)
            scale.append(k if math.isfinite(ob.end) else None)
        trials.append(Trial(index, run_seed, offset, tuple(shift), tuple(scale), tuple(magnitude)))
    return trials


def _window(start: float, end: float, shift: float | None, scale: float | None) -> tuple[float, float]:
    """[start, end) moved by shift (kept at t >= 0) and its length scaled (at least MIN_WINDOW_S)."""
    new_start = max(0.0, start + (shift or 0.0))
    if not math.isfinite(end):
        return new_start, end
    length = (end - start) * (1.0 if scale is None else scale)
    return new_start, new_start + max(MIN_WINDOW_S, length)


def _scaled(d: Disturbance, m: float | None) -> Disturbance:
    if m is None:
        return d
    if isinstance(d, Push):
        return dataclasses.replace(d, force=tuple(m * f for f in d.force))
    if isinstance(d, OdometryNoise):
        return dataclasses.replace(d, sigma_xy=m * d.sigma_xy, sigma_yaw=m * d.sigma_yaw,
                                   bias=tuple(m * b for b in d.bias))
    if isinstance(d, ActuatorWeakness):
        missing = min(1.0, max(0.0, m * (1.0 - d.fraction)))
        return dataclasses.replace(d, fraction=1.0 - missing)
    return d


def apply_trial(scenario: Scenario, trial: Trial) -> Scenario:
    """The scenario as the trial perturbs it, with seed = trial.seed.

    The base starts at its pose plus trial.base_offset with the arm's joint angles unchanged; its
    reference stays where it was (a base reference left unset is pinned at the unperturbed base).
    """
    st = scenario.start
    x, y, yaw = st.base_pose
    dx, dy, dyaw = trial.base_offset
    reference = st.base_reference if st.base_reference is not None else (x, y)
    start = dataclasses.replace(st, base_pose=(x + dx, y + dy, yaw + dyaw), base_reference=reference)
    n_d = len(scenario.disturbances)
    n_w = n_d + len(scenario.obstacles)
    if (len(trial.window_shift), len(trial.window_scale), len(trial.magnitude_scale)) != (n_w, n_w, n_d):
        raise UsageError(f"trial {trial.index} was drawn for another scenario: {len(trial.window_shift)} windows "
                         f"and {len(trial.magnitude_scale)} disturbances, {scenario.name!r} has {n_w} and {n_d}")
    disturbances = []
    for i, d in enumerate(scenario.disturbances):
        a, b = _window(d.start, d.end, trial.window_shift[i], trial.window_scale[i])
        disturbances.append(dataclasses.replace(_scaled(d, trial.magnitude_scale[i]), start=a, end=b))
    obstacles: list[Obstacle] = []
    for i, ob in enumerate(scenario.obstacles):
        a, b = _window(ob.start, ob.end, trial.window_shift[n_d + i], trial.window_scale[n_d + i])
        obstacles.append(dataclasses.replace(ob, start=a, end=b))
    return dataclasses.replace(scenario, start=start, disturbances=tuple(disturbances),
                               obstacles=tuple(obstacles), seed=trial.seed)


def _num(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def run_trial(scenario: Scenario, trial: Trial, controller: str = "guarded", ik: str = "analytic",
              duration: float | None = None) -> dict:
    """Run one trial (duration [s]: None for the scenario's) and return its row (strict JSON values)."""
    from mmsim.sim.runner import Runner

    sc = apply_trial(scenario, trial)
    row = {"index": trial.index, "seed": trial.seed,
           "base_dx_m": trial.base_offset[0], "base_dy_m": trial.base_offset[1],
           "base_dyaw_deg": math.degrees(trial.base_offset[2]),
           "window_shift_s": list(trial.window_shift), "window_scale": list(trial.window_scale),
           "magnitude_scale": list(trial.magnitude_scale),
           "windows_s": [[w.start, _num(w.end)] for w in sc.disturbances + sc.obstacles]}
    wall0 = time.perf_counter()
    try:
        summary = Runner(sc, controller=controller, ik=ik).run(duration).summary()
    except UsageError:
        raise
    except Exception as err:  # the trial could not run (its perturbed scenario is not feasible, ...): its row
        reason = f"{type(err).__name__}: {' '.join(str(err).split())}"
        return {**row, "verdict": Verdict("fault", reason, 0.0).as_dict(), "violations": 0, "min_margin_m": None,
                "completed": False, "progress_fraction": 0.0, "max_rho_A_m": None, "max_rho_B_m": None,
                "max_path_error_m": None, "sim_time_s": 0.0, "wall_time_s": time.perf_counter() - wall0,
                "controller_error": None}
    if summary["interrupted"]:  # Ctrl-C in this process: stop the sweep, not only this trial
        raise KeyboardInterrupt
    ws, tr, pr = summary["workspace"], summary["tracking"], summary["progress"]
    return {**row, "verdict": summary["verdict"], "violations": ws["violations"], "min_margin_m": ws["min_margin_m"],
            "completed": pr["completed"], "progress_fraction": pr["fraction"],
            "max_rho_A_m": tr["max_rho_A_m"], "max_rho_B_m": tr["max_rho_B_m"],
            "max_path_error_m": tr["max_path_error_m"],
            "sim_time_s": summary["sim_time_s"], "wall_time_s": summary["wall_time_s"],
            "controller_error": summary["controller_error"]}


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
    total) is called as trials finish. Raises UsageError for a controller or IK that does not exist.
    """
    from mmsim.control.registry import check_ik, controller_class, portable_spec

    controller_class(controller)  # fail here, once, not in every worker
    check_ik(ik)
    controller = portable_spec(controller)
    tasks = [(trial, controller, ik, duration) for trial in trials]
    try:
        rows = run_parallel(run_trial, scenario, tasks, workers=workers, ray_address=ray_address,
                            progress=progress, what="trial")
    except Interrupted as stop:
        raise SweepInterrupted(sorted((r for r in stop.results if r is not None), key=lambda r: r["index"])) from None
    return sorted(rows, key=lambda r: r["index"])


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a sweep; `rows` are the trials that had finished (ordered by index)."""

    def __init__(self, rows: list[dict]):
        super().__init__()
        self.rows = rows


def aggregate(rows: Sequence[dict]) -> dict:
    """Totals over a sweep's rows (margins and tracking errors in [m], null where no trial has one) and the
    worst verdict (the shared precedence), whose exit status is the sweep's."""
    def finite(key):
        return [r[key] for r in rows if r[key] is not None]

    verdicts = [row_verdict(r) for r in rows]
    counts = {status: sum(1 for v in verdicts if v.status == status) for status in ("violated", "fault", "incomplete")}
    return {"violating_trials": sum(1 for r in rows if r["violations"]),
            "faulted_trials": counts["fault"], "incomplete_trials": counts["incomplete"],
            "completed_trials": sum(1 for r in rows if r["completed"]),
            "min_margin_m": min(finite("min_margin_m"), default=None),
            "worst_max_rho_A_m": max(finite("max_rho_A_m"), default=None),
            "worst_max_rho_B_m": max(finite("max_rho_B_m"), default=None),
            "worst_max_path_error_m": max(finite("max_path_error_m"), default=None),
            "verdict": worst(verdicts).as_dict()}
