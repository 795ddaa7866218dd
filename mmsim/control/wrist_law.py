"""The wrist law: a part of the paper's pipeline (`mmsim.control.coordinated`) and of the baseline
(`mmsim.control.resolved_rate`) that commands the wrist joints j4..j6.

Every tick a controller asks it twice: `target` (before the IK) for the tool's desired world angular
velocity, or None when there is no orientation to follow; and `rates` (after the joint stages, the guard's
last word on j1..j3) for the three wrist rates. The paper leaves the orientation out (its eq. 4 inverts the
wrist centre's position only), so:

- `WristHold` (no [tool] table): j4..j6 hold their start angles, q_dot = WRIST_HOLD_GAIN (q_start - q). It
  is the degenerate case of the orientation law with no task: nothing to follow, only the angles to keep.
- `mmsim.control.orientation.OrientationLaw` (a [tool] table): the tool frame follows the task's
  orientation on SO(3) (docs/orientation.md).

`wrist_law_for(setup)` picks the one the scenario asks for. The wrist centre does not move with j4..j6 (the
Puma's wrist is spherical), so whichever law runs, the workspace, the coordination and the guard see the
same arm.
"""

from __future__ import annotations

import abc

from mmsim.control.api import ControllerSetup, Observation

WRIST_HOLD_GAIN = 5.0  # proportional hold of the wrist joints j4..j6 on their initial angles [1/s]


class WristLaw(abc.ABC):
    """The wrist joints' command (see the module docstring). `telemetry_fields` name what `rates` returns."""

    telemetry_fields: tuple[str, ...] = ()

    @abc.abstractmethod
    def reset(self, observation: Observation) -> None:
        """The start of a run."""

    def target(self, observation: Observation, r_A, s: float, s_dot: float, r_Ad,
               d_Ad) -> tuple[float, float, float] | None:
        """The tool's desired world angular velocity [rad/s] this tick, or None (no orientation task), given
        the measured wrist centre r_A [m], the gripper reference's path parameter s, its rate s_dot, and the
        wrist path's point r_Ad [m] and derivative d_Ad there (3-sequences)."""
        return None

    @abc.abstractmethod
    def rates(self, observation: Observation, ik_q_dot: tuple[float, ...], q_dot: tuple[float, float, float],
              omega_B: float) -> tuple[tuple[float, float, float], tuple[float, ...]]:
        """((q4, q5, q6)_dot [rad/s], telemetry values). ik_q_dot: the IK's answer (three rates, or six when
        `target` gave an angular velocity); q_dot: the final j1..j3 rates after the joint stages;
        omega_B: the base's yaw rate command [rad/s]."""


class WristHold(WristLaw):
    """j4..j6 hold their start angles (no orientation task)."""

    def reset(self, observation: Observation) -> None:
        self.hold = tuple(float(v) for v in observation.arm_q[3:6])

    def rates(self, observation, ik_q_dot, q_dot, omega_B):
        q, hold = observation.arm_q, self.hold
        return (WRIST_HOLD_GAIN * (hold[0] - q[3]), WRIST_HOLD_GAIN * (hold[1] - q[4]),
                WRIST_HOLD_GAIN * (hold[2] - q[5])), ()


def wrist_law_for(setup: ControllerSetup) -> WristLaw:
    """The orientation law when the scenario has a tool task, else the hold."""
    if setup.scenario.tool is None:
        return WristHold()
    from mmsim.control.orientation import OrientationLaw

    return OrientationLaw(setup)
