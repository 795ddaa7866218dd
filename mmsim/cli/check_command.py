"""`mmsim check [SCENARIO ...]`: run scenarios and fail if any violates the workspace or fails its task."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from mmsim.cli.common import say_why, sigterm_as_interrupt
from mmsim.errors import EXIT_INTERRUPTED
from mmsim.output.verdict import worst


def _shown(folder: Path) -> str:
    """The folder relative to the current one when it is inside it, else absolute; with a trailing slash."""
    folder = folder.resolve()
    try:
        folder = folder.relative_to(Path.cwd().resolve())
    except ValueError:
        pass
    return os.path.join(str(folder), "")


def check(args: argparse.Namespace) -> int:
    from mmsim.errors import UsageError
    from mmsim.scenario.loader import load_scenario, with_overrides
    from mmsim.scenario.shipped import scenario_dir, scenario_files
    from mmsim.sim.runner import Runner

    paths = list(args.scenarios)
    if not paths:  # the checkout's scenarios/ or the installed ones: say which
        folder = scenario_dir()
        paths = scenario_files(folder)
        if not paths:
            raise UsageError(f"no scenario files (*.toml) in {folder}")
        n = len(paths)
        print(f"mmsim: checking {n} scenario{'s' * (n != 1)} in {_shown(folder)}", flush=True)
    scenarios = [with_overrides(load_scenario(p), duration=args.duration) for p in paths]  # all, before running
    runners = [Runner(sc, controller=args.controller, ik=args.ik) for sc in scenarios]  # every input checked first
    sigterm_as_interrupt()
    verdicts = []
    for sc, runner in zip(scenarios, runners):
        result = runner.run()
        summary, v = result.summary(), result.verdict
        verdicts.append(v)
        ws, pr = summary["workspace"], summary["progress"]
        margin = "n/a" if ws["min_margin_m"] is None else f"{ws['min_margin_m'] * 1000:7.1f} mm"
        word = "ok" if v.status == "ok" else v.status.upper()
        print(f"{word:11s} {sc.name:16s} violations {ws['violations']:6d}  min margin {margin}  "
              f"path {100 * pr['fraction']:5.1f} %  {summary['sim_time_s']:6.1f} s")
        if v.status != "ok":
            print(f"            {v.reason}")
        failure = result.controller_failure
        if args.debug and failure and failure["traceback"]:
            print("            the controller's traceback (most recent call last):\n" + "".join(failure["traceback"]))
        if v.exit_status == EXIT_INTERRUPTED:
            break
    total = worst(verdicts)
    failed = sum(1 for v in verdicts if v.status != "ok")
    if failed:
        say_why(total, who=f"{failed} of {len(scenarios)} scenarios failed; worst: ")
    return total.exit_status
