"""Scenario: everything one run needs, as frozen dataclasses. Loading and validating TOML files is
`mmsim.scenario.loader`; this module holds the types, their defaults and their units.

Units: metres, seconds, radians in these types (scenario files give angles in degrees, keys `*_deg`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from mmsim.paths import Path
from mmsim.paths.tool import ToolPath


@dataclasses.dataclass(frozen=True)
class Rates:
    """Physics step and control period [s]; ctrl_dt is a whole multiple of sim_dt."""

    sim_dt: float = 0.001
    ctrl_dt: float = 0.01
    log_dt: float = 0.02  # recording period [s], independent of the control rate

    @property
    def steps_per_tick(self) -> int:
        return int(round(self.ctrl_dt / self.sim_dt))


@dataclasses.dataclass(frozen=True)
class Gains:
    """The paper's gains by their paper names (Algorithms 3.1, 3.2, Sec. 3.3).

    v_A0, v_B0 [m/s]: desired speeds of the gripper and base references. alpha_A, alpha_B [1/m]: the
    exponential error feedback of eqs. (7), (9). gamma [1/s]: base speed gain. k_B [1/s]: heading gain.
    k_A [1/s]: arm gain. mu_A, mu_B: coordination exponents (mu_A in [1/m]). R_min, R_max [m]: the
    projected band the two reference points are kept in. c_A, c_B: None means the paper's calibration
    c_B = exp(alpha_B v_B0 / gamma) (Sec. 4.1) and its arm analogue c_A = exp(alpha_A v_A0 / k_A).
    coordination_width [m]: sgn(R_max - rho_r) in S_BA is replaced by clip((R_max - rho_r) / w, -1, 1)
    so S_BA does not jump at R_max (0 keeps the printed jump).
    height_band_margin [m]: None keeps the band fixed; a number m makes it depend on the gripper
    reference's height z as the paper's Sec. 3 derives: the workspace [P_min + m, P_max - m] outside the
    singular cylinder (radius d3 + shoulder_margin + m) projected on the floor at z (docs/paper.md).
    """

    v_A0: float = 0.15
    v_B0: float = 0.15
    alpha_A: float = 2.0
    alpha_B: float = 2.0
    gamma: float = 2.0
    k_A: float = 4.0
    k_B: float = 2.0
    mu_A: float = 20.0
    mu_B: float = 2.0
    R_min: float = 0.45
    R_max: float = 0.62
    c_A: float | None = None
    c_B: float | None = None
    coordination_width: float = 0.02
    height_band_margin: float | None = None

    @property
    def c_A_value(self) -> float:
        return self.c_A if self.c_A is not None else math.exp(self.alpha_A * self.v_A0 / self.k_A)

    @property
    def c_B_value(self) -> float:
        return self.c_B if self.c_B is not None else math.exp(self.alpha_B * self.v_B0 / self.gamma)


@dataclasses.dataclass(frozen=True)
class Workspace:
    """The bounds the actual shoulder-wrist distance is checked against [m], inside the arm's shell.

    shoulder_margin: the wrist is kept this far outside the singular cylinder of radius d3 around axis 1.
    """

    P_min: float = 0.42
    P_max: float = 0.84
    shoulder_margin: float = 0.05


@dataclasses.dataclass(frozen=True)
class Start:
    """Initial state: base pose (x [m], y [m], yaw [rad]), the six arm angles [rad], the base reference
    point (x, y) [m] (None: at the base), and the gripper reference's path parameter s_A."""

    base_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    arm_q: tuple[float, ...] | None = None  # None: the model's `home` keyframe
    base_reference: tuple[float, float] | None = None
    s_A: float = 0.0


@dataclasses.dataclass(frozen=True)
class Guard:
    """Parameters of the guarded controller (docs/paper.md, section 6)."""

    kappa: float = 5.0  # barrier rate [1/s]: h_dot >= -kappa h
    margin: float = 0.01  # [m] the filter keeps the wrist this far inside the checked bounds
    R_d: float | None = None  # separation the base reference regulates to [m]; None: (R_min + R_max) / 2
    phi_width: float = 0.1  # w of phi = clip((rho_r - R_d) / w, -phi_max, phi_max) [m]
    phi_max: float = 1.5
    joint_limit_margin: float = 0.1  # [rad] the arm slows within this of a joint limit

    def separation(self, gains: Gains) -> float:
        """The separation R_d [m] the base reference regulates to: R_d, or the band's centre when not set."""
        return self.R_d if self.R_d is not None else 0.5 * (gains.R_min + gains.R_max)


@dataclasses.dataclass(frozen=True)
class Printed:
    """Options of the printed controller (`--controller printed`); the others ignore them."""

    S_BA_jump: bool = False  # S_BA with the printed sign of (R_max - rho_r), unsmoothed


@dataclasses.dataclass(frozen=True)
class BaseHold:
    """A safety behaviour sets the base command to zero in [start, end) [s]."""

    kind: ClassVar[str] = "base_hold"  # the `type` of [[disturbances]], the name in recordings and plots
    holds_robot: ClassVar[bool] = True  # while active, no progress along the path is expected (stalls)
    start: float
    end: float


@dataclasses.dataclass(frozen=True)
class Push:
    """An external force [N] on a body (`base` or `link1`..`link6`), world frame, in [start, end) [s]."""

    kind: ClassVar[str] = "push"
    holds_robot: ClassVar[bool] = True
    start: float
    end: float
    body: str
    force: tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class OdometryNoise:
    """Gaussian noise (std) and a constant bias on the measured base pose in [start, end) [s]."""

    kind: ClassVar[str] = "odometry_noise"
    holds_robot: ClassVar[bool] = False
    start: float
    end: float
    sigma_xy: float = 0.0  # [m]
    sigma_yaw: float = 0.0  # [rad]
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (x [m], y [m], yaw [rad])


