"""`mmsim check [SCENARIO ...]`: run scenarios and fail if any violates the workspace or fails its task. The
`--junit` report is checked before the runs (its folder, not a scenario file) and, when it cannot be written
after them, is one line and exit status 4, as `mmsim run`'s outputs."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from mmsim.cli.common import (check_not_inputs, check_output, controller_files, pin_outputs, say_failed_outputs,
                              sigterm_as_interrupt, write_outputs)
from mmsim.errors import EXIT_INTERRUPTED


def _shown(folder: Path) -> str:
    """The folder relative to the current one when it is inside it, else absolute; with a trailing slash."""
    folder = folder.resolve()
    try:
        folder = folder.relative_to(Path.cwd().resolve())
    except ValueError:
        pass
    return os.path.join(str(folder), "")


def closing_line(names: list[str], outcomes: list) -> str:
    """How many of the scenarios (names) held, and which did not and how; outcomes: those run, in order."""
    n, held = len(names), sum(o.held for o in outcomes)
    line = f"mmsim: {held} of {n} scenario{'s' * (n != 1)} held"
    failed = [f"{name} ({o.failure})" for name, o in zip(names, outcomes) if not o.held]
    if len(failed) == 1:
        line += f"; {failed[0].replace(' (', ' did not (', 1)}"
    elif failed:
        line += f"; {', '.join(failed[:-1])} and {failed[-1]} did not"
    if len(outcomes) < n:
        line += f"; {n - len(outcomes)} not run"
    return line


def check(args: argparse.Namespace) -> int:
    import dataclasses
    import time

    from mmsim.errors import UsageError
    from mmsim.scenario.loader import load_scenario
    from mmsim.scenario.shipped import scenario_dir, scenario_files
    from mmsim.testing import check_settings, judge, runner_for, worst_failure

    sigterm_as_interrupt()  # from the start: a SIGTERM while the scenarios load is an interrupt too
    pin_outputs(args, ("junit",))
    check_output(args.junit, "--junit")
    paths = list(args.scenarios)
    if not paths:  # the checkout's scenarios/ or the installed ones: say which
        folder = scenario_dir()
        paths = scenario_files(folder)
        if not paths:
            raise UsageError(f"no scenario files (*.toml) in {folder}")
        n = len(paths)
        print(f"mmsim: checking {n} scenario{'s' * (n != 1)} in {_shown(folder)}", flush=True)
    scenarios = [load_scenario(p) for p in paths]  # all, before running
    # Each scenario's [check] table, the flags in its place where given; every input checked first.
    checks = [check_settings(sc, controller=args.controller, ik=args.ik, duration=args.duration) for sc in scenarios]
    check_not_inputs([("--junit", args.junit)], [sc.source for sc in scenarios]
                     + controller_files([c.controller for c in checks]))
    runners = [runner_for(sc, c) for sc, c in zip(scenarios, checks)]
    started = time.time()
    outcomes = []
    for sc, runner, settings in zip(scenarios, runners, checks):
        outcome = judge(runner.run(), settings)
        outcomes.append(outcome)
        summary, v = outcome.result.summary(), outcome.result.verdict
        ws, pr = summary["workspace"], summary["progress"]
        margin = "n/a" if ws["min_margin_m"] is None else f"{ws['min_margin_m'] * 1000:7.1f} mm"
        word = "ok" if outcome.held else outcome.failure.upper()
        print(f"{word:11s} {sc.name:16s} violations {ws['violations']:6d}  min margin {margin}  "
              f"path {100 * pr['fraction']:5.1f} %  {summary['sim_time_s']:6.1f} s")
        if not outcome.held:
            print(f"            {outcome.reason}")
        failure = outcome.result.controller_failure
        if args.debug and failure and failure["traceback"]:
            print("            the controller's traceback (most recent call last):\n" + "".join(failure["traceback"]))
        if v.exit_status == EXIT_INTERRUPTED:
            break
    failed = []
    if args.junit:
        from mmsim.output.junit import not_run_suite, scenario_suite, write_report

        suites = [scenario_suite(o.result.summary(), o.failure, o.reason, dataclasses.asdict(c), sc.source)
                  for sc, c, o in zip(scenarios, checks, outcomes)]
        suites += [not_run_suite(sc.name, sc.source, "not run: the check was interrupted")
                   for sc in scenarios[len(outcomes):]]
        failed = write_outputs([(f"the JUnit report {args.junit}",
                                 lambda: write_report(args.junit, "mmsim check", suites, started))])
    worst = worst_failure(outcomes)
    line = closing_line([sc.name for sc in scenarios], outcomes)
    print(line, file=sys.stderr if worst is not None else sys.stdout)
    return say_failed_outputs(failed, 0 if worst is None else worst.exit_status)
