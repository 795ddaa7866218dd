"""Verdicts CI can trust: one precedence of causes; every failure says why (the last line printed, also
with --quiet); a stalled run ends early with what holds it; no input crashes (fuzzed files are rejected
with one line or run, and the summary is strict JSON); records grow with what was simulated; the path error
is measured from outside; and `mmsim.testing.assert_holds` for a user's own suite."""

from __future__ import annotations

import json
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmsim.cli import main
from mmsim.control.api import Command, Controller, Tick
from mmsim.errors import ScenarioError, UsageError
from mmsim.output.verdict import EXIT_STATUS, STATUSES, Verdict, decide, worst
from mmsim.paths import Line
from mmsim.paths.tracking import PathSamples
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.scenario.types import BaseHold, Obstacle, Scenario
from mmsim.sim.runner import Runner
from mmsim.testing import assert_holds

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
LINE = SCENARIOS / "line.toml"
WALL = """duration = 60.0
[path]
type = "line"
start = [0.55, -0.15, 0.95]
end = [4.55, -0.15, 0.95]
[[obstacles]]
name = "wall"
center = [1.5, 0.0, 0.3]
half_size = [0.05, 2.0, 0.3]
"""


def test_one_precedence_of_causes():
    causes = [Verdict("incomplete", "late", 9.0), Verdict("fault", "diverged", 5.0), Verdict("violated", "out", 7.0),
              Verdict("violated", "out earlier", 3.0)]
    assert decide(causes) == Verdict("violated", "out earlier", 3.0)  # the highest status, then the earliest
    assert decide(causes + [Verdict("interrupted", "Ctrl-C", 8.0)]).status == "interrupted"
    assert decide([]) == Verdict("ok", None, None) and decide([]).exit_status == 0
    assert worst([Verdict("ok", None, None), Verdict("incomplete", "x", 1.0), Verdict("fault", "y", 2.0)]).status == "fault"
    assert [EXIT_STATUS[s] for s in STATUSES] == [130, 1, 3, 3, 1, 1, 0]  # infeasible: a sweep's trial, not run
    assert worst([Verdict("infeasible", "k_A", None), Verdict("incomplete", "x", 1.0)]).status == "incomplete"


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


FAILING = {  # id: (scenario text, extra CLI args, exit status, the status, a fragment of the reason)
    "violated": (None, ["--controller", "paper", "--duration", "20"], 1, "violated", "above P_max"),
    "out_of_time": (None, ["--duration", "5"], 1, "incomplete", "not finished by the end of the run (t = 5.0 s"),
    "stalled_at_a_wall": (WALL, [], 1, "incomplete", "the base is blocked by contact with obstacle 'wall'"),
    "fault": (None, ["--duration", "3", "--controller", "NAN_AFTER_1_S"], 3, "fault", "simulation fault at t = 1.0"),
}
# A controller file that commands NaN from t = 1 s on: a fault (a file can no longer ask for a push that makes
# the physics diverge: 10 kN at most).
NAN_AFTER_1_S = """
import math
from mmsim.control.paper import PaperController
from mmsim.control.api import Tick

class NaNAfter1s(PaperController):
    def step(self, observation):
        tick = super().step(observation)
        if observation.t >= 1.0 - 1e-9:
            return Tick(tick.command._replace(omega_B=math.nan), tick.telemetry)
        return tick
"""


@pytest.mark.parametrize("case", FAILING)
def test_every_failure_says_why_on_its_last_line_also_when_quiet(tmp_path, capsys, case):
    text, args, code, status, fragment = FAILING[case]
    path = _write(tmp_path, text) if text else SCENARIOS / "base_stuck.toml" if case == "violated" else LINE
    if "NAN_AFTER_1_S" in args:
        module = tmp_path / "nan_after.py"
        module.write_text(NAN_AFTER_1_S)
        args = [f"{module}:NaNAfter1s" if a == "NAN_AFTER_1_S" else a for a in args]
    out = tmp_path / "s.json"
    assert main(["run", str(path), "--quiet", "--summary", str(out), *args]) == code
    last = capsys.readouterr().err.splitlines()[-1]
    assert last.startswith(f"mmsim: {status}: ") and fragment in last, last
    summary = json.loads(out.read_text())  # strict JSON: json.loads of a file written with allow_nan=False
    assert summary["verdict"]["status"] == status and fragment in summary["verdict"]["reason"]
    assert isinstance(summary["verdict"]["at_s"], float)


