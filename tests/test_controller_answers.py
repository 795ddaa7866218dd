"""Whatever a user's controller answers, the run ends with a verdict and a whole summary, never a traceback.

Every pair of the answer's parts and odd objects: each of v_B, omega_B, q_dot, one joint rate, the telemetry and one
telemetry value is replaced by an odd object (None, a generator, arrays of several shapes, a complex number,
an int too large for a float, text, an object whose `__len__`, `__getitem__` or `__float__` raises, ...), and
the run must end as `controller_error` (its reason naming the controller) or `fault` (a value that is not
finite), or run on where the object is a number after all (a numpy scalar, a 0-d array, a bool, a
`Fraction`; a telemetry value that is not finite is recorded as it is), its summary strict JSON.
"""

from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest

from mmsim.control import Controller
from mmsim.control.api import Command, Tick
from mmsim.paths import Line
from mmsim.scenario.types import Scenario
from mmsim.sim.runner import Runner

from support import HOME_WRIST

SCENARIO = Scenario(name="answers", source="", path=Line(HOME_WRIST, (HOME_WRIST[0] + 2.0, HOME_WRIST[1],
                                                                      HOME_WRIST[2])), duration=0.05)


class _Raises:
    """An object whose every way of being read raises (a user's own type gone wrong)."""

    def __len__(self):
        raise RuntimeError("no len")

    def __getitem__(self, i):
        raise RuntimeError("no item")

    def __iter__(self):
        raise RuntimeError("no iter")

    def __float__(self):
        raise RuntimeError("no float")


ODD = {
    "None": lambda: None,
    "generator": lambda: (v for v in (0.0,) * 6),
    "column": lambda: np.zeros((6, 1)),
    "row of two": lambda: np.zeros(2),
    "empty array": lambda: np.zeros(0),
    "complex": lambda: 1j,
    "huge int": lambda: 10**400,
    "text": lambda: "0.0",
    "bytes": lambda: b"0",
    "dict": lambda: {"v": 0.0},
    "set": lambda: {0.0},
    "raises on reading": _Raises,
    "nan": lambda: float("nan"),
    "inf": lambda: -float("inf"),
}
NUMBERS = {  # odd, but numbers: the run goes on
    "numpy scalar": lambda: np.float32(0.0),
    "0-d array": lambda: np.array(0.0),
    "bool": lambda: False,
    "fraction": lambda: Fraction(1, 10**6),
    "int": lambda: 0,
}
PARTS = ("v_B", "omega_B", "q_dot", "qd3", "telemetry", "telemetry[1]")


def _controller(part: str, make):
    class Odd(Controller):
        telemetry_fields = ("a", "b")

        def reset(self, observation):
            pass

        def step(self, observation):
            v, w, q, tm = 0.0, 0.0, [0.0] * 6, [1.0, 2.0]
            value = make()
            if part == "v_B":
                v = value
            elif part == "omega_B":
                w = value
            elif part == "q_dot":
                q = value
            elif part == "qd3":
                q[2] = value
            elif part == "telemetry":
                tm = value
            else:
                tm[1] = value
            return Tick(Command(v, w, tuple(q) if isinstance(q, list) else q), tuple(tm) if isinstance(tm, list) else tm)

    return Odd


@pytest.mark.parametrize("odd", sorted(ODD) + sorted(NUMBERS))
@pytest.mark.parametrize("part", PARTS)
def test_any_answer_ends_in_a_verdict_and_a_whole_summary(part, odd):
    make = ODD.get(odd) or NUMBERS[odd]
    result = Runner(SCENARIO, controller=_controller(part, make)).run()
    status = result.verdict.status
    summary = result.summary()
    json.dumps(summary, allow_nan=False)
    runs_on = ((odd in NUMBERS and part not in ("q_dot", "telemetry"))  # (a number where a sequence belongs: no)
               or (part == "telemetry[1]" and odd in ("nan", "inf"))  # recorded as it is: not a command
               or (part == "telemetry" and odd == "row of two"))  # two numbers for the two fields
    if runs_on:
        assert status not in ("controller_error", "fault"), (part, odd, result.verdict)
        return
    assert status in ("controller_error", "fault"), (part, odd, result.verdict)
    assert ".Odd" in result.verdict.reason, result.verdict.reason  # the controller, named
    assert "\n" not in result.verdict.reason
