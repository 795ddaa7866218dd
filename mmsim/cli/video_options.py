"""`mmsim run --video OUT.mp4|OUT.gif` and its options: the flags, and the recorder checked before the run."""

from __future__ import annotations

import argparse
import os
import sys

from mmsim import DISTRIBUTION
from mmsim.cli.common import check_output, positive_float, positive_int
from mmsim.errors import UsageError
from mmsim.output.files import output_target

# MUJOCO_GL values `import mujoco` accepts on Linux: the backends, and the words that switch GL on or off.
MUJOCO_GL_BACKENDS = ("egl", "osmesa", "glfw", "glx")
MUJOCO_GL_SWITCHES = ("", "enable", "enabled", "on", "true", "1", "disable", "disabled", "off", "false", "0")
DEFAULT_FPS = 30
DEFAULT_SIZE = (640, 360)
_OPTIONS = (("video_fps", "--video-fps"), ("video_size", "--video-size"), ("video_speed", "--video-speed"))


def frame_size(text: str) -> tuple[int, int]:
    """An argparse type: WIDTHxHEIGHT in pixels, for example 640x360."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not WIDTHxHEIGHT: {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return w, h


def add_video_options(run: argparse.ArgumentParser) -> None:
    g = run.add_argument_group(f"video (extra `video`: pip install '{DISTRIBUTION}[video]')")
    g.add_argument("--video", metavar="OUT.mp4|OUT.gif",
                   help="render the run offscreen with MuJoCo to an .mp4 (H.264) or a looping .gif: a fixed camera on "
                   "the whole task, the gripper path, the base path as planned, both reference points, the time and "
                   "the workspace margin on the frame")
    g.add_argument("--video-fps", type=positive_int, metavar="N",
                   help=f"video frames per second, taken in simulated time (default {DEFAULT_FPS}; a .gif at most 50)")
    g.add_argument("--video-size", type=frame_size, metavar="WxH",
                   help=f"frame size in pixels (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}; even for .mp4)")
    g.add_argument("--video-speed", type=positive_float, metavar="X",
                   help="simulated seconds per second of video (default 1: real time; 4 plays four times as fast)")


def check_mujoco_gl(rendering: bool, warn) -> None:
    """`import mujoco` raises for a MUJOCO_GL it does not know. Before anything imports it: with --video that is
    bad input (UsageError naming the variable); without, nothing is rendered, so the variable is set aside
    for this process with one warning (warn gets the line)."""
    raw = os.environ.get("MUJOCO_GL")
    if raw is None or raw.strip().lower() in MUJOCO_GL_BACKENDS + MUJOCO_GL_SWITCHES or sys.platform != "linux":
        return
    if rendering:
        raise UsageError(f"--video: MUJOCO_GL={raw} is not an OpenGL backend MuJoCo knows "
                         f"({', '.join(MUJOCO_GL_BACKENDS)}); unset it and mmsim chooses one that renders here")
    os.environ["MUJOCO_GL"] = "disable"
    warn(f"MUJOCO_GL={raw} is not an OpenGL backend MuJoCo knows ({', '.join(MUJOCO_GL_BACKENDS)}); this run "
         "renders nothing, so it is ignored")


def _unseekable(path: str) -> bool:
    """An existing pipe or socket: an MP4 is written with seeks back into the file (/dev/null takes them)."""
    import stat

    if not output_target(path)[1]:
        return False
    mode = os.stat(path).st_mode
    return stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode)


def video_recorder(args: argparse.Namespace, duration_s: float):
    """The VideoRecorder that args ask for, or None; UsageError (exit 2) for anything that would fail, before
    the run (of duration_s simulated seconds at most): a bad file name or folder, a size or rate the format
    cannot take, a missing package, no OpenGL."""
    if args.video is None:
        given = [flag for attr, flag in _OPTIONS if getattr(args, attr) is not None]
        if given:
            raise UsageError(f"{', '.join(given)} {'needs' if len(given) == 1 else 'need'} --video OUT.mp4|OUT.gif")
        return None
    check_output(args.video, "--video")
    if args.video.lower().endswith(".mp4") and _unseekable(args.video):
        raise UsageError(f"--video {args.video}: an MP4 is written with seeks back into the file, so it needs a "
                         "regular file (a GIF can go to a pipe)")
    from mmsim.errors import MmsimError
    from mmsim.output.video import VideoRecorder, VideoSettings, check_video

    width, height = args.video_size or DEFAULT_SIZE
    settings = VideoSettings(args.video, args.video_fps or DEFAULT_FPS, width, height, args.video_speed or 1.0)
    try:
        backend = check_video(settings, duration_s)
    except MmsimError as err:
        raise UsageError(f"--video {args.video}: {err}") from None
    return VideoRecorder(settings, backend)
