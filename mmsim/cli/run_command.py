"""`mmsim run SCENARIO.toml`: one scenario headless, with its summary, recording, video and plot.

Every output is checked before the run (exit 2: its folder, its format, that no two share a file and none is the
scenario file), its path fixed against the folder the command started in. After the
run each is written on its own: one that fails (a full disk) is one line saying which and why, the others are
still written, and the exit status is 4 unless the run's own verdict already failed it.
"""

from __future__ import annotations

import argparse
import sys

from mmsim.cli.common import (check_distinct_outputs, check_not_inputs, check_output, controller_files, pin_outputs,
                              say_failed_outputs, say_why, sigterm_as_interrupt)
from mmsim.cli.recording_options import check_plot, make_cli_recorder, serve_until_interrupted
from mmsim.cli.video_options import video_recorder
from mmsim.sim.ending import percent
from mmsim.terminal import ProgressLine, bar_of


def human_summary(summary: dict, scenario_name: str) -> str:
    ws, tr, pr = summary["workspace"], summary["tracking"], summary["progress"]
    status = "completed" if pr["completed"] else f"{percent(pr['fraction'])} of the path"

    def mm(x):
        return "n/a" if x is None else f"{x * 1000:.1f} mm"

    def m(x):
        return "n/a" if x is None else f"{x:.3f} m"

    lines = [
        f"{scenario_name} [{summary['controller']}, ik {summary['ik']}]: {status} in {summary['sim_time_s']:.1f} s "
        f"simulated, {summary['wall_time_s']:.1f} s wall (real-time factor {summary['real_time_factor'] or 0:.1f})",
        f"  workspace: {ws['violations']} violating physics steps of {summary['physics_steps']}, min margin "
        f"{mm(ws['min_margin_m'])}, distance [{m(ws['min_distance_m'])}, {m(ws['max_distance_m'])}] within "
        f"[{ws['P_min_m']:.3f}, {ws['P_max_m']:.3f}] m",
        f"  tracking: max path error {mm(tr['max_path_error_m'])}, max rho_A {m(tr['max_rho_A_m'])}, "
        f"max rho_B {m(tr['max_rho_B_m'])}",
    ]
    if "max_orientation_error_deg" in tr:  # a tool task: its errors, measured from the simulated tool
        def deg(x):
            return "n/a" if x is None else f"{x:.2f} deg"

        lines.append(f"  tool: max orientation error {deg(tr['max_orientation_error_deg'])} (RMS "
                     f"{deg(tr['rms_orientation_error_deg'])}), max tool path error {mm(tr['max_tool_path_error_m'])}")
    diff = summary.get("ik_difference")
    if diff is not None:
        def rate(x):
            return "n/a" if x is None else f"{x:.2g} rad/s"

        lines.append(f"  ik both: mink minus analytic joint rates, largest {rate(diff['max_rad_s'])}, "
                     f"RMS {rate(diff['rms_rad_s'])}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from mmsim.output.files import write_json_atomic
    from mmsim.scenario.loader import load_scenario, with_overrides
    from mmsim.sim.runner import Runner

    from mmsim.control.registry import check_ik, controller_class

    sigterm_as_interrupt()  # from the start: a SIGTERM during the set-up is an interrupt too
    pin_outputs(args, ("rrd", "summary", "plot", "video"))
    outputs = [("--rrd", args.rrd), ("--summary", args.summary), ("--plot", args.plot), ("--video", args.video)]
    for flag, path in outputs[:3]:
        check_output(path, flag)
    check_distinct_outputs(outputs)
    check_plot(args.plot)
    scenario = with_overrides(load_scenario(args.scenario), duration=args.duration, seed=args.seed)
    check_not_inputs(outputs, [scenario.source, *controller_files([args.controller])])
    controller_class(args.controller)  # a controller or IK that does not exist stops here, before any output
    check_ik(args.ik)  # is opened (the recording's file would be emptied)
    video = video_recorder(args, scenario.duration)  # extension, size, packages and OpenGL checked
    rerun_recorder = make_cli_recorder(args)  # every viewer checked, before the run
    recorder = rerun_recorder
    if video is not None:
        from mmsim.output.frames import Recorders

        recorder = video if recorder is None else Recorders(recorder, video)
    bar = None if args.quiet else ProgressLine(
        lambda t, total: f"{bar_of(t / total if total > 0 else 1.0)} {t:6.1f} / {total:.1f} s")
    runner = Runner(scenario, controller=args.controller, ik=args.ik, recorder=recorder, progress=bar)
    try:
        result = runner.run()
    finally:
        if bar is not None:
            bar.close()
    summary = result.summary()
    failed = list(result.output_failures)  # the recording and the video
    written = []
    if args.summary:
        try:
            write_json_atomic(args.summary, summary)
            written.append(f"  summary: {args.summary}")
        except OSError as err:
            failed.append(f"the summary {args.summary} could not be written ({err.strerror or err})")
    if args.plot:
        from mmsim.output.plotting import plot_result

        try:
            plot_result(result, scenario, args.plot)
            written.append(f"  plot: {args.plot}")
        except OSError as err:
            failed.append(f"the plot {args.plot} could not be written ({err.strerror or err})")
    if args.rrd and not any(args.rrd in f for f in failed):
        written.insert(0, f"  recording: {args.rrd}")
    if video is not None and video.error is None:
        written.append(f"  video: {args.video}, {video.frames} frames")
    if not args.quiet:
        print(human_summary(summary, scenario.name))
        for line in written:
            print(line)
    status = say_failed_outputs(failed, result.verdict.exit_status)
    if args.debug and result.controller_failure and result.controller_failure["traceback"]:
        sys.stderr.write("mmsim: the controller's traceback (most recent call last):\n"
                         + "".join(result.controller_failure["traceback"]))
    say_why(result.verdict)
    if rerun_recorder is not None and rerun_recorder.serving_url and not result.interrupted:
        serve_until_interrupted(rerun_recorder)
    return status
