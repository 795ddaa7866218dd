"""Builders the controller tests share: a ControllerSetup, an Observation, a Coordination, from the public API."""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from mmsim.control.api import ControllerSetup, Observation
from mmsim.control.coordinated import Coordination
from mmsim.control.ik import AnalyticIK
from mmsim.model.spec import ArmGeometry, RobotLimits
from mmsim.paths import Line
from mmsim.scenario.types import Gains, Guard, Scenario, Start, Workspace

CTRL_DT = 0.01  # [s] the default control period
SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"  # the checkout's shipped scenarios
# The robot's constants as the model README gives them (standard DH, Corke; joint limits Wang & Chen; the
# assumed base and speed limits): `arm` fixture; tests/test_model.py checks the compiled model agrees.
_LIMITS_DEG = ((-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266))
PUMA = SimpleNamespace(
    geometry=ArmGeometry(a2=0.4318, a3=0.0203, d3=0.15005, d4=0.4318, shoulder_height_m=0.65 + 0.6718,
                         q_min=tuple(math.radians(lo) for lo, _ in _LIMITS_DEG),
                         q_max=tuple(math.radians(hi) for _, hi in _LIMITS_DEG)),
    limits=RobotLimits(v_max=1.0, omega_max=1.5, accel_max=1.0, alpha_max=3.0, q_dot_max=(1.0, 1.0, 1.0, 2.0, 2.0, 2.0)))
HOME_Q = np.array([0.0, 0.174533, -2.967060, 0.0, -0.349066, 0.0])  # the model's `home` keyframe [rad]
HOME_WRIST = (0.55, -0.15, 0.95)  # [m] about where the home keyframe puts the wrist centre


def make_setup(robot, path=None, *, gains: Gains | None = None, guard: Guard | None = None,
               workspace: Workspace | None = None, start: Start | None = None, ik=None) -> ControllerSetup:
    """A setup for a controller on the robot's geometry and limits, with a scenario built in code."""
    path = path if path is not None else Line(HOME_WRIST, (HOME_WRIST[0] + 3.0, HOME_WRIST[1], HOME_WRIST[2]))
    sc = Scenario(name="test", source="", path=path)
    changes = {k: v for k, v in (("gains", gains), ("guard", guard), ("workspace", workspace), ("start", start))
               if v is not None}
    sc = dataclasses.replace(sc, **changes)
    return ControllerSetup(sc, robot.geometry, robot.limits, ik if ik is not None else AnalyticIK(robot.geometry))


def observe(base_pose, arm_q, t: float = 0.0) -> Observation:
    return Observation(float(t), tuple(float(v) for v in base_pose), tuple(float(v) for v in arm_q))


_ZERO = Coordination(*([0.0] * len(Coordination._fields)))


def coordination(**fields) -> Coordination:
    """A Coordination with the given fields and every other one 0 (speed_A 1: a unit-speed path)."""
    return _ZERO._replace(**{"speed_A": 1.0, **fields})


def telemetry(controller, tick) -> dict[str, float]:
    """A tick's telemetry by name."""
    return dict(zip(controller.telemetry_fields, tick.telemetry))


@functools.cache
def shipped_run(name: str, controller="paper", duration: float | None = None):
    """(scenario, Result) of a shipped scenario under a controller (a name or a class), run once per test
    session: the closed-loop claims share these runs. duration [s]: None for the scenario's own."""
    from mmsim.scenario.loader import load_scenario, with_overrides
    from mmsim.sim.runner import Runner

    sc = load_scenario(SCENARIOS / f"{name}.toml")
    if duration is not None:
        sc = with_overrides(sc, duration=duration)
    return sc, Runner(sc, controller=controller).run()
