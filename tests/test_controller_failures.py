"""A user's controller cannot crash mmsim or hide a result: whatever it raises or returns, the run ends with
a verdict (controller_error, or fault for a command that is not finite) whose reason names the controller's
class, the method, the tick's time and what was wrong; the summary and the recording are written; the
controller's own traceback is in the summary (and on stderr with --debug), mmsim's runner is not in it."""

from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pytest

from mmsim.cli import main
from mmsim.control.api import Command, Controller, Tick
from mmsim.paths import Line
from mmsim.scenario.types import Scenario
from mmsim.sim.runner import Runner
from mmsim.sweep import aggregate, draw_trials, run_trials
from mmsim.testing import assert_holds

from support import HOME_WRIST

SCENARIO = Scenario(name="short", source="", path=Line(HOME_WRIST, (HOME_WRIST[0] + 2.0, HOME_WRIST[1], HOME_WRIST[2])),
                    duration=0.5)
STILL = Command(0.0, 0.0, (0.0,) * 6)
FAIL_AT_S = 0.2


class _Base(Controller):
    telemetry_fields = ("a", "b")

    def reset(self, observation):
        pass

    def answer(self, observation):
        return Tick(STILL, (1.0, 2.0))

    def step(self, observation):
        if observation.t >= FAIL_AT_S - 1e-9:
            return self.answer(observation)
        return Tick(STILL, (1.0, 2.0))


def _make(name: str, answer=None, **methods):
    attrs = dict(methods)
    if answer is not None:
        attrs["answer"] = lambda self, observation: answer()
    return type(name, (_Base,), attrs)


def _raise(exc):
    def method(self, *args):
        raise exc
    return method


class _Unreadable(Exception):
    def __str__(self):
        raise ValueError("no message")


class _OwnBaseException(BaseException):
    """Not an Exception: what a user's code may still raise."""