def test_a_blocked_base_ends_the_run_early(tmp_path):
    sc = load_scenario(_write(tmp_path, WALL))
    r = Runner(sc).run()
    since = r.verdict.at_s
    assert r.verdict.status == "incomplete" and since < 20.0
    assert r.sim_time_s == pytest.approx(since + sc.stall_timeout, abs=0.05)  # not the 60 s of the duration
    assert r.violations == 0


class Frozen(Controller):
    """Commands nothing: the arm stays where it started, 3 cm off the path's start."""

    def reset(self, observation):
        pass

    def step(self, observation):
        return Tick(Command(0.0, 0.0, (0.0,) * 6), ())


def test_a_frozen_arm_stalls_and_a_held_base_does_not(tmp_path):
    sc = with_overrides(load_scenario(LINE), duration=50.0)
    r = Runner(sc, controller=Frozen).run()
    assert r.verdict.status == "incomplete" and "stalled: no progress along the path since t = 0.0 s" in r.verdict.reason
    assert "the wrist is 0.0" in r.verdict.reason and r.sim_time_s == pytest.approx(sc.stall_timeout, abs=0.05)
    held = Scenario(name="held", source="", path=sc.path, duration=30.0, disturbances=(BaseHold(2.0, 25.0),))
    r = Runner(held).run()  # 23 s held, twice the stall timeout: waiting for a held base is not a stall
    assert r.verdict.status == "incomplete" and "not finished by the end of the run" in r.verdict.reason


def test_check_shows_each_scenarios_reason(capsys):
    code = main(["check", str(LINE), str(SCENARIOS / "base_stuck.toml"), "--controller", "paper", "--duration", "15"])
    out, err = capsys.readouterr()
    assert code == 1
    assert "VIOLATED" in out and "the wrist left the workspace at t =" in out
    assert err.splitlines()[-1] == "mmsim: 0 of 2 scenarios held; line (incomplete) and base_stuck (violated) did not"


