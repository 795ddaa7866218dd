"""What the commands share: one-line argparse errors, number types, output checks before running (and each
output written on its own after), SIGTERM as an interrupt, a standard output that a closed or full pipe does
not turn into a traceback, and the one line that says why a run failed. The exit statuses are `mmsim.errors`'
(one mapping from error kind to status)."""

from __future__ import annotations

import argparse
import errno
import math
import os
import signal
import sys
from collections.abc import Callable

from mmsim.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_OUTPUT, UsageError
from mmsim.output.files import output_target
from mmsim.output.verdict import Verdict


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(EXIT_BAD_INPUT)


def number(kind: type, minimum: float, inclusive: bool, maximum: float | None = None, why: str = ""):
    """An argparse type: a finite `kind` (int or float) above `minimum` (or equal, when inclusive) and, if
    given, at most `maximum` (`why` says why, in the message)."""
    word = "a whole number" if kind is int else "a number"
    bound = f">= {minimum:g}" if inclusive else f"> {minimum:g}"
    if maximum is not None:
        bound += f" and <= {maximum:,}"

    def parse(text: str):
        try:
            x = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {word}: {text!r}") from None
        if (not math.isfinite(x) or x < minimum or (x == minimum and not inclusive)
                or (maximum is not None and x > maximum)):
            raise argparse.ArgumentTypeError(f"must be {bound}{why}, got {text!r}")
        return x

    return parse


MAX_TRIALS = 100_000  # a trial is a whole run (about a second of CPU): 10^5 of them are a day on 2 cores
positive_float = number(float, 0.0, inclusive=False)
trial_count = number(int, 0, inclusive=False, maximum=MAX_TRIALS,
                     why=" (each trial is a whole run; split a larger study into sweeps with different --seed)")
positive_int = number(int, 0, inclusive=False)
nonneg_int = number(int, 0, inclusive=True)
seed_number = number(int, 0, inclusive=True, maximum=2**63 - 1)  # the scenario file's seed range


