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
    text = " ".join(str(err).split())
    what = f"{type(err).__name__}: {text}" if text else type(err).__name__
    return ControllerFailure(t, method, f"the controller {controller} raised {what} in {method}() at t = {t:.3f} s",
                             type(err).__name__, tuple(traceback.format_list(frames)))


def _what(value: object) -> str:
    return "None" if value is None else f"a {type(value).__name__}"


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
    try:
        float(value)
    except (TypeError, ValueError, OverflowError):  # (an int too large for a float)
        return False
    return not isinstance(value, (str, bytes))


def not_finite(cmd: Command) -> str | None:
    """'v_B = inf' for the first command field that is not a finite number, or None."""
    for name, value in zip(COMMAND_FIELDS, (cmd.v_B, cmd.omega_B, *cmd.q_dot)):
        if not math.isfinite(float(value)):
            return f"{name} = {float(value)}"
    return None
