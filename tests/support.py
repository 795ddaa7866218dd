"""Builders the controller tests share: a ControllerSetup, an Observation, a Coordination, from the public API."""

from __future__ import annotations

import dataclasses

import numpy as np

from mmsim.control.api import ControllerSetup, Observation
from mmsim.control.coordinated import Coordination
from mmsim.control.ik import AnalyticIK
from mmsim.paths import Line
from mmsim.scenario.types import Gains, Guard, Scenario, Start, Workspace

CTRL_DT = 0.01  # [s] the default control period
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