# name: (the controller class, the status, fragments of the reason)
CASES = {
    "raises_in_step": (_make("RaisesInStep", answer=lambda: 1 / 0), "controller_error",
                       ("RaisesInStep", "ZeroDivisionError", "step()", "t = 0.200 s")),
    "raises_in_reset": (_make("RaisesInReset", reset=_raise(KeyError("start"))), "controller_error",
                        ("RaisesInReset", "KeyError", "reset()", "t = 0.000 s")),
    "raises_in_init": (_make("RaisesInInit", __init__=_raise(ValueError("no gains"))), "controller_error",
                       ("RaisesInInit", "ValueError: no gains", "__init__()")),
    "system_exit": (_make("Exits", answer=lambda: (_ for _ in ()).throw(SystemExit(0))), "controller_error",
                    ("Exits", "SystemExit", "t = 0.200 s")),
    "returns_none": (_make("ReturnsNone", answer=lambda: None), "controller_error",
                     ("ReturnsNone", "returned None, not a Tick", "t = 0.200 s")),
    "returns_a_tuple": (_make("ReturnsTuple", answer=lambda: (0.0, 0.0, (0.0,) * 6)), "controller_error",
                        ("ReturnsTuple", "returned a tuple, not a Tick")),
    "three_joint_rates": (_make("ThreeRates", answer=lambda: Tick(Command(0.0, 0.0, (0.0,) * 3), (1.0, 2.0))),
                          "controller_error", ("ThreeRates", "3 joint rates in q_dot, not 6")),
    "one_telemetry_value_for_two": (_make("OneValue", answer=lambda: Tick(STILL, (1.0,))), "controller_error",
                                    ("OneValue", "1 telemetry values for its 2 telemetry_fields (a, b)")),
    # A malformed answer is the controller's error before anything in it is judged as a command.
    "a_nan_speed_and_three_telemetry_values": (
        _make("NaNAndThree", answer=lambda: Tick(Command(math.nan, 0.0, (0.0,) * 6), (1.0, 2.0, 3.0))),
        "controller_error", ("NaNAndThree", "3 telemetry values for its 2 telemetry_fields (a, b)")),
    "a_string_command": (_make("Strings", answer=lambda: Tick(Command("fast", 0.0, (0.0,) * 6), (1.0, 2.0))),
                         "controller_error", ("Strings", "v_B is a str, not a number")),
    "a_string_in_the_telemetry": (_make("WordyTelemetry", answer=lambda: Tick(STILL, (1.0, "two"))), "controller_error",
                                  ("WordyTelemetry", "telemetry b that is a str, not a number", "t = 0.200 s")),
    "telemetry_too_large_for_a_float": (_make("HugeTelemetry", answer=lambda: Tick(STILL, (10**400, 2.0))),
                                        "controller_error", ("HugeTelemetry", "telemetry a that is an int too large for a float")),
    "a_speed_too_large_for_a_float": (_make("HugeSpeed", answer=lambda: Tick(Command(10**400, 0.0, (0.0,) * 6),
                                                                              (1.0, 2.0))),
                                      "controller_error", ("HugeSpeed", "v_B is an int too large for a float")),
    "telemetry_none": (_make("NoTelemetry", answer=lambda: Tick(STILL, None)), "controller_error",
                       ("NoTelemetry", "telemetry that is None, not a tuple of 2 numbers", "t = 0.200 s")),
    "telemetry_a_generator": (_make("GeneratedTelemetry", answer=lambda: Tick(STILL, (v for v in (1.0, 2.0)))),
                              "controller_error", ("GeneratedTelemetry", "telemetry that is a generator")),
    "q_dot_a_generator": (_make("GeneratedRates", answer=lambda: Tick(Command(0.0, 0.0, (v for v in (0.0,) * 6)),
                                                                      (1.0, 2.0))),
                          "controller_error", ("GeneratedRates", "q_dot is a generator, not 6 joint rates")),
    "q_dot_a_column": (_make("ColumnRates", answer=lambda: Tick(Command(0.1, 0.0, np.zeros((6, 1))), (1.0, 2.0))),
                       "controller_error", ("ColumnRates", "qd1 is a ndarray, not a number")),
    "a_complex_speed": (_make("ComplexSpeed", answer=lambda: Tick(Command(1j, 0.0, (0.0,) * 6), (1.0, 2.0))),
                        "controller_error", ("ComplexSpeed", "v_B is a complex, not a number")),
    "an_exception_whose_message_raises": (_make("UnreadableError", answer=lambda: _raise(_Unreadable())(None)),
                                          "controller_error",
                                          ("UnreadableError", "_Unreadable: (its message could not be read")),
    "a_message_that_would_drive_the_terminal": (_make("Escapes", answer=lambda: _raise(RuntimeError("\x1b[2Jred"))(None)),
                                                "controller_error", ("Escapes", "RuntimeError: \\x1b[2Jred")),
    "a_base_exception_of_its_own": (_make("OwnBase", answer=lambda: _raise(_OwnBaseException("stop"))(None)),
                                    "controller_error", ("OwnBase", "_OwnBaseException: stop", "t = 0.200 s")),
    "a_base_exception_in_init": (_make("OwnBaseInInit", __init__=_raise(_OwnBaseException("no"))), "controller_error",
                                 ("OwnBaseInInit", "_OwnBaseException: no", "__init__()")),
    "generator_exit": (_make("Closes", answer=lambda: _raise(GeneratorExit())(None)), "controller_error",
                       ("Closes", "GeneratorExit")),
    "telemetry_fields_twice_one_name": (_make("SameName", telemetry_fields=("a", "a")), "controller_error",
                                        ("SameName", "telemetry_fields names 'a' twice")),
    "telemetry_fields_a_string": (_make("OneString", telemetry_fields="ab"), "controller_error",
                                  ("OneString", "telemetry_fields is the string 'ab', not a tuple of names")),
    "telemetry_fields_an_empty_name": (_make("EmptyName", telemetry_fields=("a", "")), "controller_error",
                                       ("EmptyName", "telemetry_fields holds '', not a name")),
    "infinite_speed": (_make("Runaway", answer=lambda: Tick(Command(math.inf, 0.0, (0.0,) * 6), (1.0, 2.0))),
                       "fault", ("Runaway", "v_B = inf", "t = 0.200 s")),
    "nan_joint_rate": (_make("NaNJoint", answer=lambda: Tick(Command(0.0, 0.0, (0.0, 0.0, math.nan, 0.0, 0.0, 0.0)),
                                                             (1.0, 2.0))), "fault", ("NaNJoint", "qd3 = nan")),
}


@pytest.mark.parametrize("case", CASES)
def test_a_failing_controller_ends_the_run_with_its_verdict(case):
    cls, status, fragments = CASES[case]
    result = Runner(SCENARIO, controller=cls).run()
    v = result.verdict
    assert v.status == status, v
    for fragment in fragments:
        assert fragment in v.reason, (fragment, v.reason)
    assert not any(ord(c) < 32 or 127 <= ord(c) < 160 for c in v.reason), v.reason  # nothing a terminal acts on
    summary = result.summary()
    assert summary["verdict"]["status"] == status
    json.dumps(summary, allow_nan=False)  # the summary is still whole, strict JSON
    if status == "fault":
        assert result.controller_failure is None and result.fault
    assert result.violations == 0  # nothing was driven with the bad answer


