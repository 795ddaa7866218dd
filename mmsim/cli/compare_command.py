"""`mmsim compare [SCENARIO ...] --controllers A,B,...`: every scenario under every controller, in worker
processes, the table of their outcomes (printed, and `--out` as Markdown, CSV or JSON), and `--plot`.

Everything is checked before anything runs (exit 2, one line): the scenarios (each loaded and checked
against the robot), the controllers, the IK, the outputs' extensions and folders (none a scenario file),
matplotlib for `--plot`. An output that cannot be written after the runs is one line, the others written, exit
status 4 unless the verdict's is already non-zero.
The exit status is the worst verdict's, as for `mmsim check`: 0 when every run held and completed. Ctrl-C or
SIGTERM stops the runs: the outputs are written with the finished ones, the others `interrupted` (not run),
exit status 130.
"""

from __future__ import annotations

import argparse
import time

from mmsim.cli.common import (check_distinct_outputs, check_not_inputs, check_output, pin_outputs, positive_float,
                              positive_int, say_failed_outputs, say_why, sigterm_as_interrupt, write_outputs)
from mmsim.output.verdict import Verdict
from mmsim.terminal import ProgressLine

DEFAULT_CONTROLLERS = "printed,paper,guarded"


def add_compare_parser(sub) -> None:
    from mmsim.control.registry import IK_NAMES

    p = sub.add_parser("compare", help="every scenario under every controller: a table and a picture",
                       description="Run every scenario named (default: those `mmsim check` runs) under every "
                       "controller, in worker processes, and tabulate the verdicts, violating steps, worst "
                       "excursion or smallest margin, path error and completion time. Exit status: the worst "
                       "verdict's (0 only when every run held the workspace and completed its path).")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="scenario files or shipped names (default: the checkout's scenarios/ inside an mmsim "
                   "checkout, else the installed ones)")
    p.add_argument("--controllers", default=DEFAULT_CONTROLLERS, metavar="A,B,...",
                   help="comma-separated: guarded, paper, printed, resolved_rate, whole_body_mink or MODULE:CLASS "
                   f"(default {DEFAULT_CONTROLLERS})")
    p.add_argument("--ik", choices=IK_NAMES, default="analytic",
                   help="the arm's IK in every run, as for `mmsim run` (default analytic)")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="simulated seconds of every run (default: each scenario's duration)")
    p.add_argument("--workers", type=positive_int, metavar="K",
                   help="processes that run the runs, this one included (default: the number of CPUs)")
    p.add_argument("--out", metavar="TABLE.md|.csv|.json",
                   help="write the table; the extension decides the format (JSON holds every run's series too)")
    p.add_argument("--plot", metavar="OUT.png|.pdf|.svg",
                   help="one row per scenario: the shoulder-wrist distance against [P_min, P_max] and the path "
                   "error over time, per controller (needs matplotlib)")


def _controllers(text: str) -> list[str]:
    from mmsim.errors import UsageError

    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise UsageError(f"--controllers {text}: an empty name (a comma too many?)")
    return names


def compare(args: argparse.Namespace) -> int:
    from mmsim.cli.check_command import _shown
    from mmsim.compare import CompareInterrupted, check_controllers, compare as run_compare, verdict_of
    from mmsim.control.registry import check_ik
    from mmsim.errors import UsageError
    from mmsim.output.compare_table import markdown, table_format
    from mmsim.scenario.loader import load_scenario, with_overrides
    from mmsim.scenario.shipped import scenario_dir, scenario_files
    from mmsim.sim.runner import Runner

    controllers = _controllers(args.controllers)
    check_controllers(controllers)
    check_ik(args.ik)
    pin_outputs(args, ("out", "plot"))
    fmt = None
    if args.out:
        fmt = table_format(args.out)
        check_output(args.out, "--out")
    if args.plot:
        from mmsim.output.plotting import check_plot_output

        check_plot_output(args.plot)
        check_output(args.plot, "--plot")
    outputs = [("--out", args.out), ("--plot", args.plot)]
    check_distinct_outputs(outputs)
    paths = list(args.scenarios)
    if not paths:
        folder = scenario_dir()
        paths = scenario_files(folder)
        if not paths:
            raise UsageError(f"no scenario files (*.toml) in {folder}")
        print(f"mmsim: comparing {len(paths)} scenarios in {_shown(folder)}", flush=True)
    scenarios = [with_overrides(load_scenario(p), duration=args.duration) for p in paths]
    check_not_inputs(outputs, [sc.source for sc in scenarios])
    names = [sc.name for sc in scenarios]
    if len(set(names)) < len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise UsageError(f"scenario {twice[0]} is named twice (each scenario is a row of the table)")
    for sc in scenarios:  # the robot can do each one (the runs' own check, made here before any runs)
        Runner(sc)

    n = len(scenarios) * len(controllers)
    bar = ProgressLine(lambda done, total: f"compare: {done:.0f} / {total:.0f} runs")
    sigterm_as_interrupt()
    wall0 = time.perf_counter()
    interrupted = False
    try:
        rows = run_compare(scenarios, controllers, ik=args.ik, workers=args.workers, progress=bar)
    except CompareInterrupted as stop:
        rows, interrupted = stop.rows, True
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    verdict = verdict_of(rows)
    unfinished = sum(1 for r in rows if r["verdict"]["status"] == "interrupted")
    if interrupted:
        verdict = Verdict("interrupted", f"the comparison was interrupted (Ctrl-C or SIGTERM) after {n - unfinished} "
                          f"of {n} runs; the finished ones are kept, {unfinished} did not run to the end", None)
    print(markdown(rows), end="")
    failed = [r for r in rows if r["verdict"]["status"] != "ok"]
    print(f"compare: {_count(len(scenarios), 'scenario')} x {_count(len(controllers), 'controller')} [ik {args.ik}]: "
          f"{n - len(failed)} of {n} runs held and completed; {wall:.1f} s wall")
    payload = {"scenarios": names, "controllers": controllers, "ik": args.ik, "duration_s": args.duration,
               "wall_time_s": wall, "exit_status": verdict.exit_status, "verdict": verdict.as_dict(),
               "interrupted": interrupted, "runs": rows}
    status = say_failed_outputs(_write_outputs(args, payload, fmt), verdict.exit_status)
    if interrupted:
        say_why(verdict)
    elif failed:
        first = next(r for r in rows if r["verdict"]["status"] == verdict.status)
        say_why(verdict, who=f"{len(failed)} of {n} runs failed; worst: {first['scenario']} under "
                f"{first['controller']}: ")
    return status


def _write_outputs(args: argparse.Namespace, payload: dict, fmt: str | None) -> list[str]:
    """--out and --plot, each on its own; the sentences of those that could not be written."""
    from mmsim.output.compare_table import render
    from mmsim.output.files import write_atomic

    writes = []
    if args.out:
        text = render(payload, fmt)
        writes.append((f"the table {args.out}", lambda: write_atomic(args.out, lambda f: f.write(text.encode()))))
    if args.plot:
        def plot() -> None:
            from mmsim.output.compare_plot import plot_compare

            plot_compare(payload, args.plot)

        writes.append((f"the plot {args.plot}", plot))
    return write_outputs(writes)


def _count(n: int, word: str) -> str:
    return f"{n} {word}{'s' * (n != 1)}"
