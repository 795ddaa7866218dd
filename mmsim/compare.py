"""`mmsim compare`: every scenario under every controller, in worker processes (`mmsim.parallel`), and one
row per run with its verdict, workspace, path error and completion, all measured on the simulated state.

    rows = compare([load_scenario("line"), load_scenario("u_turn")], ["guarded", "paper"], workers=2)

A row is JSON-ready (strict: null where a value does not exist) and carries a coarse series of the run
for the picture: per SERIES_DT_S bin of simulated time, the smallest and largest shoulder-wrist distance
over its physics steps (so an excursion of one step still shows) and the largest path error. The tables
(Markdown, CSV, JSON) are `mmsim.output.compare_table`, the picture `mmsim.output.compare_plot`;
`verdict_of` gives the worst verdict, whose exit status is the command's (as for `mmsim check`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from mmsim.errors import MmsimError, UsageError
from mmsim.output.verdict import Verdict, worst
from mmsim.parallel import Interrupted, Progress, run_parallel
from mmsim.scenario.types import Scenario

SERIES_DT_S = 0.1  # [s] the bin of a row's series
SERIES_DECIMALS = 5  # metres to 10 um in the series (keeps --out small)


def controller_labels(specs: Sequence[str]) -> list[str]:
    """The column names: a short name as given, a `MODULE:CLASS` by its CLASS (the whole reference where
    two classes share a name)."""
    short = [s.rpartition(":")[2] for s in specs]
    return [s if ":" not in s or short.count(c) > 1 else c for s, c in zip(specs, short)]


def check_controllers(specs: Sequence[str]) -> list[str]:
    """The controllers resolved once, in this process, and made portable for the workers (UsageError)."""
    from mmsim.control.registry import controller_class, portable_spec

    if not specs:
        raise UsageError("--controllers: no controller named")
    seen: dict[object, str] = {}
    for spec in specs:
        cls = controller_class(spec)
        if cls in seen:  # by the class: a name and its MODULE:CLASS are one controller
            same = "" if seen[cls] == spec else f" (as {seen[cls]})"
            raise UsageError(f"--controllers: {spec} is named twice{same}")
        seen[cls] = spec
    return [portable_spec(s) for s in specs]


def _binned(a: np.ndarray, n: int, fn) -> list[float]:
    """fn over consecutive bins of n samples (the last one shorter), as rounded floats."""
    if not a.size:
        return []
    edges = np.arange(0, a.size, n)
    return np.round(fn.reduceat(a.astype(np.float64), edges), SERIES_DECIMALS).tolist()


def _cell(sc: Scenario, spec: str, label: str, ik: str) -> dict:
    """What a row says of its run, whatever became of it."""
    return {"scenario": sc.name, "source": sc.source, "controller": label, "spec": spec, "ik": ik,
            "tool_task": sc.tool is not None}


def _not_run(row: dict, verdict: Verdict, wall: float) -> dict:
    """The row of a run that gave no summary: the keys of a run's row, null where a value does not exist."""
    return {**row, "verdict": verdict.as_dict(), "violations": 0, "min_margin_m": None, "worst_excursion_m": None,
            "max_path_error_m": None, "rms_path_error_m": None, "completed": False, "completed_at_s": None,
            "progress_fraction": 0.0, "max_rho_A_m": None, "sim_time_s": 0.0, "physics_steps": 0,
            "P_min_m": None, "P_max_m": None, "wall_time_s": wall, "ik_max_difference_rad_s": None,
            "max_orientation_error_deg": None, "rms_orientation_error_deg": None, "max_tool_path_error_m": None,
            "series": {"dt_s": SERIES_DT_S, "P_lo_m": [], "P_hi_m": [], "path_error_m": []}}


def lost_cell(scenarios: Sequence[Scenario], task: tuple, reason: str) -> dict:
    """The row of a run whose worker process died (`mmsim.parallel`): a fault, with how it died."""
    index, spec, label, ik, _ = task
    return _not_run(_cell(scenarios[index], spec, label, ik), Verdict("fault", reason, None), 0.0)


def _unfinished(scenarios: Sequence[Scenario], task: tuple) -> dict:
    """The row of a run an interrupt left unfinished (or not started): interrupted, not run."""
    index, spec, label, ik, _ = task
    why = "not run: the comparison was interrupted (Ctrl-C or SIGTERM) before this run finished"
    return _not_run(_cell(scenarios[index], spec, label, ik), Verdict("interrupted", why, None), 0.0)


class CompareInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a comparison; `rows` are every run's, as `compare` gives them, those that
    had not finished `interrupted` (not run)."""

    def __init__(self, rows: list[dict]):
        super().__init__()
        self.rows = rows


def run_cell(scenarios: Sequence[Scenario], index: int, spec: str, label: str, ik: str,
             duration: float | None) -> dict:
    """Run scenarios[index] under one controller and return its row (duration [s]: None for the scenario's)."""
    from mmsim.sim.runner import Runner

    sc = scenarios[index]
    wall0 = time.perf_counter()
    row = _cell(sc, spec, label, ik)
    try:
        result = Runner(sc, controller=spec, ik=ik).run(duration)
    except UsageError:
        raise
    except MmsimError as err:  # the run could not start (the controller refused the scenario, ...)
        return _not_run(row, Verdict("fault", f"{type(err).__name__}: {err}", 0.0), time.perf_counter() - wall0)
    s = result.summary()
    if s["interrupted"]:  # Ctrl-C in this process: stop the comparison, not only this run
        raise KeyboardInterrupt
    ws, tr, pr = s["workspace"], s["tracking"], s["progress"]
    per_bin_steps = max(1, round(SERIES_DT_S / result.sim_dt))
    per_bin_ticks = max(1, round(SERIES_DT_S / result.ctrl_dt))
    margin = ws["min_margin_m"]
    return {**row, "verdict": s["verdict"], "violations": ws["violations"], "min_margin_m": margin,
            "worst_excursion_m": -margin if ws["violations"] and margin is not None else None,
            "max_path_error_m": tr["max_path_error_m"], "rms_path_error_m": tr["rms_path_error_m"],
            "completed": pr["completed"], "completed_at_s": pr["completed_at_s"], "progress_fraction": pr["fraction"],
            "max_rho_A_m": tr["max_rho_A_m"], "sim_time_s": s["sim_time_s"], "physics_steps": s["physics_steps"],
            "P_min_m": ws["P_min_m"], "P_max_m": ws["P_max_m"], "wall_time_s": time.perf_counter() - wall0,
            "ik_max_difference_rad_s": s.get("ik_difference", {}).get("max_rad_s"),  # --ik both only
            # A tool task's: the simulated tool frame against the task's, and the tool point to its path.
            "max_orientation_error_deg": tr.get("max_orientation_error_deg"),
            "rms_orientation_error_deg": tr.get("rms_orientation_error_deg"),
            "max_tool_path_error_m": tr.get("max_tool_path_error_m"),
            "series": {"dt_s": SERIES_DT_S,
                       "P_lo_m": _binned(result.P_step, per_bin_steps, np.minimum),
                       "P_hi_m": _binned(result.P_step, per_bin_steps, np.maximum),
                       "path_error_m": _binned(result.path_error, per_bin_ticks, np.maximum)}}


def compare(scenarios: Sequence[Scenario], controllers: Sequence[str], *, ik: str = "analytic",
            duration: float | None = None, workers: int | None = None, ray_address: str | None = None,
            progress: Progress | None = None) -> list[dict]:
    """One row of `run_cell` per (scenario, controller), scenario-major in the order given.

    controllers: names or MODULE:CLASS references (UsageError for one that does not exist, or is named
    twice); ik: as for `mmsim run` (`both` controls with the analytic inverse and reports mink's difference);
    workers, ray_address, progress: as for `mmsim.parallel.run_parallel`. A run whose worker process died is a
    `fault` row (`lost_cell`); Ctrl-C or SIGTERM raises `CompareInterrupted` with the rows.
    """
    from mmsim.control.registry import check_ik

    check_ik(ik)
    labels = controller_labels(controllers)
    specs = check_controllers(controllers)
    scenarios = tuple(scenarios)
    tasks = [(i, spec, label, ik, duration) for i in range(len(scenarios)) for spec, label in zip(specs, labels)]
    # The longest runs first, so that no worker is left with one at the end.
    order = sorted(range(len(tasks)), key=lambda k: -(duration or scenarios[tasks[k][0]].duration))
    try:
        rows = run_parallel(run_cell, scenarios, [tasks[k] for k in order], workers=workers,
                            ray_address=ray_address, progress=progress, what="run", lost=lost_cell)
    except Interrupted as stop:
        by_task = dict(zip(order, stop.results))
        raise CompareInterrupted([by_task[k] or _unfinished(scenarios, tasks[k]) for k in range(len(tasks))]) from None
    by_task = dict(zip(order, rows))
    return [by_task[k] for k in range(len(tasks))]


def row_verdict(row: dict) -> Verdict:
    v = row["verdict"]
    return Verdict(v["status"], v["reason"], v["at_s"])


def verdict_of(rows: Sequence[dict]) -> Verdict:
    """The comparison's verdict: the worst of its runs' (the shared precedence)."""
    return worst(row_verdict(r) for r in rows)
