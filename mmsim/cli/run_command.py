"""`mmsim run SCENARIO.toml`: one scenario headless, with its summary, recording and plot."""

from __future__ import annotations

import argparse

from mmsim.cli.common import check_output, say_why, sigterm_as_interrupt
from mmsim.cli.recording_options import check_plot, make_cli_recorder, serve_until_interrupted
from mmsim.cli.video_options import video_recorder
from mmsim.terminal import ProgressLine, bar_of


def human_summary(summary: dict, scenario_name: str) -> str:
    ws, tr, pr = summary["workspace"], summary["tracking"], summary["progress"]
    status = "completed" if pr["completed"] else f"{100 * pr['fraction']:.0f} % of the path"

    def mm(x):
        return "n/a" if x is None else f"{x * 1000:.1f} mm"

    def m(x):
        return "n/a" if x is None else f"{x:.3f} m"

    return "\n".join([
        f"{scenario_name} [{summary['controller']}, ik {summary['ik']}]: {status} in {summary['sim_time_s']:.1f} s "
        f"simulated, {summary['wall_time_s']:.1f} s wall (real-time factor {summary['real_time_factor'] or 0:.1f})",
        f"  workspace: {ws['violations']} violating physics steps of {summary['physics_steps']}, min margin "
        f"{mm(ws['min_margin_m'])}, distance [{m(ws['min_distance_m'])}, {m(ws['max_distance_m'])}] within "
        f"[{ws['P_min_m']:.3f}, {ws['P_max_m']:.3f}] m",
        f"  tracking: max path error {mm(tr['max_path_error_m'])}, max rho_A {m(tr['max_rho_A_m'])}, "
        f"max rho_B {m(tr['max_rho_B_m'])}",
    ])


def run(args: argparse.Namespace) -> int:
    from mmsim.output.files import write_json_atomic
    from mmsim.scenario.loader import load_scenario, with_overrides
    from mmsim.sim.runner import Runner

    for path, flag in ((args.rrd, "--rrd"), (args.summary, "--summary"), (args.plot, "--plot")):
        check_output(path, flag)
    check_plot(args.plot)
    scenario = with_overrides(load_scenario(args.scenario), duration=args.duration, seed=args.seed)
    video = video_recorder(args, scenario.duration)  # extension, size, packages and OpenGL checked
    rerun_recorder = make_cli_recorder(args)  # every viewer checked, before the run
    recorder = rerun_recorder
    if video is not None:
        from mmsim.output.frames import Recorders

        recorder = video if recorder is None else Recorders(recorder, video)
    bar = None if args.quiet else ProgressLine(
        lambda t, total: f"{bar_of(t / total if total > 0 else 1.0)} {t:6.1f} / {total:.1f} s")
    sigterm_as_interrupt()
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
        from mmsim.output.plotting import plot_result

        plot_result(result, scenario, args.plot)
    if not args.quiet:
        print(human_summary(summary, scenario.name))
        if args.rrd:
            print(f"  recording: {args.rrd}")
        if video is not None:
            print(f"  video: {args.video}, {video.frames} frames")
    say_why(result.verdict)
    if rerun_recorder is not None and rerun_recorder.serving_url and not result.interrupted:
        serve_until_interrupted(rerun_recorder)
    return result.verdict.exit_status
