"""The parts a `Runner` is handed, and the one function that builds them from a scenario and two names.

    parts = assemble(scenario, controller="guarded", ik="analytic")   # or build RunParts yourself
    result = Runner.from_parts(parts).run()                           # Runner(scenario, ...) does both

As dm_control hands an environment its physics and its task, the runner is handed the compiled scene (with
the scenario's obstacles), its MjData, the robot's named quantities, the controller (already built from its
`ControllerSetup`, with its IK strategy), and the disturbance schedule. `assemble` is where names are
resolved (`mmsim.control.registry`), the scene is compiled, the scenario is checked against the robot (once:
a scenario `load_scenario` already checked is not checked again) and its start against the obstacles.

A user's controller that raises in `__init__` does not stop the assembly: `RunParts.controller_failure`
holds what it raised, and the run then ends at t = 0 with the verdict `controller_error` (its summary and
recording are still written).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from typing import NamedTuple

import mujoco

from mmsim.control.api import Controller, ControllerSetup
from mmsim.control.registry import check_ik, controller_class, controller_name, make_ik
from mmsim.errors import ScenarioError
from mmsim.model.robot import Robot, load_scene, sample_every_step, shipped_robot
from mmsim.scenario.feasibility import ensure_checked
from mmsim.scenario.types import Obstacle, Scenario
from mmsim.sim.controller_calls import ControllerFailure, failure_of
from mmsim.sim.disturbances import DisturbanceSchedule, add_obstacles

CONTACT_TOLERANCE_M = 1e-3  # an obstacle touching the robot this deep at the start is an overlap [m]


class RunParts(NamedTuple):
    """Everything one run is made of (the runner owns time and the records; these are handed to it)."""

    scenario: Scenario
    model: mujoco.MjModel  # the scene with the scenario's obstacles, at its physics step
    data: mujoco.MjData  # the state the runner steps
    robot: Robot  # the model's names resolved to ids, its geometry and limits
    controller: Controller | None  # built from its setup; None when its __init__ raised
    controller_name: str  # what the summary calls it: a name, or MODULE:CLASS
    ik_name: str  # `analytic`, `mink` or `both`
    disturbances: DisturbanceSchedule
    controller_failure: ControllerFailure | None = None  # what the controller's __init__ raised


def assemble(scenario: Scenario, controller="guarded", ik: str = "analytic") -> RunParts:
    """The parts of a run of `scenario` with a controller (a name, MODULE:CLASS or a Controller subclass) and
    an IK (`analytic`, `mink`, `both`). Raises UsageError for a name that does not resolve and ScenarioError
    for a scenario the robot cannot run."""
    ik_name = check_ik(ik)
    controller_cls = controller_class(controller)
    name = controller_name(controller)
    shipped = shipped_robot()  # the robot the loader checks against: its constants are this scene's
    ensure_checked(scenario, shipped)
    # The run changes its copy (timestep, timed obstacles). An obstacle's window is the run's business, not the
    # compiled scene's: trials that only shift or stretch the windows share one compile.
    boxes = tuple(dataclasses.replace(ob, start=0.0, end=math.inf) for ob in scenario.obstacles)
    model = copy.copy(_compiled_scene(boxes, scenario.rates.steps_per_tick, scenario.tool is not None))
    model.opt.timestep = scenario.rates.sim_dt
    robot = Robot.from_model(model)
    data = mujoco.MjData(model)
    check_start_contacts(scenario, model, data, robot)
    setup = ControllerSetup(scenario, robot.geometry, robot.limits, make_ik(ik_name, model, robot, scenario.rates.ctrl_dt))
    built, failure = None, None
    try:
        built = controller_cls(setup)
    except KeyboardInterrupt:
        raise
    except BaseException as err:  # the user's mistake becomes the run's verdict, not a traceback
        failure = failure_of(err, name, "__init__", 0.0)
    return RunParts(scenario, model, data, robot, built, name, ik_name, DisturbanceSchedule(scenario, robot), failure)


@functools.lru_cache(maxsize=8)
def _compiled_scene(obstacles: tuple[Obstacle, ...], steps_per_tick: int, tool_frame: bool) -> mujoco.MjModel:
    """The scene with these obstacles (their windows set aside: every box is compiled in) and the sensors
    sampled at every physics step of a control period (`mmsim.model.robot.sample_every_step`), compiled once
    per process (a compile costs ten times a copy)."""
    def edit(spec: mujoco.MjSpec) -> None:
        add_obstacles(spec, obstacles)
        sample_every_step(spec, steps_per_tick, tool_frame)

    return load_scene(edit)


def check_start_contacts(scenario: Scenario, model: mujoco.MjModel, data: mujoco.MjData, robot: Robot) -> None:
    """An obstacle there at t = 0 must not overlap the robot at its start pose (ScenarioError)."""
    robot.reset(data, scenario.start.base_pose, scenario.start.arm_q)
    present = {model.geom(ob.name).id: i for i, ob in enumerate(scenario.obstacles) if ob.start <= 0.0}
    for k in range(data.ncon):
        g1, g2, depth = int(data.contact.geom1[k]), int(data.contact.geom2[k]), -float(data.contact.dist[k])
        for ob, other in ((g1, g2), (g2, g1)):
            if ob in present and depth > CONTACT_TOLERANCE_M:
                body = model.body(model.geom_bodyid[other]).name
                raise ScenarioError(scenario.source or f"scenario {scenario.name!r}", f"obstacles[{present[ob]}]",
                                    f"overlaps the robot's {body} by {1000 * depth:.0f} mm at the start pose; "
                                    "move it, or the start, or let it appear later (start > 0)")
