"""What the commands share: one-line argparse errors, number types, output checks before running, the
exit statuses, SIGTERM as an interrupt, and the one line that says why a run failed."""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys

from mmsim.errors import UsageError
from mmsim.output.verdict import EXIT_STATUS, Verdict

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_FAULT, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
assert EXIT_STATUS == {"ok": EXIT_OK, "violated": EXIT_FAILED, "incomplete": EXIT_FAILED,
                       "infeasible": EXIT_FAILED, "fault": EXIT_FAULT, "interrupted": EXIT_INTERRUPTED}


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(EXIT_BAD_INPUT)


def number(kind: type, minimum: float, inclusive: bool):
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


positive_float = number(float, 0.0, inclusive=False)
positive_int = number(int, 0, inclusive=False)
nonneg_int = number(int, 0, inclusive=True)


def check_output(path: str | None, flag: str) -> None:
    """Fail before running, not after, when an output cannot be written."""
    if path is None:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise UsageError(f"{flag} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"{flag} {path}: folder {folder} is not writable")
    if os.path.isdir(path):
        raise UsageError(f"{flag} {path}: is a folder")


def sigterm_as_interrupt() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        pass


def say_why(verdict: Verdict, who: str = "") -> None:
    """The last line of a failed run, on stderr, also with --quiet: its status and reason."""
    if verdict.status != "ok":
        sys.stderr.write(f"mmsim: {who}{verdict.status}: {verdict.reason}\n")