def test_the_traceback_is_the_controllers_own():
    cls = CASES["raises_in_step"][0]
    failure = Runner(SCENARIO, controller=cls).run().controller_failure
    assert failure["method"] == "step" and failure["exception"] == "ZeroDivisionError"
    text = "".join(failure["traceback"])
    assert __file__.rsplit("/", 1)[-1] in text and "1 / 0" in text
    assert "runner.py" not in text and "mmsim/sim" not in text


USER_CONTROLLER = '''
from mmsim.control.api import Command, Controller, Tick

class Broken(Controller):
    telemetry_fields = ()

    def reset(self, observation):
        pass

    def step(self, observation):
        if observation.t > 0.1:
            return helper(observation)
        return Tick(Command(0.0, 0.0, (0.0,) * 6), ())

def helper(observation):
    raise RuntimeError("my bug at %.2f" % observation.t)
'''


def test_the_command_line_writes_the_summary_and_the_recording_and_says_why(tmp_path, capsys):
    module = tmp_path / "broken.py"
    module.write_text(textwrap.dedent(USER_CONTROLLER))
    scenario = tmp_path / "s.toml"
    scenario.write_text('duration = 1\n[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [3, -0.15, 0.95]\n')
    summary, rrd = tmp_path / "s.json", tmp_path / "r.rrd"
    code = main(["run", str(scenario), "--controller", f"{module}:Broken", "--summary", str(summary), "--rrd",
                 str(rrd), "--quiet", "--debug"])
    assert code == 3
    err = capsys.readouterr().err
    last = err.splitlines()[-1]
    assert last.startswith("mmsim: controller_error: the controller ") and "Broken raised RuntimeError: my bug" in last
    assert "broken.py" in err and "helper(observation)" in err  # --debug: the user's frames
    assert "Traceback" not in err and "runner.py" not in err
    s = json.loads(summary.read_text())
    assert s["verdict"]["status"] == "controller_error" and s["controller_error"]["method"] == "step"
    assert rrd.stat().st_size > 0


def test_a_sweep_gives_the_failing_trial_its_verdict_and_goes_on():
    calls = []

    class FailsOnce(_Base):
        def step(self, observation):
            calls.append(observation.t)
            if self.setup.scenario.seed % 2 == 0 and observation.t >= FAIL_AT_S:
                raise RuntimeError("even seeds fail")
            return super().step(observation)

    rows = run_trials(SCENARIO, draw_trials(SCENARIO, 4, seed=3), controller=FailsOnce, workers=1)
    statuses = {r["index"]: (r["seed"] % 2, r["verdict"]["status"]) for r in rows}
    assert len(rows) == 4 and {s for s in statuses.values()} <= {(0, "controller_error"), (1, "incomplete")}
    assert any(s == "controller_error" for _, s in statuses.values())
    failed = [r for r in rows if r["verdict"]["status"] == "controller_error"]
    assert all("even seeds fail" in r["verdict"]["reason"] and r["controller_error"]["traceback"] for r in failed)
    totals = aggregate(rows)  # the totals count them (they were in no total before)
    assert totals["controller_error_trials"] == len(failed)
    assert sum(totals[f"{k}_trials"] for k in ("faulted", "controller_error", "incomplete", "infeasible")) == len(rows)


def test_assert_holds_fails_with_the_reason_and_hides_its_own_frame():
    cls = CASES["raises_in_step"][0]
    with pytest.raises(AssertionError) as info:
        assert_holds(SCENARIO, controller=cls)
    assert "controller_error" in str(info.value) and "ZeroDivisionError" in str(info.value)
    frames = [f for f in info.traceback if f.name == "assert_holds"]
    assert frames and all(f.ishidden(info) for f in frames)  # pytest leaves mmsim's frame out of the report


def test_the_sweeps_totals_line_counts_the_controller_errors(tmp_path, capsys):
    module = tmp_path / "broken.py"
    module.write_text(textwrap.dedent(USER_CONTROLLER))
    scenario = tmp_path / "s.toml"
    scenario.write_text('duration = 1\n[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [3, -0.15, 0.95]\n')
    out = tmp_path / "t.json"
    code = main(["sweep", str(scenario), "--trials", "2", "--workers", "1", "--controller", f"{module}:Broken",
                 "--out", str(out)])
    assert code == 3
    assert "2 trials, 0 violating, 0 faulted, 2 controller errors, 0 incomplete" in capsys.readouterr().out
    assert json.loads(out.read_text())["aggregate"]["controller_error_trials"] == 2
