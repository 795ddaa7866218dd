"""A run's verdict: its status, the one sentence that says why, and when. One precedence of causes for
`mmsim run`, `check` and `sweep`, and the exit status each status maps to.

Precedence, first to last: interrupted (the run was cut short by Ctrl-C or SIGTERM: nothing after that
was simulated), violated (the workspace was left: the property CI asserts, reported even if the run went
on to fail otherwise), fault (the run could not go on: the simulation diverged, or a command was not
finite), controller_error (the controller raised, or returned something that is not a command), incomplete
(the path was not finished: stalled, blocked, or out of time), infeasible (a sweep's trial whose drawn values
the loader refuses: not run), ok.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

from mmsim.errors import EXIT_FAILED, EXIT_FAULT, EXIT_INTERRUPTED, EXIT_OK

STATUSES = ("interrupted", "violated", "fault", "controller_error", "incomplete", "infeasible", "ok")  # precedence
EXIT_STATUS = {"ok": EXIT_OK, "violated": EXIT_FAILED, "incomplete": EXIT_FAILED, "infeasible": EXIT_FAILED,
               "fault": EXIT_FAULT, "controller_error": EXIT_FAULT, "interrupted": EXIT_INTERRUPTED}


class Verdict(NamedTuple):
    status: str  # one of STATUSES
    reason: str | None  # one sentence naming the cause; None when ok
    at_s: float | None  # simulated time of the cause [s]; None when ok

    @property
    def exit_status(self) -> int:
        return EXIT_STATUS[self.status]

    def as_dict(self) -> dict:
        return {"status": self.status, "reason": self.reason, "at_s": self.at_s}


OK = Verdict("ok", None, None)


def decide(causes: Iterable[Verdict]) -> Verdict:
    """The cause of highest precedence (the earliest of equal status); OK when there is none."""
    return min(causes, key=lambda v: (STATUSES.index(v.status), v.at_s if v.at_s is not None else 0.0), default=OK)


def worst(verdicts: Iterable[Verdict]) -> Verdict:
    """The verdict of a set of runs (check, sweep): the one of highest precedence."""
    return min(verdicts, key=lambda v: STATUSES.index(v.status), default=OK)
