"""Layer 8, the `mmsim` command line (also `python -m mmsim`): `run`, `check`, `sweep` and `compare`.

Exit status (`mmsim.errors`): 0 success; 1 the workspace was violated or the run failed its task (the reason
is the last line printed); 2 bad input (usage, a scenario file, a controller that does not exist, a missing
optional package), with a one-line message, before anything runs; 3 the run could not go on (a simulation
fault, a command that is not finite, a controller that raised), with the simulated time; 4 an output could
not be written (the other outputs are); 130 interrupted (Ctrl-C or SIGTERM: the recording and the summary are
finished first).
"""

from __future__ import annotations

import argparse
import sys

from mmsim import __version__
from mmsim.cli.common import MAX_TRIALS, Parser, Stdout, positive_float, positive_int, seed_number, trial_count
from mmsim.cli.recording_options import add_recording_options

CONTROLLER_HELP = ("guarded (the default; for check, the default is each scenario's [check] table, guarded when it "
                   "has none): the paper's controller with the workspace safety filter, the reference "
                   "governor and separation regulation; paper: the paper's algorithm with its printed errors "
                   "corrected (docs/paper.md); printed: the algorithm exactly as printed, errors included; "
                   "resolved_rate, whole_body_mink: the baselines of docs/controllers.md; "
                   "MODULE:CLASS: your own subclass of mmsim.control.Controller (docs/controllers.md)")


def build_parser() -> argparse.ArgumentParser:
    from mmsim.cli.compare_command import add_compare_parser
    from mmsim.cli.video_options import add_video_options
    from mmsim.control.registry import IK_NAMES

    parser = Parser(
        prog="mmsim",
        description="Coordinated trajectory following for an XR4000 base with a Puma560 arm, on MuJoCo.",
        epilog="Exit status: 0 success, 1 workspace violated or task failed, 2 bad input, "
        "3 simulation fault or controller error, 4 an output could not be written, 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    def controller_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--controller", default="guarded", metavar="NAME|MODULE:CLASS", help=CONTROLLER_HELP)
        p.add_argument("--ik", choices=IK_NAMES, default="analytic",
                       help="arm joint velocities from the analytic inverse Jacobian (default), from mink, or "
                       "both (control with the analytic inverse, solve with mink every tick, report the difference)")
        p.add_argument("--duration", type=positive_float, metavar="S",
                       help="simulated seconds (default: the scenario's duration)")
        p.add_argument("--debug", action="store_true",
                       help="when the controller fails, also print its own traceback (the summary has it too)")

    run = sub.add_parser("run", help="run one scenario headless", description="Run one scenario headless.")
    run.add_argument("scenario", metavar="SCENARIO.toml",
                     help="scenario file (see scenarios/README.md), or a shipped scenario's name (u_turn)")
    add_recording_options(run)  # --rrd/--save, --spawn, --connect/--url, --serve, --plot
    run.add_argument("--summary", metavar="OUT.json", help="write the summary JSON here (atomically)")
    run.add_argument("--seed", type=seed_number, metavar="N", help="random seed (default: the scenario's)")
    run.add_argument("--quiet", action="store_true",
                     help="no progress bar and no closing summary (a failed run still says why)")
    controller_options(run)
    add_video_options(run)

    check = sub.add_parser("check", help="run scenarios and fail if any violates the workspace",
                           description="Run the scenarios named, or else every one in the checkout's scenarios/ "
                           "(inside an mmsim checkout) or the installed ones; exit 1 if any violates the "
                           "workspace or does not complete its path. Each scenario's [check] table sets its "
                           "controller, IK, duration and limits (scenarios/README.md); the flags override it.")
    check.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                       help="scenario files or shipped names (default: every scenario in the checkout's "
                       "scenarios/ when run inside an mmsim checkout, else the installed ones)")
    controller_options(check)
    check.set_defaults(controller=None, ik=None)  # not given: each scenario's [check] table (default guarded, analytic)
    check.add_argument("--junit", metavar="REPORT.xml", help="write a JUnit XML report, a test case a scenario "
                       "(for CI: GitLab, GitHub, Jenkins)")

    sweep = sub.add_parser("sweep", help="randomized trials of one scenario",
                           description="Randomized trials over the ranges the scenario's [sweep] table declares.")
    sweep.add_argument("scenario", metavar="SCENARIO.toml")
    sweep.add_argument("--trials", type=trial_count, required=True, metavar="N",
                       help=f"number of trials (at most {MAX_TRIALS:,})")
    sweep.add_argument("--workers", type=positive_int, metavar="K",
                       help="processes that run trials, this one included (default: the number of CPUs)")
    sweep.add_argument("--seed", type=seed_number, default=0, metavar="S", help="seed of the trial draws (default 0)")
    sweep.add_argument("--out", metavar="TRIALS.json", help="per-trial table as JSON (default: print only)")
    sweep.add_argument("--plot", metavar="OUT.png|.pdf|.svg", help="draw the distribution of the trials' minimum "
                       "margin and worst rho_A, and the outcome against each drawn parameter, failing trials marked "
                       "with their reason; the extension names the format (needs matplotlib)")
    sweep.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                       help="run the trials on a Ray cluster (extra `cluster`); a local Ray runtime without ADDRESS")
    sweep.add_argument("--junit", metavar="REPORT.xml", help="write a JUnit XML report, a test case a trial")
    controller_options(sweep)
    add_compare_parser(sub)  # mmsim.cli.compare_command: its own --controllers, --workers, --out, --plot
    return parser


def main(argv: list[str] | None = None) -> int:
    from mmsim.errors import EXIT_INTERRUPTED, MmsimError

    args = build_parser().parse_args(argv)
    real, out = sys.stdout, Stdout(sys.stdout)
    sys.stdout = out
    try:
        return out.ending_status(_dispatch(args))
    except KeyboardInterrupt:
        sys.stderr.write("mmsim: interrupted\n")
        return EXIT_INTERRUPTED
    except MmsimError as err:  # each kind carries its exit status (mmsim.errors)
        sys.stderr.write(f"mmsim: {err}\n")
        return out.ending_status(err.exit_status)
    finally:
        sys.stdout = real


def _dispatch(args: argparse.Namespace) -> int:
    from mmsim.cli.recording_options import warn
    from mmsim.cli.video_options import check_mujoco_gl

    check_mujoco_gl(getattr(args, "video", None) is not None, warn)  # before anything imports mujoco
    from mmsim.cli.check_command import check
    from mmsim.cli.compare_command import compare
    from mmsim.cli.run_command import run
    from mmsim.cli.sweep_command import sweep

    return {"run": run, "check": check, "sweep": sweep, "compare": compare}[args.command](args)
