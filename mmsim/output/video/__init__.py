"""A run as a video (`mmsim run --video OUT.mp4|OUT.gif`, the optional extra `video`).

    from mmsim.output.video import VideoRecorder, VideoSettings, check_video
    check_video(VideoSettings("u_turn.mp4", fps=30))       # MmsimError now, not after the run
    Runner(scenario, recorder=VideoRecorder(VideoSettings("u_turn.mp4"))).run()

Nothing here is imported, and nothing is rendered, unless a video is asked for.
"""

from __future__ import annotations

from mmsim.errors import MmsimError
from mmsim.output.video.recorder import VideoRecorder, VideoSettings
from mmsim.output.video.writers import FORMATS, GIF_MAX_FPS, missing_dependency, video_format

MAX_SIDE_PX = 4096
GIF_MAX_BYTES = 2e9  # a GIF's frames wait in memory (a byte a pixel) until the file is written
# Frames an .mp4 may have: each is rendered (about 50 ms in software), so 10^6 frames is about 14 hours of
# rendering, 9 hours of video at 30 fps.
MP4_MAX_FRAMES = 1_000_000

__all__ = ["VideoRecorder", "VideoSettings", "check_video"]


def check_video(settings: VideoSettings, duration_s: float | None = None) -> str:
    """Everything a video needs, checked before a run: the format, the size, the frame rate, the memory a
    .gif of a run of duration_s simulated seconds would hold, the packages and an OpenGL backend that renders
    offscreen. Returns the backend; raises MmsimError with one line."""
    from mmsim.output.video.gl import choose_backend

    s, fmt = settings, video_format(settings.path)
    if fmt not in FORMATS:
        raise MmsimError(f"{s.path}: a video is {' or '.join(FORMATS)}, not {fmt or 'a name without an extension'}")
    if not (16 <= s.width <= MAX_SIDE_PX and 16 <= s.height <= MAX_SIDE_PX):
        raise MmsimError(f"the frame size {s.width}x{s.height} is outside 16..{MAX_SIDE_PX} px")
    if fmt == ".mp4" and (s.width % 2 or s.height % 2):
        raise MmsimError(f"an .mp4's frame size must be even, got {s.width}x{s.height}")
    if fmt == ".gif" and s.fps > GIF_MAX_FPS:
        raise MmsimError(f"a .gif plays at most {GIF_MAX_FPS} frames per second, got {s.fps}")
    if not s.speed > 0:
        raise MmsimError(f"the playback speed must be > 0, got {s.speed}")
    frames = None if duration_s is None else duration_s * s.fps / s.speed
    if fmt == ".mp4" and frames is not None and frames > MP4_MAX_FRAMES:
        raise MmsimError(f"an .mp4 of this run would have {frames:.3g} frames ({duration_s:g} s simulated at {s.fps} "
                         f"frames per second of video and {s.speed:g} simulated seconds per second), more than "
                         f"{MP4_MAX_FRAMES:,}: raise --video-speed or lower --video-fps")
    if fmt == ".gif" and frames is not None:
        if frames * s.width * s.height > GIF_MAX_BYTES:
            raise MmsimError(f"a .gif of this run would keep {frames:.0f} frames of {s.width}x{s.height} in memory "
                             f"({frames * s.width * s.height / 1e9:.1f} GB): lower the rate or the size, raise the "
                             "speed, or write .mp4")
    missing = missing_dependency(s.path)
    if missing:
        raise MmsimError(f"writing {fmt} needs {missing}")
    return choose_backend()
