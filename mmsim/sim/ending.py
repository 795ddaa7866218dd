"""How a run ended, and the words for why it stalled or ran out of time (read off the physics state, never the
controller)."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from mmsim.model.spec import ARM_JOINTS
from mmsim.output.verdict import Verdict, decide
from mmsim.sim.controller_calls import ControllerFailure

AT_LIMIT_RAD = 0.03  # a joint this close to a limit counts as at it [rad]
PACE_WINDOW_S = 10.0  # [s] the pace of a run that ran out of time is measured over its last this many seconds


class Fault(NamedTuple):
    """Why a run could not go on (the verdict fault): the physics diverged, or a command was not finite."""

    sim_time_s: float  # [s]
    message: str

    def __str__(self) -> str:
        return f"simulation fault at t = {self.sim_time_s:.3f} s: {self.message}"


@dataclasses.dataclass
class Ending:
    """What ended a run, filled in by the runner as it happens."""

    completed_at: float = math.nan  # [s] when the wrist reached the path's end
    fault: Fault | None = None
    controller_error: ControllerFailure | None = None
    interrupted_at: float | None = None  # [s]
    stalled: tuple[float, str] | None = None  # (since [s], the reason)


class StallState(NamedTuple):
    """What a stalled run's reason is made of, from the simulated state when it stalled."""

    fraction: float  # share of the path the wrist has passed along
    arm_q: tuple[float, float, float]  # j1..j3 [rad]
    q_min: tuple[float, ...]  # the joints' limits [rad]
    q_max: tuple[float, ...]
    contacts: tuple[tuple[str, str], ...]  # (`base` or `arm`, obstacle name) of each obstacle the robot touches
    wrist_gap_m: float  # the wrist's distance to the next point of the path it has to reach [m]


def stall_reason(state: StallState, since: float) -> str:
    """One sentence: since when no progress, how far along, and what holds the robot."""
    causes = [f"the {part} is blocked by contact with obstacle {name!r}" for part, name in state.contacts]
    for i, name in enumerate(ARM_JOINTS[:3]):
        for limit in (state.q_min[i], state.q_max[i]):
            if abs(state.arm_q[i] - limit) < AT_LIMIT_RAD:
                causes.append(f"{name} is at its limit ({math.degrees(limit):.0f} deg)")
    if not causes:
        causes.append(f"the wrist is {state.wrist_gap_m:.2f} m from the path")
    return (f"stalled: no progress along the path since t = {since:.1f} s, at {percent(state.fraction)} of "
            f"the path; {' and '.join(causes)}")


def percent(fraction: float) -> str:
    """'42 %'; never '100 %' for a fraction below 1 (a path not finished is not said to be)."""
    shown = f"{100 * fraction:.0f}"
    return f"{100 * fraction:.1f} %" if shown == "100" and fraction < 1.0 else f"{shown} %"


def out_of_time_reason(end_time_s: float, fraction: float, pace: float | None) -> str:
    """The path was not finished in the run's time; pace: the share of the path passed per second over the
    last PACE_WINDOW_S (None when not measured), to say how much longer it would have taken."""
    text = f"the path was not finished by the end of the run (t = {end_time_s:.1f} s, {percent(fraction)} of the path)"
    if pace is not None and pace > 0.0:
        more = (1.0 - fraction) / pace
        text += (f"; at its pace of the last {PACE_WINDOW_S:.0f} s ({percent(pace * PACE_WINDOW_S)} of the path) the "
                 f"wrist would have needed about {more:.0f} s more")
    elif pace is not None:
        text += f"; the wrist made no progress in the last {PACE_WINDOW_S:.0f} s"
    return text


def verdict_of(ending: Ending, steps, sim_dt: float, end_time_s: float, fraction: float,
               pace: float | None = None) -> Verdict:
    """The run's verdict from how it ended and its per-step statistics (`mmsim.sim.records.StepStats`)."""
    causes = []
    if ending.interrupted_at is not None:
        causes.append(Verdict("interrupted", f"interrupted at t = {ending.interrupted_at:.2f} s (Ctrl-C or SIGTERM); "
                                             "the recording and the summary hold the run up to then",
                              ending.interrupted_at))
    if steps.first_violation is not None:
        step, P = steps.first_violation
        if P != P:
            bound = "not a number (the state was not finite)"
        else:
            below = P < steps.P_min
            excess = 1000 * abs(P - (steps.P_min if below else steps.P_max))
            bound = (f"{P:.4f} m, {excess:.2f} mm below P_min = {steps.P_min} m" if below else
                     f"{P:.4f} m, {excess:.2f} mm above P_max = {steps.P_max} m")
        at = step * sim_dt
        worst = f"worst {-1000 * steps.min_margin:.1f} mm" if steps.min_margin == steps.min_margin else "worst unknown"
        causes.append(Verdict("violated", f"the wrist left the workspace at t = {at:.3f} s: shoulder-wrist distance "
                                          f"{bound}; {steps.violations} physics steps outside "
                                          f"[{steps.P_min}, {steps.P_max}] m, {worst}", at))
    if ending.fault is not None:
        causes.append(Verdict("fault", str(ending.fault), ending.fault.sim_time_s))
    if ending.controller_error is not None:
        causes.append(Verdict("controller_error", ending.controller_error.reason, ending.controller_error.at_s))
    ended_early = ending.interrupted_at is not None or ending.fault is not None or ending.controller_error is not None
    if ending.stalled is not None:
        since, reason = ending.stalled
        causes.append(Verdict("incomplete", reason, since))
    elif math.isnan(ending.completed_at) and not ended_early:
        causes.append(Verdict("incomplete", out_of_time_reason(end_time_s, fraction, pace), end_time_s))
    return decide(causes)
