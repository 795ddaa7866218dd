"""The door for a researcher's own controller: a `Controller` subclass in their module, run from the shell
(`--controller MODULE:CLASS`, a dotted module in the current folder or a .py file) and from Python, with the
same per-step workspace check, verdict, summary, recording and sweeps; the tick's contract (a frozen
observation in, a command and the declared telemetry out); bad references as one-line errors; a Runner
that runs twice from a clean state."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mmsim.cli import main
from mmsim.control.api import Command, Controller, Observation, Tick
from mmsim.errors import UsageError
from mmsim.paths import Line
from mmsim.scenario.loader import load_scenario
from mmsim.scenario.types import BaseHold, Obstacle, OdometryNoise, Push, Scenario, Start
from mmsim.sim.runner import Runner
from mmsim.sweep import draw_trials, run_trials

ROOT = Path(__file__).resolve().parent.parent
LINE = ROOT / "scenarios" / "line.toml"

# A user's controller: the arm stretches out along j3 at a constant rate until the workspace is left.
STRETCH = '''
from mmsim.control import Command, Controller, Tick


class Stretch(Controller):
    """Opens the elbow at 0.2 rad/s and keeps the base still: leaves the workspace by P_max."""

    telemetry_fields = ("q3", "rho_A")

    def reset(self, observation):
        self.seen = []

    def step(self, observation):
        self.seen.append(observation)
        q3 = observation.arm_q[2]
        return Tick(Command(0.0, 0.0, (0.0, 0.0, 0.2, 0.0, 0.0, 0.0)), (q3, float("nan")))
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_controllers.py").write_text(STRETCH)
    monkeypatch.chdir(tmp_path)
    return tmp_path / "my_controllers.py"


def test_a_users_controller_runs_from_the_command_line_with_the_workspace_check(user_module, tmp_path, capsys):
    out = tmp_path / "s.json"
    for spec in ("my_controllers:Stretch", f"{user_module}:Stretch"):
        code = main(["run", str(LINE), "--controller", spec, "--duration", "8", "--summary", str(out), "--quiet"])
        err = capsys.readouterr().err
        assert code == 1, err
        s = json.loads(out.read_text())
        assert s["controller"] == spec and s["verdict"]["status"] == "violated"
        assert s["workspace"]["violations"] > 0 and "above P_max" in s["verdict"]["reason"]
        assert err.splitlines()[-1].startswith("mmsim: violated: the wrist left the workspace")
        assert s["tracking"]["max_rho_A_m"] is None  # the controller writes NaN: no value, null in JSON
        assert s["tracking"]["max_path_error_m"] > 0.05  # measured from outside, whatever the controller says


@pytest.mark.parametrize("spec, fragment", [
    ("no_such_module:X", "no module named 'no_such_module'"),
    ("my_controllers:Nope", "has no 'Nope'; its controllers: Stretch"),
    ("json:JSONDecoder", "is not a concrete subclass of mmsim.control.Controller"),
    ("missing_file.py:X", "file missing_file.py not found"),
    ("magic", "unknown controller 'magic'"),
])
def test_a_bad_controller_reference_is_one_line_and_exit_2(user_module, capsys, spec, fragment):
    assert main(["run", str(LINE), "--controller", spec, "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mmsim: ") and fragment in err, err


def test_a_module_that_fails_to_import_is_one_line(tmp_path, monkeypatch, capsys):
    (tmp_path / "broken.py").write_text("raise RuntimeError('half written')\n")
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(LINE), "--controller", "broken:X", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "RuntimeError: half written" in err


class Recorder(Controller):
    """Keeps every observation it is handed and commands nothing."""

    telemetry_fields = ("t_seen",)

    def reset(self, observation):
        self.seen = [observation]

    def step(self, observation):
        self.seen.append(observation)
        return Tick(Command(0.0, 0.0, (0.0,) * 6), (observation.t,))


def _scenario(**kw) -> Scenario:
    return Scenario(name="api", source="", path=Line((0.55, -0.15, 0.95), (3.0, -0.15, 0.95)), **{"duration": 1.0, **kw})


def test_the_observation_is_a_frozen_copy_and_the_telemetry_is_what_the_controller_declares():
    runner = Runner(_scenario(start=Start(base_pose=(0.1, 0.2, 0.3))), controller=Recorder)
    result = runner.run()
    seen = runner.parts.controller.seen
    first = seen[0]
    assert isinstance(first, Observation) and isinstance(first.arm_q, tuple) and isinstance(first.base_pose, tuple)
    with pytest.raises((AttributeError, TypeError)):
        first.arm_q[0] = 1.0  # a value, not a view of the simulator's arrays
    assert first.base_pose == pytest.approx((0.1, 0.2, 0.3)) and first.t == 0.0
    assert [o.t for o in seen[1:]] == pytest.approx(result.t.tolist())
    assert set(result.telemetry) == {"t_seen"}
    np.testing.assert_allclose(result.telemetry["t_seen"], result.t, atol=1e-6)
    s = result.summary()
    assert s["tracking"]["max_rho_A_m"] is None and s["figure4"]["rho_r_min_m"] is None
    json.dumps(s, allow_nan=False)


def test_a_controller_can_be_composed_from_python_and_run_in_a_sweep():
    class Builtin(Controller):  # defined here: runs in-process (workers=1)
        def reset(self, observation):
            pass

        def step(self, observation):
            return Tick(Command(0.0, 0.0, (0.0,) * 6), ())

    sc = _scenario(duration=0.5)
    rows = run_trials(sc, draw_trials(sc, 2, seed=0), controller=Builtin, workers=1)
    assert [r["verdict"]["status"] for r in rows] == ["incomplete", "incomplete"]
    with pytest.raises(UsageError, match="not a subclass"):
        Runner(sc, controller=dict)


def test_a_users_module_runs_in_sweep_workers(user_module):
    sc = _scenario(duration=8.0)  # the stretching elbow reaches P_max after about 7 s
    rows = run_trials(sc, draw_trials(sc, 2, seed=0), controller="my_controllers:Stretch", workers=2)
    assert all(r["verdict"]["status"] == "violated" for r in rows)


def _arrays(r) -> dict:
    out = {"P_step": r.P_step, "ctrl": r.ctrl, "base_pose": r.base_pose, "wrist": r.wrist, "t": r.t}
    out.update({f"telemetry.{k}": v for k, v in r.telemetry.items()})
    return {k: np.ascontiguousarray(v).tobytes() for k, v in out.items()}


def test_a_second_run_starts_from_a_clean_state():
    """Noise (the rng), a push (applied forces), a timed obstacle (the model's contact flags), a hold: the
    second run() of a Runner gives the first one's arrays bit for bit."""
    sc = _scenario(duration=6.0, seed=4, disturbances=(
        OdometryNoise(0.0, 100.0, sigma_xy=0.01, sigma_yaw=0.01), Push(1.0, 4.0, "base", (0.0, 150.0, 0.0)),
        BaseHold(2.0, 3.0)), obstacles=(Obstacle("cart", (2.0, 1.5, 0.35), (0.1, 0.3, 0.35), start=2.5, end=3.5),))
    runner = Runner(sc)
    first, second = _arrays(runner.run()), _arrays(runner.run())
    assert first.keys() == second.keys()
    for name in first:
        assert first[name] == second[name], name


def test_the_python_api_from_the_package_root():
    code = textwrap.dedent("""
        import sys
        import mmsim
        result = mmsim.Runner(mmsim.load_scenario(sys.argv[1])).run(duration=1.0)
        print(result.verdict.status, isinstance(result, mmsim.Result), "mujoco" in sys.modules)
    """)
    proc = subprocess.run([sys.executable, "-c", code, str(LINE)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.stdout.split() == ["incomplete", "True", "True"], proc.stderr
    lazy = subprocess.run([sys.executable, "-c", "import sys, mmsim; print('mujoco' in sys.modules)"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert lazy.stdout.strip() == "False"  # `import mmsim` alone does not load the simulator


def test_the_composed_pipeline_of_the_docs_runs():
    """docs/controllers.md's example: the paper's laws with only the guard's final stage hold the workspace
    on the U-turn, which the paper's controller alone leaves."""
    from mmsim.control.coordinated import CoordinatedController
    from mmsim.control.guard import WorkspaceBounds
    from mmsim.control.paper import PaperBaseLaw, PaperReferenceLaw
    from mmsim.control.safety_filter import WorkspaceSafetyFilter

    class PaperWithFilter(CoordinatedController):
        def __init__(self, setup):
            sc = setup.scenario
            bounds = WorkspaceBounds.of(setup.geometry, sc.workspace, sc.guard)
            stage = WorkspaceSafetyFilter(setup.geometry, setup.limits, bounds, sc.guard.kappa,
                                          sc.guard.joint_limit_margin)
            super().__init__(setup, reference_law=PaperReferenceLaw(sc.gains), base_law=PaperBaseLaw(sc.gains),
                             joint_stages=(stage,))

    sc = load_scenario(ROOT / "scenarios" / "u_turn.toml")
    composed = Runner(sc, controller=PaperWithFilter).run()
    assert composed.violations == 0 and "guard_active" in composed.telemetry
    assert Runner(sc, controller="paper").run().violations > 0
