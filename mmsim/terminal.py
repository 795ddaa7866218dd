"""A progress line for people at an interactive terminal; nothing at all in a log or a pipe."""

from __future__ import annotations

import sys
from typing import Callable, TextIO


def bar_of(fraction: float, width: int = 30) -> str:
    """[#####.....] for a fraction in [0, 1]."""
    n = int(width * min(1.0, max(0.0, fraction)))
    return f"[{'#' * n}{'.' * (width - n)}]"


class ProgressLine:
    """Call with (done, total) to redraw one line on `stream` (stderr), only if it is a terminal."""

    def __init__(self, text: Callable[[float, float], str], stream: TextIO | None = None):
        self.text, self.stream = text, stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty()
        self._width = 0

    def __call__(self, done: float, total: float) -> None:
        if self.enabled:
            line = self.text(done, total)
            self._width = max(self._width, len(line))
            self.stream.write("\r" + line)
            self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
