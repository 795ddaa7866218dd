"""The `mmsim` command line (also `python -m mmsim`).

Exit status: 0 success; 1 the workspace was violated or the run failed its task; 2 bad input (usage, a
scenario file), with a one-line message; 3 a simulation fault, with the simulated time; 130 interrupted
(Ctrl-C or SIGTERM: the recording and the summary are finished first).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from pathlib import Path

from mmsim.terminal import ProgressLine, bar_of

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_FAULT, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(EXIT_BAD_INPUT)


def _build_parser() -> argparse.ArgumentParser:
    from mmsim.runner import CONTROLLERS, IK_MODES

    parser = _Parser(
        prog="mmsim",
        description="Coordinated trajectory following for an XR4000 base with a Puma560 arm, on MuJoCo.",
        epilog="Exit status: 0 success, 1 workspace violated or task failed, 2 bad input, "
        "3 simulation fault, 130 interrupted.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def controller_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--controller", choices=CONTROLLERS, default="guarded",
                       help="guarded (default): the paper's controller with the workspace safety filter, the "
                       "reference governor and separation regulation; paper: the printed algorithm with the "
                       "corrections of NOTES section 3 only")
        p.add_argument("--ik", choices=IK_MODES, default="analytic",
                       help="arm joint velocities from the analytic inverse Jacobian (default), from mink, or "
                       "both (control with the analytic inverse, solve with mink every tick, report the difference)")
        p.add_argument("--duration", type=_positive_float, metavar="S",
                       help="simulated seconds (default: the scenario's duration)")

    run = sub.add_parser("run", help="run one scenario headless", description="Run one scenario headless.")
    run.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file (see scenarios/README.md)")
    run.add_argument("--rrd", metavar="OUT.rrd", help="record to a rerun .rrd file (open it with `rerun OUT.rrd`)")
    run.add_argument("--spawn", action="store_true", help="open a rerun viewer and stream to it")
    run.add_argument("--connect", nargs="?", const="", metavar="URL",
                     help="stream to a running rerun viewer (default URL: rerun's default)")
    run.add_argument("--plot", metavar="OUT.png", help="draw the paper's Figures 3 and 4 (needs matplotlib)")
    run.add_argument("--summary", metavar="OUT.json", help="write the summary JSON here (atomically)")
    run.add_argument("--seed", type=_nonneg_int, metavar="N", help="random seed (default: the scenario's)")
    run.add_argument("--quiet", action="store_true", help="no progress bar and no closing summary")
    controller_options(run)

    check = sub.add_parser("check", help="run scenarios and fail if any violates the workspace",
                           description="Run the shipped scenarios (or those named); exit 1 if any violates the "
                           "workspace or does not complete its path.")
    check.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="scenario files (default: all shipped)")
    controller_options(check)

    sweep = sub.add_parser("sweep", help="randomized trials of one scenario",
                           description="Randomized trials over the ranges the scenario's [sweep] table declares.")
    sweep.add_argument("scenario", metavar="SCENARIO.toml")
    sweep.add_argument("--trials", type=_positive_int, required=True, metavar="N", help="number of trials")
    sweep.add_argument("--workers", type=_positive_int, metavar="K",
                       help="worker processes (default: the number of CPUs)")
    sweep.add_argument("--seed", type=_nonneg_int, default=0, metavar="S", help="seed of the trial draws (default 0)")
    sweep.add_argument("--out", metavar="TRIALS.json", help="per-trial table as JSON (default: print only)")
    sweep.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                       help="run the trials on a Ray cluster (extra `cluster`); a local Ray runtime without ADDRESS")
    controller_options(sweep)
    return parser


def _number(kind: type, minimum: float, inclusive: bool):
    """An argparse type: a finite `kind` (int or float) above `minimum` (or equal, when inclusive)."""
    word = "a whole number" if kind is int else "a number"
    bound = f">= {minimum:g}" if inclusive else f"> {minimum:g}"

    def parse(text: str):
        try:
            x = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {word}: {text!r}") from None
        if not math.isfinite(x) or x < minimum or (x == minimum and not inclusive):
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text!r}")
        return x

    return parse


_positive_float = _number(float, 0.0, inclusive=False)
_positive_int = _number(int, 0, inclusive=False)
_nonneg_int = _number(int, 0, inclusive=True)


class _BadOutput(Exception):
    pass


def _check_output(path: str | None, flag: str) -> None:
    """Fail before running, not after, when an output cannot be written."""
    if path is None:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise _BadOutput(f"{flag} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise _BadOutput(f"{flag} {path}: folder {folder} is not writable")
    if os.path.isdir(path):
        raise _BadOutput(f"{flag} {path}: is a folder")


def _sigterm_as_interrupt() -> None:
    def handler(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        pass


def _human_summary(summary: dict, scenario_name: str) -> str:
    ws, tr, pr = summary["workspace"], summary["tracking"], summary["progress"]
    status = "completed" if pr["completed"] else f"{100 * pr['fraction']:.0f} % of the path"
    return "\n".join(
        [
            f"{scenario_name} [{summary['controller']}, ik {summary['ik']}]: {status} in "
            f"{summary['sim_time_s']:.1f} s simulated, {summary['wall_time_s']:.1f} s wall "
            f"(real-time factor {summary['real_time_factor']:.1f})",
            f"  workspace: {ws['violations']} violating physics steps of {summary['physics_steps']}, "
            f"min margin {ws['min_margin_m'] * 1000:.1f} mm, distance [{ws['min_distance_m']:.3f}, "
            f"{ws['max_distance_m']:.3f}] m within [{ws['P_min_m']:.3f}, {ws['P_max_m']:.3f}] m",
            f"  tracking: max rho_A {tr['max_rho_A_m']:.3f} m, max rho_B {tr['max_rho_B_m']:.3f} m",
        ]
    )


def _verdict(summary: dict) -> int:
    if summary.get("fault"):
        return EXIT_FAULT
    if summary.get("interrupted"):
        return EXIT_INTERRUPTED
    if summary["workspace"]["violations"] or not summary["progress"]["completed"]:
        return EXIT_FAILED
    return EXIT_OK


# ------------------------------------------------------------------------------------------------
def _cmd_run(args: argparse.Namespace) -> int:
    from mmsim.result import write_json_atomic
    from mmsim.runner import Runner
    from mmsim.scenario_file import load_scenario, with_overrides

    for path, flag in ((args.rrd, "--rrd"), (args.summary, "--summary"), (args.plot, "--plot")):
        _check_output(path, flag)
    scenario = with_overrides(load_scenario(args.scenario), duration=args.duration, seed=args.seed)
    recorder = None
    if args.rrd or args.spawn or args.connect is not None:
        from mmsim.errors import MmsimError
        from mmsim.recording import make_recorder

        try:
            recorder = make_recorder(rrd=args.rrd, spawn=args.spawn, connect=args.connect)
        except MmsimError as err:  # an output that cannot be opened is bad input
            raise _BadOutput(str(err)) from None
    bar = ProgressLine(lambda t, total: f"{bar_of(t / total if total > 0 else 1.0)} {t:6.1f} / {total:.1f} s")
    bar = None if args.quiet else bar
    _sigterm_as_interrupt()
    runner = Runner(scenario, controller=args.controller, ik=args.ik, recorder=recorder, progress=bar)
    try:
        result = runner.run()
    finally:
        if bar is not None:
            bar.close()
    summary = result.summary()
    if args.summary:
        write_json_atomic(args.summary, summary)
    if args.plot:
        from mmsim.plotting import plot_result

        plot_result(result, scenario, args.plot)
    if not args.quiet:
        print(_human_summary(summary, scenario.name))
        if args.rrd:
            print(f"  recording: {args.rrd}")
    if summary["fault"]:
        sys.stderr.write(f"mmsim: {summary['fault']['message']}\n")
    elif summary["interrupted"]:
        sys.stderr.write(f"mmsim: interrupted at t = {summary['sim_time_s']:.2f} s; recording and summary kept\n")
    return _verdict(summary)


def shipped_scenarios() -> list[Path]:
    """The shipped scenario files: scenarios/ beside models/ (repository or installed package data)."""
    from mmsim.robot import model_dir

    return sorted((model_dir().parent.parent / "scenarios").glob("*.toml"))


def _cmd_check(args: argparse.Namespace) -> int:
    from mmsim.runner import Runner
    from mmsim.scenario_file import load_scenario, with_overrides

    paths = [Path(p) for p in args.scenarios] or shipped_scenarios()
    scenarios = [with_overrides(load_scenario(p), duration=args.duration) for p in paths]  # all, before running
    _sigterm_as_interrupt()
    worst = EXIT_OK
    for sc in scenarios:
        summary = Runner(sc, controller=args.controller, ik=args.ik).run().summary()
        code = _verdict(summary)
        ws, pr = summary["workspace"], summary["progress"]
        word = {EXIT_OK: "ok", EXIT_FAILED: "FAIL", EXIT_FAULT: "FAULT", EXIT_INTERRUPTED: "INTERRUPTED"}[code]
        print(f"{word:5s} {sc.name:16s} violations {ws['violations']:6d}  min margin {ws['min_margin_m'] * 1000:7.1f} mm  "
              f"path {100 * pr['fraction']:5.1f} %  {summary['sim_time_s']:6.1f} s")
        if code == EXIT_INTERRUPTED:
            return code
        worst = max(worst, code)
    return worst


def _cmd_sweep(args: argparse.Namespace) -> int:
    from mmsim.sweep import run_sweep_cli

    _check_output(args.out, "--out")
    _sigterm_as_interrupt()
    return run_sweep_cli(args)


def main(argv: list[str] | None = None) -> int:
    from mmsim.errors import MmsimError, ScenarioError

    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        return {"run": _cmd_run, "check": _cmd_check, "sweep": _cmd_sweep}[args.command](args)
    except (ScenarioError, _BadOutput) as err:
        sys.stderr.write(f"mmsim: {err}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("mmsim: interrupted\n")
        return EXIT_INTERRUPTED
    except MmsimError as err:
        sys.stderr.write(f"mmsim: {err}\n")
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
