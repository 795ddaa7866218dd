"""Video files, written whole: .mp4 (H.264 through PyAV, whose wheels ship FFmpeg) or .gif (Pillow).

A writer takes RGB frames of one size at a fixed frame rate and, on close(), renames its temporary file
to the target; discard() drops it. `missing_dependency(path)` says what a format needs that is not installed.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np

from mmsim import DISTRIBUTION
from mmsim.output.files import PendingFile

FORMATS = (".mp4", ".gif")
HINT = f"pip install '{DISTRIBUTION}[video]'"
MP4_CODEC = "libx264"
MP4_OPTIONS = {"crf": "23", "preset": "veryfast"}  # H.264 quality (lower is better) and encoder speed
GIF_MAX_FPS = 50  # GIF delays are whole hundredths of a second, and viewers slow down frames under 20 ms
GIF_COLOURS = 255


def video_format(path: str) -> str:
    return os.path.splitext(path)[1].lower()


def missing_dependency(path: str) -> str | None:
    """What writing `path` needs that is not installed, with the pip command ("writing .mp4 needs ..."), or None."""
    fmt = video_format(path)
    needs = [("av", "PyAV")] if fmt == ".mp4" else []
    missing = [name for module, name in needs + [("PIL", "Pillow")] if importlib.util.find_spec(module) is None]
    if missing:
        return f"{' and '.join(missing)}, which {'is' if len(missing) == 1 else 'are'} not installed: {HINT}"
    if fmt == ".mp4":
        import av

        try:
            av.codec.Codec(MP4_CODEC, "w")
        except Exception:  # an FFmpeg build without H.264
            return f"an FFmpeg with the {MP4_CODEC} encoder, which this PyAV lacks: {HINT}"
    return None


class Mp4Writer:
    """H.264 in an MP4 container, yuv420p (width and height must be even), constant frame rate fps [1/s]."""

    def __init__(self, path: str, fps: int, width: int, height: int):
        import av

        self._av = av
        self._pending = PendingFile(path)
        self._container = av.open(self._pending.tmp, "w", format="mp4")
        self._stream = self._container.add_stream(MP4_CODEC, rate=fps, options=dict(MP4_OPTIONS))
        self._stream.width, self._stream.height, self._stream.pix_fmt = width, height, "yuv420p"
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        try:
            for packet in self._stream.encode(None):  # flush the encoder's delayed frames
                self._container.mux(packet)
            self._container.close()
        except BaseException:
            self.discard()
            raise
        self._pending.commit()

    def discard(self) -> None:
        try:
            self._container.close()
        except Exception:
            pass
        self._pending.discard()


class GifWriter:
    """An animated GIF that loops, with one palette for all frames and no dithering, so that unchanged parts
    of the picture stay the same from frame to frame and compress. The palette is the first frame's colours
    plus `reserved` ones (RGB 0-255: what appears later, such as a trail's colour). The frames are kept in
    memory (width x height bytes each) until close()."""

    def __init__(self, path: str, fps: int, width: int, height: int, reserved: tuple = ()):
        from PIL import Image

        self._Image, self.path, self.fps = Image, path, fps
        self.reserved = tuple(tuple(int(c) for c in rgb) for rgb in reserved)[:GIF_COLOURS // 4]
        self._frames: list = []
        self._palette = None
        self.frames = 0

    def _make_palette(self, first) -> None:
        Image = self._Image
        n = GIF_COLOURS - len(self.reserved)
        own = first.quantize(n, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).getpalette()[:3 * n]
        self._palette = Image.new("P", (1, 1))
        self._palette.putpalette(own + [c for rgb in self.reserved for c in rgb])

    def write(self, rgb) -> None:
        """rgb: an (height, width, 3) uint8 array or a Pillow RGB image."""
        Image = self._Image
        image = rgb if isinstance(rgb, Image.Image) else Image.fromarray(np.ascontiguousarray(rgb))
        if self._palette is None:
            self._make_palette(image)
        self._frames.append(image.quantize(palette=self._palette, dither=Image.Dither.NONE))
        self.frames += 1

    def durations_ms(self) -> list[int]:
        """Per-frame delays in whole hundredths of a second whose running sum stays on k / fps."""
        ends = [round(100 * (k + 1) / self.fps) for k in range(len(self._frames))]
        return [10 * (b - a) for a, b in zip([0] + ends[:-1], ends)]

    def close(self) -> None:
        from mmsim.output.files import write_atomic

        if not self._frames:
            self.discard()
            return
        first, rest = self._frames[0], self._frames[1:]
        write_atomic(self.path, lambda f: first.save(f, format="GIF", save_all=True, append_images=rest,
                                                    duration=self.durations_ms(), loop=0, optimize=False))
        self._frames = []

    def discard(self) -> None:
        self._frames = []


def open_writer(path: str, fps: int, width: int, height: int, colours: tuple = ()):
    """The writer for path's format; colours (RGB 0-255) that will appear, for a GIF's palette."""
    if video_format(path) == ".mp4":
        return Mp4Writer(path, fps, width, height)
    return GifWriter(path, fps, width, height, colours)
