"""The project's exceptions and exit statuses. Everything mmsim raises on purpose derives from MmsimError, and
each kind says which exit status the command line ends with (`exit_status`): the one mapping from error kind to
exit status, used by the CLI for errors and by `mmsim.output.verdict` for how runs end."""

from __future__ import annotations

import re

# The command line's exit statuses (README: "What a run says").
EXIT_OK = 0  # the run held: the workspace at every physics step, the path completed
EXIT_FAILED = 1  # the workspace was violated, or the run did not complete its path
EXIT_BAD_INPUT = 2  # bad input before anything ran: a flag, a scenario file, a missing package, an output folder
EXIT_FAULT = 3  # the run could not go on: the simulation diverged, a command was not finite, the controller failed
EXIT_OUTPUT = 4  # the run ended, but an output could not be written (a full disk, a closed viewer's file ...)
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM, after the recording and the summary were finished

CONTROL_CHARACTERS = re.compile("[\x00-\x1f\x7f-\x9f]")  # what a terminal acts on (ESC, BEL, ...), in messages


def printable(text: str) -> str:
    """text with its control characters written as escapes (\\x1b), for a message or a report."""
    return CONTROL_CHARACTERS.sub(lambda m: f"\\x{ord(m.group()):02x}", text)


class MmsimError(Exception):
    """Base of mmsim's own errors; on its own, bad input (exit status 2).

    Every one pickles with its message and attributes, so that it crosses from a worker process to the parent
    as itself (`mmsim.parallel`): unpickling rebuilds it without calling `__init__`, whose arguments (a
    ScenarioError's path, field and message) are not the formatted message that `args` holds, and restores its
    attributes. A subclass needs nothing more for it.
    """

    exit_status = EXIT_BAD_INPUT

    def __reduce__(self):
        return _rebuild, (type(self), self.args), self.__dict__


def _rebuild(cls: type[MmsimError], args: tuple) -> MmsimError:
    """An error of class cls with the exception arguments args (its message), without its `__init__`."""
    return cls.__new__(cls, *args)


class ModelError(MmsimError):
    """The MJCF model lacks a name the project relies on, or its geometry is not the expected DH chain."""


class ScenarioError(MmsimError):
    """A scenario file is invalid. The message names the file and the field; the CLI exits with 2."""

    def __init__(self, path: str, field: str, message: str):
        self.path, self.field, self.message = path, field, message
        super().__init__(f"{path}: {field}: {message}" if field else f"{path}: {message}")


class PathError(MmsimError, ValueError):
    """A path constructor's parameter is invalid. `parameter` names it (and `index` the element of a list
    parameter such as waypoints), so the scenario loader can name the file's key."""

    def __init__(self, parameter: str, message: str, index: int | None = None):
        self.parameter, self.index, self.message = parameter, index, message
        where = parameter if index is None else f"{parameter}[{index}]"
        super().__init__(f"{where} {message}")


class UsageError(MmsimError):
    """A choice that does not exist or does not fit (a controller, an IK, an output, a missing optional
    package); the CLI exits with 2."""


class OutputError(MmsimError):
    """An output could not be written while or after the run (the disk is full, the file went away); the
    message names the output and why. The other outputs are still written; the CLI exits with 4."""

    exit_status = EXIT_OUTPUT

    def __init__(self, *messages: str):
        self.messages = messages  # one sentence per output that failed
        super().__init__("; ".join(messages))


class RunError(MmsimError):
    """Runs could not be carried out where they were sent (a Ray cluster lost a worker, ...); exit status 3."""

    exit_status = EXIT_FAULT


class NonFiniteCommand(MmsimError):
    """A stage of a controller was handed, or produced, a command that is not finite (NaN, inf). Raised inside
    a controller's step; the runner ends the run as a fault with the message (exit status 3)."""

    exit_status = EXIT_FAULT


class SingularJacobianError(MmsimError):
    """The arm's position Jacobian is (near) singular, so its inverse is refused."""

    def __init__(self, kind: str, measure_m: float, tol_m: float):
        self.kind, self.measure_m, self.tol_m = kind, measure_m, tol_m
        super().__init__(f"{kind} singularity: measure {measure_m:.2e} m below {tol_m:.2e} m")