@dataclasses.dataclass(frozen=True)
class ActuatorWeakness:
    """A joint (`base` for the three planar joints, or `j1`..`j6`) delivers a fraction of its command."""

    kind: ClassVar[str] = "actuator_weakness"
    holds_robot: ClassVar[bool] = True
    start: float
    end: float
    joint: str
    fraction: float


@dataclasses.dataclass(frozen=True)
class Obstacle:
    """A fixed box in the world: centre and half sizes [m], yaw [rad]. It stops the base by contact.

    It is there in [start, end) [s] (always, by default): a cart that is pushed in front of the robot and
    taken away again. Outside its window it neither collides nor shows.
    """

    kind: ClassVar[str] = "obstacle"
    holds_robot: ClassVar[bool] = True  # while a timed one is there (a cart the robot waits for)
    name: str
    pos: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    start: float = 0.0
    end: float = math.inf

    @property
    def timed(self) -> bool:
        """It appears or goes during the run (else it is part of the scene from start to end)."""
        return self.start > 0.0 or math.isfinite(self.end)

    @property
    def quat_wxyz(self) -> tuple[float, float, float, float]:
        """Its orientation as a unit quaternion (w, x, y, z): `yaw` about the world z axis."""
        return (math.cos(0.5 * self.yaw), 0.0, 0.0, math.sin(0.5 * self.yaw))


Disturbance = BaseHold | Push | OdometryNoise | ActuatorWeakness
DISTURBANCE_TYPES = {cls.kind: cls for cls in (BaseHold, OdometryNoise, Push, ActuatorWeakness)}
# Every name a disturbance window can have, in the order recordings and plots list them.
WINDOW_KINDS = (*DISTURBANCE_TYPES, Obstacle.kind)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """The ranges `mmsim sweep` draws each trial from (uniformly), around the scenario's own values.

    base_offset_xy [m]: the base's start x and y each moved by U(-a, a). base_offset_yaw [rad]: its yaw.
    disturbance_shift [s]: every disturbance and obstacle window moved by U(-a, a) (kept at t >= 0).
    disturbance_duration_scale, disturbance_magnitude_scale: (lo, hi) factors on each window's length and
    on push forces, noise sigmas and biases, and the missing fraction of a weakness.
    parameters: (name, lo, hi) of each controller or task parameter drawn, in the order of
    `mmsim.scenario.parameters.SWEPT` (its units); every parameter not listed keeps the scenario's value.
    Every trial also draws its own seed for the odometry noise.
    """

    base_offset_xy: float = 0.0
    base_offset_yaw: float = 0.0
    disturbance_shift: float = 0.0
    disturbance_duration_scale: tuple[float, float] = (1.0, 1.0)
    disturbance_magnitude_scale: tuple[float, float] = (1.0, 1.0)
    parameters: tuple[tuple[str, float, float], ...] = ()


@dataclasses.dataclass(frozen=True)
class Check:
    """How `mmsim check`, `pytest --mmsim` and `mmsim.testing.assert_holds` judge a run of the scenario (its
    [check] table); their own options, where given, take precedence over these.

    A run holds when the workspace held at every physics step and nothing faulted, and, with complete, the
    path was completed, and, with max_path_error_m, the wrist stayed within that 3-D distance of the path
    from after_s of simulated time on.
    """

    controller: str = "guarded"  # a name or MODULE:CLASS; a file's path is made relative to the scenario's folder
    ik: str = "analytic"
    duration: float | None = None  # [s] how long to run; None: the scenario's duration
    complete: bool = True
    max_path_error_m: float | None = None  # [m] None: no bound on the path error
    after_s: float = 0.0  # [s] the path error is bounded from this simulated time on


# The tool point in the tool frame (frame 6) [m]: the model's `gripper` site, 0.15 m along the tool axis
# (tests/test_tool_task.py checks the model agrees). The default of [tool] offset.
GRIPPER_OFFSET_M = (0.0, 0.0, 0.15)


@dataclasses.dataclass(frozen=True)
class ToolTask:
    """The tool's whole pose along the path (docs/orientation.md): the tool point follows `path.tool` with the
    orientation `path.orientation` and the tool offset `path.offset`; `path` itself, a ToolPath, is the wrist
    centre's path r_w = r_t - R o, which is also the scenario's `path` (what the coordination follows).

    k_O [1/s]: the orientation gain; the error angle decays as exp(-k_O t) where the wrist's rates allow.
    """

    path: ToolPath
    k_O: float = 4.0


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    source: str  # the file it came from ("" when built in code)
    path: Path
    duration: float = 60.0  # [s]; the run stops earlier once the path is completed
    seed: int = 0
    description: str = ""
    start: Start = Start()
    gains: Gains = Gains()
    workspace: Workspace = Workspace()
    rates: Rates = Rates()
    guard: Guard = Guard()
    printed: Printed = Printed()
    disturbances: tuple[Disturbance, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    completion_tolerance: float = 0.03  # [m] the wrist must come this close to the path's end
    on_path_tolerance: float = 0.10  # [m] the wrist counts as on the path this close to it (progress)
    stall_timeout: float = 10.0  # [s] no progress this long, with nothing holding the robot, ends the run
    sweep: Sweep = Sweep()
    check: Check = Check()
    tool: ToolTask | None = None  # the tool's orientation along the path; None: the wrist joints hold

    def windows(self) -> tuple:
        """The disturbances and the timed obstacles: everything that acts in a window of time."""
        return self.disturbances + tuple(ob for ob in self.obstacles if ob.timed)