def test_the_path_error_is_the_distance_to_the_desired_path():
    sc = with_overrides(load_scenario(SCENARIOS / "u_turn.toml"), duration=20.0)
    r = Runner(sc).run()
    pts = PathSamples(sc.path, spacing_m=0.001).points  # an independent, finer polyline, brute force
    a, ab = pts[:-1], np.diff(pts, axis=0)

    def nearest(w):
        u = np.clip(np.einsum("ij,ij->i", w - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        return np.min(np.linalg.norm(w - (a + u[:, None] * ab), axis=1))

    d = np.array([nearest(w) for w in r.wrist[::20]])
    # The runner samples the path every 1 cm: its chords cut the 0.15 m fillets by up to (0.01 m)^2 / (8 r) = 83 um.
    np.testing.assert_allclose(r.path_error[::20], d, atol=1.2e-4)
    s = r.summary()["tracking"]
    assert s["max_path_error_m"] == pytest.approx(float(np.max(r.path_error)), rel=1e-6)
    assert s["rms_path_error_m"] == pytest.approx(float(np.sqrt(np.mean(r.path_error.astype(float) ** 2))), rel=1e-6)
    assert np.max(r.path_error[r.t > 3.0]) < 0.03  # on the path once the start transient is over


def test_records_grow_with_what_was_simulated():
    """A 10 h duration that completes after 30 s: the records hold 30 s, and the run stays small."""
    sc = with_overrides(load_scenario(LINE), duration=36000.0)
    tracemalloc.start()
    try:
        r = Runner(sc).run()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert r.verdict.status == "ok" and r.sim_time_s < 35.0
    assert r.t.size == pytest.approx(r.sim_time_s / sc.rates.ctrl_dt, abs=2)
    assert peak < 60e6, f"{peak / 1e6:.0f} MB"


def test_assert_holds_passes_and_fails_with_the_reason():
    result = assert_holds(LINE)
    assert result.verdict.status == "ok"
    with pytest.raises(AssertionError, match=r"base_stuck \[paper, ik analytic\]: violated: the wrist left"):
        assert_holds(SCENARIOS / "base_stuck.toml", controller="paper", duration=20.0)
    with pytest.raises(AssertionError, match="from the path at t ="):
        assert_holds(LINE, max_path_error_m=0.001)
    assert_holds(LINE, max_path_error_m=0.03, after_s=3.0)
    assert_holds(LINE, duration=5.0, complete=False)


# --- no input crashes -----------------------------------------------------------------------------

EDGE_NUMBERS = ["0", "-1", "1e-300", "1e300", "-1e300", "9223372036854775807", "1e15", "nan", "inf", "'x'", "true",
                "[1, 2]"]
PLAUSIBLE = ["0.001", "0.05", "0.2", "0.5", "0.99", "1.0", "2.0", "3", "10.0", "50.0"]  # valid for many keys
KEYS = [("gains", k) for k in ("v_A0", "v_B0", "alpha_A", "alpha_B", "gamma", "k_A", "k_B", "mu_A", "mu_B", "R_min",
                               "R_max", "c_A", "c_B", "coordination_width")]
KEYS += [("rates", k) for k in ("sim_dt", "ctrl_dt", "log_dt")] + [("workspace", k) for k in ("P_min", "P_max")]
KEYS += [("guard", k) for k in ("kappa", "margin", "phi_width", "phi_max", "joint_limit_margin", "R_d")]
KEYS += [("", k) for k in ("duration", "completion_tolerance", "on_path_tolerance", "stall_timeout", "seed")]
VECTORS = {("start", "base"): 3, ("start", "arm_deg"): 6, ("start", "base_reference"): 2, ("path", "start"): 3,
           ("path", "end"): 3, ("obstacle", "center"): 3, ("obstacle", "half_size"): 3, ("push", "force"): 3}


@st.composite
def _fuzzed(draw) -> str:
    tables: dict[str, dict[str, str]] = {"": {"duration": "2.0"}, "path": {"type": "'line'", "start": "[0.55, -0.15, 0.95]",
                                                                         "end": "[3.0, -0.15, 0.95]"}}
    for section, key in draw(st.lists(st.sampled_from(KEYS), max_size=4)):
        tables.setdefault(section, {})[key] = draw(st.sampled_from(EDGE_NUMBERS + PLAUSIBLE * 2))
    for section, key in draw(st.lists(st.sampled_from(sorted(VECTORS)), max_size=2)):
        n = VECTORS[(section, key)]
        values = draw(st.lists(st.sampled_from(EDGE_NUMBERS[:8] + ["0.3", "-0.2", "1.0", "-45", "90", "-170"] * 2),
                               min_size=n, max_size=n))
        tables.setdefault(section, {})[key] = "[" + ", ".join(values) + "]"
    text = "".join(f"{k} = {v}\n" for k, v in tables.pop("").items())
    for section in ("obstacle", "push"):
        if section in tables:
            extra = tables.pop(section)
            if section == "obstacle":
                body = {"center": "[2.5, 1.5, 0.3]", "half_size": "[0.1, 0.1, 0.3]", **extra}
                text += "[[obstacles]]\n" + "".join(f"{k} = {v}\n" for k, v in body.items())
            else:
                body = {"type": "'push'", "start": "0.5", "end": "1.0", "body": "'link3'", "force": "[0, 0, 10]", **extra}
                text += "[[disturbances]]\n" + "".join(f"{k} = {v}\n" for k, v in body.items())
    for section, entries in tables.items():
        text += f"[{section}]\n" + "".join(f"{k} = {v}\n" for k, v in entries.items())
    return text


@settings(max_examples=100, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(text=_fuzzed())
def test_no_input_crashes(tmp_path, text):
    path = _write(tmp_path, text)
    try:
        sc = load_scenario(path)
        result = Runner(sc).run(duration=min(sc.duration, 2.0))
    except ScenarioError as err:  # rejected: one line naming the file (and the field)
        assert "\n" not in str(err) and str(err).startswith(str(path)), err
        return
    except UsageError as err:
        pytest.fail(f"a usage error from a scenario file: {err}")
    json.dumps(result.summary(), allow_nan=False)
    assert result.verdict.status in STATUSES and (result.verdict.reason is None) == (result.verdict.status == "ok")
    assert math.isfinite(result.sim_time_s)
