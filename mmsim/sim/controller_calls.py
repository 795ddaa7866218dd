"""What the runner makes of a controller that fails: an exception in `__init__`, `reset` or `step`, or an
answer that is not a `Tick` of a `Command` and one telemetry value per declared field. Each becomes a
`ControllerFailure`: the verdict `controller_error`, a one-sentence reason that names the controller, the
method, the simulated time and what was wrong (the exception's type and message, the expected and the
actual shape), and the controller's own traceback (mmsim's runner frames left out).

A command that is well formed but not finite (NaN, inf) is a fault, not a controller error: it names the
command's field and value (`not_finite`).
"""

from __future__ import annotations

import math
import traceback
from pathlib import Path
from typing import NamedTuple

from mmsim.control.api import Command, Tick
from mmsim.errors import printable

_SIM_DIR = str(Path(__file__).resolve().parent)  # frames in here are the runner's, not the controller's
COMMAND_FIELDS = ("v_B", "omega_B", "qd1", "qd2", "qd3", "qd4", "qd5", "qd6")


class ControllerFailure(NamedTuple):
    """How a controller failed: the run ends with the verdict controller_error."""

    at_s: float  # simulated time of the call [s]
    method: str  # `__init__`, `reset` or `step`
    reason: str  # one sentence
    exception: str | None  # the exception's type, when it raised
    traceback: tuple[str, ...]  # the controller's own frames, formatted (empty for a malformed answer)

    def as_dict(self) -> dict:
        return {"at_s": self.at_s, "method": self.method, "exception": self.exception,
                "traceback": list(self.traceback)}


def failure_of(err: BaseException, controller: str, method: str, t: float) -> ControllerFailure:
    """The failure an exception raised by the controller's `method` at t [s] stands for."""
    frames = [f for f in traceback.extract_tb(err.__traceback__) if not f.filename.startswith(_SIM_DIR)]
    try:
        text = printable(" ".join(str(err).split()))  # no ESC reaches a terminal
    except Exception as inner:  # the exception's own __str__ fails: say so, not with a traceback of ours
        text = f"(its message could not be read: {type(inner).__name__})"
    what = f"{type(err).__name__}: {text}" if text else type(err).__name__
    try:
        lines = tuple(traceback.format_list(frames))
    except Exception:  # a frame's source line that cannot be read
        lines = tuple(f"  File {f.filename!r}, line {f.lineno}, in {f.name}\n" for f in frames)
    return ControllerFailure(t, method, f"the controller {controller} raised {what} in {method}() at t = {t:.3f} s",
                             type(err).__name__, lines)


def telemetry_fields_problem(fields: object) -> str | None:
    """What is wrong with a controller's telemetry_fields (it must be a tuple, or another sequence, of distinct
    non-empty names), or None."""
    if isinstance(fields, (str, bytes)):
        return f"is the string {fields!r}, not a tuple of names (write ({fields!r},) for one name)"
    try:
        names = tuple(fields)
    except Exception:
        return f"is {_what(fields)}, not a tuple of names"
    for name in names:
        if not isinstance(name, str) or not name:
            return f"holds {name!r}, not a name: {names!r}"
    for i, name in enumerate(names):
        if name in names[:i]:
            return f"names {name!r} twice: each value needs a name of its own"
    return None


def _what(value: object) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and not _is_number(value):
        return "an int too large for a float"
    return "None" if value is None else f"a {type(value).__name__}"


def describe(out: object, fields: tuple[str, ...]) -> str | None:
    """`malformed`, for any object a controller returns (one whose methods raise too): what is wrong, or None."""
    try:
        return malformed(out, len(fields), fields)
    except Exception as err:
        return f"returned an answer that could not be read ({type(err).__name__} while reading it)"


def malformed(out: object, n_fields: int, fields: tuple[str, ...]) -> str | None:
    """What is wrong with a controller's answer, or None for a Tick(Command(v_B, omega_B, q_dot[6]),
    telemetry[n_fields])."""
    if not isinstance(out, Tick):
        return f"returned {_what(out)}, not a Tick(command, telemetry)"
    cmd = out.command
    if not isinstance(cmd, Command):
        return f"returned a Tick whose command is {_what(cmd)}, not a Command(v_B, omega_B, q_dot)"
    try:
        n_q = len(cmd.q_dot)
    except TypeError:
        return f"returned a command whose q_dot is {_what(cmd.q_dot)}, not 6 joint rates"
    if n_q != 6:
        return f"returned a command with {n_q} joint rates in q_dot, not 6 (j1..j6)"
    try:
        n_t = len(out.telemetry)
    except TypeError:
        return f"returned telemetry that is {_what(out.telemetry)}, not a tuple of {n_fields} numbers"
    if n_t != n_fields:
        names = ", ".join(fields) if n_fields <= 6 else f"{', '.join(fields[:6])}, ..."
        return f"returned {n_t} telemetry values for its {n_fields} telemetry_fields ({names})"
    for name, value in zip(COMMAND_FIELDS, (cmd.v_B, cmd.omega_B, *cmd.q_dot)):
        if not _is_number(value):
            return f"returned a command whose {name} is {_what(value)}, not a number"
    for name, value in zip(fields, out.telemetry):
        if not _is_number(value):
            return f"returned telemetry {name} that is {_what(value)}, not a number"
    return None


def _is_number(value: object) -> bool:
    """A real number, as float() takes it: not a string, and not an array of one or more numbers (a numpy
    scalar or a 0-d array is a number)."""
    if isinstance(value, (str, bytes)) or getattr(value, "ndim", 0) != 0:
        return False
    try:
        float(value)
    except Exception:  # TypeError, ValueError, OverflowError (an int too large), or a user's type's own
        return False
    return True


def not_finite(command: tuple[float, ...]) -> str | None:
    """'v_B = inf' for the first of the command's eight floats (v_B, omega_B, q_dot) that is not finite, or None."""
    for name, value in zip(COMMAND_FIELDS, command):
        if not math.isfinite(value):
            return f"{name} = {value}"
    return None
