"""How a run ended, and the words for why it stalled (read off the physics state, not the controller)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mmsim.errors import SimulationFault
from mmsim.model.spec import ARM_JOINTS
from mmsim.output.verdict import Verdict, decide

AT_LIMIT_RAD = 0.03  # a joint this close to a limit counts as at it [rad]


@dataclasses.dataclass
class Ending:
    """What ended a run, filled in by the runner as it happens."""

    completed_at: float = math.nan  # [s] when the wrist reached the path's end
    fault: SimulationFault | None = None
    interrupted_at: float | None = None  # [s]
    stalled: tuple[float, str] | None = None  # (since [s], the reason)


def stall_reason(runner, since: float) -> str:
    """One sentence: since when no progress, how far along, and what holds the robot (from the physics)."""
    d, rb, tracker = runner.data, runner.robot, runner.tracker
    causes = _blocking_contacts(runner)
    q = d.qpos[rb.qpos_adr[3:]]
    geom = rb.geometry
    for i, name in enumerate(ARM_JOINTS[:3]):
        for limit in (geom.q_min[i], geom.q_max[i]):
            if abs(q[i] - limit) < AT_LIMIT_RAD:
                causes.append(f"{name} is at its limit ({math.degrees(limit):.0f} deg)")
    if not causes:
        nxt = runner.samples.points[min(tracker.reached + 1, len(runner.samples.points) - 1)]
        gap = float(np.linalg.norm(d.site_xpos[rb.site_wrist] - nxt))
        causes.append(f"the wrist is {gap:.2f} m from the path")
    return (f"stalled: no progress along the path since t = {since:.1f} s, at {100 * tracker.fraction:.0f} % of "
            f"the path; {' and '.join(causes)}")


def _blocking_contacts(runner) -> list[str]:
    """'the base is blocked by contact with obstacle 'cart'' for each obstacle the robot touches."""
    d, m = runner.data, runner.model
    obstacles = runner.disturbances.obstacle_geoms
    base = runner.robot.base_body
    found = []
    for k in range(d.ncon):
        g1, g2 = int(d.contact.geom1[k]), int(d.contact.geom2[k])
        for ob, other in ((g1, g2), (g2, g1)):
            if ob in obstacles:
                part = "base" if m.geom_bodyid[other] == base else "arm"
                text = f"the {part} is blocked by contact with obstacle {obstacles[ob]!r}"
                if text not in found:
                    found.append(text)
    return found


def verdict_of(ending: Ending, steps, sim_dt: float, end_time_s: float, fraction: float) -> Verdict:
    """The run's verdict from how it ended and its per-step statistics (`mmsim.sim.records.StepStats`)."""
    causes = []
    if ending.interrupted_at is not None:
        causes.append(Verdict("interrupted", f"interrupted at t = {ending.interrupted_at:.2f} s (Ctrl-C or SIGTERM); "
                                             "the recording and the summary hold the run up to then",
                              ending.interrupted_at))
    if steps.first_violation is not None:
        step, P = steps.first_violation
        below = P < steps.P_min
        excess = 1000 * abs(P - (steps.P_min if below else steps.P_max))
        bound = f"{excess:.2f} mm below P_min = {steps.P_min} m" if below else f"{excess:.2f} mm above P_max = {steps.P_max} m"
        at = step * sim_dt
        causes.append(Verdict("violated", f"the wrist left the workspace at t = {at:.3f} s: shoulder-wrist distance "
                                          f"{P:.4f} m, {bound}; {steps.violations} physics steps outside "
                                          f"[{steps.P_min}, {steps.P_max}] m, worst {-1000 * steps.min_margin:.1f} mm",
                              at))
    if ending.fault is not None:
        causes.append(Verdict("fault", str(ending.fault), ending.fault.sim_time_s))
    if ending.stalled is not None:
        since, reason = ending.stalled
        causes.append(Verdict("incomplete", reason, since))
    elif math.isnan(ending.completed_at) and ending.interrupted_at is None and ending.fault is None:
        causes.append(Verdict("incomplete", f"the path was not finished by the end of the run (t = {end_time_s:.1f} s, "
                                            f"{100 * fraction:.0f} % of the path)", end_time_s))
    return decide(causes)
