"""The control tick's contract: what a controller is given, what it sees each tick and what it returns.

A controller is built once from a `ControllerSetup` (the scenario, the robot's constants, the IK strategy),
then called every control period with an `Observation` (a value: what a real robot measures, never a view
of the simulator) and returns a `Tick`: a `Command` and one telemetry value per name it declares in
`telemetry_fields`. The runner owns time, physics and records; a controller only computes.

    class MyController(Controller):
        telemetry_fields = ("rho_A",)

        def reset(self, observation): ...
        def step(self, observation): return Tick(Command(v_B, omega_B, q_dot), (rho_A,))

and `mmsim run SCENARIO --controller my_module:MyController` (docs/controllers.md).
"""

from __future__ import annotations

import abc
import dataclasses
from typing import NamedTuple

from mmsim.model.spec import ArmGeometry, RobotLimits
from mmsim.scenario.types import Scenario


class Observation(NamedTuple):
    """What the robot measures at a control tick (immutable; floats in SI units)."""

    t: float  # simulated time [s]
    base_pose: tuple[float, float, float]  # base pose estimate (x [m], y [m], theta [rad]), world frame: odometry
    arm_q: tuple[float, float, float, float, float, float]  # arm joint angles j1..j6 [rad], standard DH


class Command(NamedTuple):
    """What a controller asks of the robot for the coming control period."""

    v_B: float  # base longitudinal speed [m/s] along its heading (the unicycle of paper eq. 3)
    omega_B: float  # base yaw rate [rad/s]
    q_dot: tuple[float, float, float, float, float, float]  # arm joint rates j1..j6 [rad/s]


class Tick(NamedTuple):
    """A controller's answer to one observation."""

    command: Command
    telemetry: tuple[float, ...]  # one value per name of the controller's telemetry_fields, in order


class IKSolution(NamedTuple):
    """One tick's answer of an IK strategy."""

    q_dot: tuple[float, ...]  # j1..j3 [rad/s] (six, j1..j6, from solve_pose)
    singular: bool  # the Jacobian was (near) singular this tick
    telemetry: tuple[float, ...] = ()  # one value per name of the strategy's telemetry_fields


class IKStrategy(abc.ABC):
    """Base of the IK strategies. `name` is what `--ik` calls it and what the summary reports."""

    name: str = ""
    telemetry_fields: tuple[str, ...] = ()
    pose_telemetry_fields: tuple[str, ...] = ()  # what solve_pose's telemetry holds (a tool task's runs)

    @abc.abstractmethod
    def solve(self, observation: Observation, r_A_dot: tuple[float, float, float], v_B: float,
              omega_B: float) -> IKSolution:
        """j1..j3 rates that give the wrist centre the world velocity r_A_dot [m/s] while the base moves at
        (v_B [m/s], omega_B [rad/s]), at the measured state of `observation`."""

    def solve_pose(self, observation: Observation, r_A_dot: tuple[float, float, float],
                   omega_T: tuple[float, float, float], v_B: float, omega_B: float) -> IKSolution:
        """j1..j6 rates (IKSolution.q_dot has six) that give the wrist centre the world velocity r_A_dot [m/s]
        and the tool the world angular velocity omega_T [rad/s] while the base moves at (v_B, omega_B)."""
        from mmsim.errors import UsageError

        raise UsageError(f"the IK strategy {self.name or type(self).__name__!r} does not solve the tool's "
                         "orientation")


@dataclasses.dataclass(frozen=True)
class ControllerSetup:
    """Everything a controller is built from (the runner makes one per run)."""

    scenario: Scenario  # the task: path, start, gains, workspace, guard settings, rates
    geometry: ArmGeometry  # the arm's DH constants and joint limits (read from the model)
    limits: RobotLimits  # what the base and the joints can do
    ik: IKStrategy  # the arm's inverse kinematics: eq. (4), q_dot = J^-1 (r_A_dot - F)

    @property
    def ctrl_dt(self) -> float:
        """The control period [s]: the time between two calls of `Controller.step`."""
        return self.scenario.rates.ctrl_dt


class Controller(abc.ABC):
    """Base of every controller: built from a setup, reset at the start of a run, stepped every tick.

    `telemetry_fields` names what `step` returns in `Tick.telemetry`; the runner records them per tick
    (`Result.telemetry[name]`), the recorder plots them. The names the paper's Figure 4 uses (`rho_A`,
    `rho_B`, `rho_r`, `R_min`, `R_max`, `s_A`, ...) are recognised where present and left out where not.
    """

    telemetry_fields: tuple[str, ...] = ()  # a class attribute, or set in __init__ (it may depend on the setup)

    def __init__(self, setup: ControllerSetup):
        self.setup = setup

    @abc.abstractmethod
    def reset(self, observation: Observation) -> None:
        """Start a run from this observation: every piece of state a previous run left is replaced."""

    @abc.abstractmethod
    def step(self, observation: Observation) -> Tick:
        """One control tick: the command for the coming period and this tick's telemetry."""