def check_output(path: str | None, flag: str) -> None:
    """Fail before running, not after, when an output cannot be written: a folder's name (a trailing slash
    too), a symlink that loops or into a folder that does not exist, a file name longer than its file system
    takes, a folder that does not exist or is not writable."""
    if path is None:
        return
    if os.path.isdir(path):
        raise UsageError(f"{flag} {path}: is a folder")
    if path.endswith(("/", os.sep)):
        raise UsageError(f"{flag} {path}: ends with a slash, as a folder's name does; give the file's name")
    if os.path.islink(path) and not os.path.exists(path):
        try:
            os.path.realpath(path, strict=True)
        except OSError as err:
            if err.errno == errno.ELOOP:
                raise UsageError(f"{flag} {path}: is a symlink that loops") from None
    target, through = output_target(path)  # a symlink's target is the file written
    if through:
        return  # a device or a pipe that exists: written through, not created
    folder = os.path.dirname(os.path.abspath(target))
    if not os.path.isdir(folder):
        raise UsageError(f"{flag} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"{flag} {path}: folder {folder} is not writable")
    longest = _name_max(folder)
    if len(os.fsencode(os.path.basename(target))) > longest:
        raise UsageError(f"{flag} {path}: the file name is longer than the {longest} bytes its file system takes")


def _name_max(folder: str) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def pin_outputs(args: argparse.Namespace, names: tuple[str, ...]) -> None:
    """Make the output paths args' attributes `names` hold absolute, against the working folder at the
    command's start: a controller that changes folder (os.chdir) does not move an output. Joined, not
    normalized, so that `link/..` means what the kernel makes of it."""
    cwd = os.getcwd()
    for name in names:
        path = getattr(args, name, None)
        if path:
            setattr(args, name, os.path.join(cwd, path))


def check_not_inputs(outputs: list[tuple[str, str | None]], inputs: list[str]) -> None:
    """An output onto an input (a scenario file or a controller's, by any name: a symlink, a hard link) would
    replace it: UsageError before the run. outputs: (flag, path); inputs: the files read."""
    for flag, path in outputs:
        if path is None or _is_device(path):
            continue
        for source in inputs:
            if _same_file(path, source):
                what = "controller's file" if source.endswith(".py") else "scenario file"
                raise UsageError(f"{flag} {path} is the {what} {source}: give the output its own file")


def controller_files(specs) -> list[str]:
    """The files of the `FILE.py:CLASS` controllers among specs: inputs, which no output may replace."""
    files = []
    for spec in specs:
        module = spec.rpartition(":")[0] if isinstance(spec, str) else ""
        if (module.endswith(".py") or os.sep in module) and os.path.isfile(module):
            files.append(module)
    return files


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # the output does not exist yet
        return False


def write_outputs(writes: list[tuple[str, Callable[[], None]]]) -> list[str]:
    """Write each output on its own: (what, write) pairs, `what` naming it ("the table t.md"). The sentences
    of those that could not be written (an OSError: a full disk), the others written all the same."""
    failed = []
    for what, write in writes:
        try:
            write()
        except OSError as err:
            failed.append(f"{what} could not be written ({err.strerror or err})")
    return failed


def say_failed_outputs(failed: list[str], status: int) -> int:
    """One line on stderr per output that failed; the exit status: 4 for them, unless status already fails."""
    for why in failed:
        sys.stderr.write(f"mmsim: output failed: {why}\n")
    return EXIT_OUTPUT if failed and status == EXIT_OK else status


def check_distinct_outputs(outputs: list[tuple[str, str | None]]) -> None:
    """Two outputs on one file would keep only one of them: UsageError before the run. outputs: (flag, path)."""
    seen: dict[str, str] = {}
    for flag, path in outputs:
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in seen and not _is_device(key):
            raise UsageError(f"{seen[key]} and {flag} both write {path}: give each output its own file")
        seen.setdefault(key, flag)


def _is_device(path: str) -> bool:
    """A character device such as /dev/null takes any number of writers."""
    import stat

    try:
        return stat.S_ISCHR(os.stat(path).st_mode)
    except OSError:
        return False


class Stdout:
    """What the commands print to: the real stdout, except that a reader who went away (`| head -1`) ends the
    printing quietly, and a stdout that cannot take more (`> /dev/full`) ends it with `error` set, for one line
    at the end. Either way the run goes on and ends with its own status."""

    def __init__(self, stream):
        self.stream, self.reader_gone, self.error = stream, False, None

    def write(self, text: str) -> int:
        if not (self.reader_gone or self.error):
            self._guard(self.stream.write, text)
        return len(text)

    def flush(self) -> None:
        if not (self.reader_gone or self.error):
            self._guard(self.stream.flush)

    def _guard(self, call, *args) -> None:
        try:
            call(*args)
        except BrokenPipeError:
            self.reader_gone = True
            self._silence()
        except OSError as err:
            self.error = err.strerror or str(err)
            self._silence()
        except ValueError:  # the stream was closed under us (a user's controller closed sys.stdout): quiet
            self.reader_gone = True

    def _silence(self) -> None:
        """Point the file descriptor at /dev/null, so the buffer's last flush at exit cannot fail again."""
        try:
            fd = os.open(os.devnull, os.O_WRONLY)
            os.dup2(fd, self.stream.fileno())
            os.close(fd)
        except (OSError, ValueError, AttributeError):
            pass

    def __getattr__(self, name):
        return getattr(self.stream, name)

    def ending_status(self, status: int) -> int:
        """The command's exit status, after one line on stderr if stdout could not take the output."""
        self.flush()
        if self.error is None:
            return status
        sys.stderr.write(f"mmsim: cannot write to standard output: {self.error}\n")
        return status if status != EXIT_OK else EXIT_OUTPUT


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
