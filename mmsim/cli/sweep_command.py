"""`mmsim sweep SCENARIO --trials N`: randomized trials, a table of the worst, and the per-trial JSON. The
outputs are checked before the trials and written each on its own after them, as `mmsim run`'s."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence

from mmsim.cli.common import (check_distinct_outputs, check_not_inputs, check_output, controller_files, pin_outputs,
                              say_failed_outputs, say_why, sigterm_as_interrupt, write_outputs)
from mmsim.output.verdict import STATUSES, Verdict
from mmsim.terminal import ProgressLine

WORST_SHOWN = 10  # trials listed when there are more than TABLE_ALL
TABLE_ALL = 20  # up to this many trials, the table lists every one
REASONS_SHOWN = 10  # failing trials whose reason is printed

_COLUMNS = (("trial", 5), ("seed", 10), ("dx mm", 7), ("dy mm", 7), ("dyaw deg", 8), ("violations", 10),
            ("margin mm", 9), ("path %", 6), ("sim s", 6))
HEADER = " ".join(f"{name:>{width}s}" for name, width in _COLUMNS) + "  status"


def _line(row: dict, drawn: Sequence[str] = ()) -> str:
    margin = "n/a" if row["min_margin_m"] is None else f"{1000 * row['min_margin_m']:.1f}"
    values = (f"{row['index']:d}", f"{row['seed']:d}", f"{1000 * row['base_dx_m']:+.1f}",
              f"{1000 * row['base_dy_m']:+.1f}", f"{row['base_dyaw_deg']:+.1f}", f"{row['violations']:d}",
              margin, f"{100 * row['progress_fraction']:.1f}", f"{row['sim_time_s']:.1f}")
    status = row["verdict"]["status"]
    parameters = row.get("parameters", {})
    return (" ".join(f"{v:>{w}s}" for v, (_, w) in zip(values, _COLUMNS))
            + "".join(f" {parameters[n]:>{_width(n)}.4g}" for n in drawn)
            + f"  {'ok' if status == 'ok' else status.upper()}")


def _width(name: str) -> int:
    return max(8, len(name))


def _header(drawn: Sequence[str]) -> str:
    """HEADER with a column for each drawn controller or task parameter (in SWEPT's units) before the status."""
    columns = "".join(f" {n:>{_width(n)}s}" for n in drawn)
    return HEADER.replace("  status", columns + "  status")


def _rank(row: dict) -> tuple:
    """Worst first: by the verdicts' precedence, then the smallest margin."""
    margin = row["min_margin_m"]
    return (STATUSES.index(row["verdict"]["status"]), margin if margin is not None else -math.inf)


def format_table(rows: Sequence[dict]) -> list[str]:
    """Every trial, or, beyond TABLE_ALL of them, the WORST_SHOWN worst; the drawn parameters' values after
    the fixed columns."""
    drawn = list(rows[0].get("parameters", {})) if rows else []
    if len(rows) <= TABLE_ALL:
        return [_header(drawn)] + [_line(r, drawn) for r in rows]
    worst = sorted(rows, key=_rank)[:WORST_SHOWN]
    return [f"the {WORST_SHOWN} worst of {len(rows)} trials:", _header(drawn)] + [_line(r, drawn) for r in worst]


def sweep(args: argparse.Namespace) -> int:
    from mmsim.scenario.loader import load_scenario, with_overrides
    from mmsim.scenario.types import Sweep
    from mmsim.sweep import SweepInterrupted, aggregate, draw_trials, run_trials

    sigterm_as_interrupt()  # from the start: a SIGTERM during the set-up is an interrupt too
    pin_outputs(args, ("out", "plot", "junit"))
    outputs = [("--out", args.out), ("--plot", args.plot), ("--junit", args.junit)]
    for flag, path in outputs:
        check_output(path, flag)
    check_distinct_outputs(outputs)
    if args.plot:
        from mmsim.output.sweep_plot import check_plotting

        check_plotting(args.plot)
    scenario = with_overrides(load_scenario(args.scenario), duration=args.duration)
    check_not_inputs(outputs, [scenario.source, *controller_files([args.controller])])
    if scenario.sweep == Sweep():
        sys.stderr.write(f"mmsim: note: {args.scenario} declares no [sweep] ranges; the trials differ only "
                         "in their noise seed\n")
    trials = draw_trials(scenario, args.trials, args.seed)
    bar = ProgressLine(lambda done, total: f"sweep: {done:.0f} / {total:.0f} trials")
    started, wall0 = time.time(), time.perf_counter()
    interrupted = None  # the indices of the trials not finished, when the sweep was interrupted
    try:
        rows = run_trials(scenario, trials, controller=args.controller, ik=args.ik, workers=args.workers,
                          ray_address=args.ray, progress=bar)
    except SweepInterrupted as stop:
        rows = stop.rows
        done = {r["index"] for r in rows}
        interrupted = [t.index for t in trials if t.index not in done]
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    totals = aggregate(rows)
    verdict = Verdict(**totals["verdict"])
    if interrupted is not None:
        verdict = Verdict("interrupted", f"the sweep was interrupted (Ctrl-C or SIGTERM) after {len(rows)} of "
                                         f"{len(trials)} trials; the finished ones are kept, {len(interrupted)} "
                                         "did not run to the end", None)
        totals["verdict"] = verdict.as_dict()

    def mm(x):
        return "n/a" if x is None else f"{1000 * x:.1f} mm"

    def m(x):
        return "n/a" if x is None else f"{x:.3f} m"

    not_run = f"{totals['infeasible_trials']} infeasible (not run), " if totals["infeasible_trials"] else ""
    raised = totals["controller_error_trials"]
    raised = f"{raised} controller error{'s' if raised != 1 else ''}, " if raised else ""
    print("\n".join(format_table(rows)))
    print(f"{scenario.name} [{args.controller}, ik {args.ik}], seed {args.seed}: {len(rows)} trials, "
          f"{totals['violating_trials']} violating, {totals['faulted_trials']} faulted, {raised}"
          f"{totals['incomplete_trials']} incomplete, {not_run}{totals['completed_trials']} completed; min margin "
          f"{mm(totals['min_margin_m'])}, worst rho_A {m(totals['worst_max_rho_A_m'])}, rho_B "
          f"{m(totals['worst_max_rho_B_m'])}, path error {mm(totals['worst_max_path_error_m'])}; {wall:.1f} s wall")
    failing = sorted((r for r in rows if r["verdict"]["status"] != "ok"), key=_rank)
    for row in failing[:REASONS_SHOWN]:
        print(f"  trial {row['index']}: {row['verdict']['status']}: {row['verdict']['reason']}")
    failed = []
    if args.out or args.plot or args.junit:
        failed = _write_outputs(args, _payload(args, scenario, rows, totals, verdict, wall, interrupted), started)
    status = say_failed_outputs(failed, verdict.exit_status)
    if interrupted is not None:
        say_why(verdict)
    elif failing:
        say_why(verdict, who=f"{len(failing)} of {len(rows)} trials failed; worst: ")
    return status


def _payload(args: argparse.Namespace, scenario, rows: list[dict], totals: dict, verdict: Verdict, wall: float,
             interrupted: list[int] | None) -> dict:
    """What --out writes, --plot draws and --junit reports."""
    from mmsim.sweep import window_names

    sw = scenario.sweep
    return {
        "scenario": scenario.name, "source": scenario.source, "controller": args.controller,
        "ik": args.ik, "seed": args.seed, "n_trials": len(rows), "duration_s": scenario.duration,
        "ray": args.ray is not None, "wall_time_s": wall, "exit_status": verdict.exit_status,
        "interrupted": interrupted is not None, "unfinished_trials": interrupted or [],
        "sweep": {"base_offset_xy_m": sw.base_offset_xy, "base_offset_yaw_deg": math.degrees(sw.base_offset_yaw),
                  "disturbance_shift_s": sw.disturbance_shift,
                  "disturbance_duration_scale": list(sw.disturbance_duration_scale),
                  "disturbance_magnitude_scale": list(sw.disturbance_magnitude_scale),
                  "parameters": {name: [lo, hi] for name, lo, hi in sw.parameters}},
        "windows": window_names(scenario), "aggregate": totals, "trials": rows}


def _write_outputs(args: argparse.Namespace, payload: dict, started: float) -> list[str]:
    """--out, --plot and --junit, each on its own; the sentences of those that could not be written."""
    from mmsim.output.files import write_json_atomic

    writes = []
    if args.out:
        writes.append((f"the trials table {args.out}", lambda: write_json_atomic(args.out, payload)))
    if args.plot:
        def plot() -> None:
            from mmsim.output.sweep_plot import plot_sweep

            plot_sweep(payload, args.plot)

        writes.append((f"the plot {args.plot}", plot))
    if args.junit:
        def junit() -> None:
            from mmsim.output.junit import sweep_suite, write_report

            write_report(args.junit, "mmsim sweep", [sweep_suite(payload)], started)

        writes.append((f"the JUnit report {args.junit}", junit))
    return write_outputs(writes)
