"""`mmsim run`'s outputs for people: the rerun recording and viewers (`--rrd`/`--save`, `--spawn`,
`--connect [URL]`/`--url URL`, `--serve [PORT]`, named after rerun's own `script_add_args`) and `--plot`.

Everything is checked before the run (exit 2 with one line). rerun's own log lines are switched off
(`RUST_LOG=off` before rerun is imported; `MMSIM_RERUN_LOG=FILTER` brings them back for debugging), so
mmsim speaks in one format: `mmsim: ...`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from mmsim.errors import UsageError

WEB_PORT = 9090  # rerun's default port for its web viewer's page (here: importing mmsim.output.recording imports rerun)


def port_number(text: str) -> int:
    """An argparse type: a TCP port, 0 (any free one) to 65535."""
    if not text.isdigit() or int(text) > 65535:
        raise argparse.ArgumentTypeError(f"not a port (0 to 65535): {text!r}")
    return int(text)


def add_recording_options(run: argparse.ArgumentParser) -> None:
    run.add_argument("--rrd", "--save", dest="rrd", metavar="OUT.rrd",
                     help="record to a rerun .rrd file (open it with `rerun OUT.rrd`)")
    run.add_argument("--spawn", action="store_true",
                     help="open a rerun viewer (or use the one on rerun's port 9876) and stream the run to it")
    run.add_argument("--connect", nargs="?", const="", metavar="URL",
                     help="stream to a running rerun viewer: rerun+http://HOST:PORT/proxy or a port "
                     "(default: rerun's, port 9876); checked before the run")
    run.add_argument("--url", metavar="URL", help="the same as --connect URL (rerun's script convention)")
    run.add_argument("--serve", nargs="?", const=WEB_PORT, type=port_number, metavar="PORT",
                     help=f"for headless machines: serve the run to rerun's web viewer on PORT (default {WEB_PORT}) "
                     "and print the address to open; keeps serving after the run until Ctrl-C")
    run.add_argument("--plot", metavar="OUT.png|.pdf|.svg",
                     help="draw the paper's Figures 3 and 4; the extension decides the format (needs matplotlib)")


def check_plot(path: str | None) -> None:
    """Before the run: a format that exists, and matplotlib to draw it (UsageError otherwise)."""
    if path is not None:
        from mmsim.output.plotting import check_plot_output

        check_plot_output(path)


def warn(message: str) -> None:
    """One warning line on stderr (over the progress line, if there is one)."""
    if sys.stderr.isatty():
        sys.stderr.write("\r\x1b[K")
    sys.stderr.write(f"mmsim: warning: {message}\n")
    sys.stderr.flush()


def make_cli_recorder(args: argparse.Namespace):
    """The recorder the flags ask for (None without any), every viewer checked: UsageError otherwise."""
    if args.url is not None and args.connect not in (None, "", args.url):
        raise UsageError(f"--connect {args.connect} and --url {args.url}: give the viewer's address once")
    connect = args.url if args.url is not None else args.connect
    if args.rrd is None and not args.spawn and connect is None and args.serve is None:
        return None
    os.environ["RUST_LOG"] = os.environ.get("MMSIM_RERUN_LOG", "off")  # read when rerun is first imported
    from mmsim.errors import MmsimError
    from mmsim.output.recording import make_recorder

    try:
        recorder = make_recorder(rrd=args.rrd, spawn=args.spawn, connect=connect, serve=args.serve, warn=warn)
    except UsageError:
        raise
    except MmsimError as err:  # an output that cannot be opened is bad input
        raise UsageError(str(err)) from None
    if not args.quiet:
        for w in recorder.viewers:
            print(f"mmsim: streaming to the rerun viewer at {w.url}", flush=True)
    if recorder.serving_url:
        print(f"mmsim: serving the run to rerun's web viewer: open {recorder.serving_url}", flush=True)
    return recorder


def serve_until_interrupted(recorder) -> None:
    """After the run: keep the web viewer and the data served until Ctrl-C (or SIGTERM), then stop."""
    try:
        print(f"mmsim: still serving at {recorder.serving_url}; Ctrl-C to stop", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        recorder.close()
