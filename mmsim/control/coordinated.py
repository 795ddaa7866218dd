"""The paper's architecture as one pipeline of interchangeable parts (Egerstedt & Hu 2000, Secs. 3 and 5).

Every control tick, from the observation alone (base pose estimate, arm joint angles):

1. measure: the wrist centre r_A from the joint angles (forward kinematics) and the base pose;
2. references: the gripper reference r_Ad = path(s_A) and the base reference r_Bd, planned online toward
   it (Sec. 5.1, eq. 13), and the coordination quantities of Sec. 3.3 (`Coordination`);
3. `ReferenceLaw`: the virtual vehicles' rates, s_A_dot (eq. 9), bounded by a `ReferenceGovernor` if
   given, then s_B_dot (eq. 7);
4. `BaseLaw`: (v_B, omega_B) toward the base reference (Algorithm 3.1, eq. 8), limited to the base's speed
   and acceleration;
5. the arm law r_A_dot = k_A (r_Ad - r_A) (eq. 9), the `TaskStage`s on it, the IK strategy (eq. 4), the
   `JointStage`s on its joint rates; the `WristLaw` for j4..j6 (`mmsim.control.wrist_law`): the joints hold
   their initial angles, or with a tool task the tool frame follows its orientation (docs/orientation.md);
6. the command, the telemetry, and the virtual vehicles advanced by one period (forward Euler).

`PaperController`, `PrintedController` (`mmsim.control.paper`) and `GuardedController`
(`mmsim.control.guarded`) are this pipeline with different parts; a researcher can compose others.
"""

from __future__ import annotations

import abc
import math
from typing import NamedTuple

import numpy as np

from mmsim.control import coordination as coord
from mmsim.control.api import Command, Controller, ControllerSetup, Observation, Tick
from mmsim.control.wrist_law import WRIST_HOLD_GAIN, WristLaw, wrist_law_for  # noqa: F401 (the hold's gain)
from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
_MIN_SEPARATION_M = 1e-9  # below this the direction between the reference points is undefined (held)


class Errata(NamedTuple):
    """Which of the printed formulas' errors to keep (docs/paper.md, section 3); all False: the corrected
    algorithm (`paper`), all True: the algorithm exactly as printed (`printed`)."""

    heading_law: bool = False  # C1: omega_B = k_B dtheta_B + theta_Bd (an angle added to a rate)
    theta_Ar: bool = False  # C2: theta_Ar = atan2(p_A', q_A') (x and y swapped)
    S_AB_sign: bool = False  # C3: S_AB = 1 + sgn{cos(Delta_r - theta_Ar)} e^{mu_A (R_min - rho_r)}
    calibration: bool = False  # C7: no arm calibration (c_A = 1; the paper gives c_B only)
    band_formula: bool = False  # C5: the height-dependent band as printed, [dz^2 - P_min^2, P_max^2 - dz^2]
    S_BA_jump: bool = False  # S_BA's sgn(R_max - rho_r) unsmoothed, whatever gains.coordination_width


# What `printed` keeps; S_BA_jump is the scenario's `printed.S_BA_jump` (mmsim.control.paper).
PRINTED = Errata(heading_law=True, theta_Ar=True, S_AB_sign=True, calibration=True, band_formula=True)


class Coordination(NamedTuple):
    """One tick's measured state, references and Sec. 3.3 quantities (world frame; m, rad)."""

    x_B: float  # base pose estimate
    y_B: float
    theta_B: float
    x_A: float  # wrist centre from the joint angles
    y_A: float
    z_A: float
    x_Ad: float  # gripper reference r_Ad(s_A) and its path derivative (p_A', q_A', h_A')
    y_Ad: float
    z_Ad: float
    dp_A: float
    dq_A: float
    dh_A: float
    x_Bd: float  # base reference, and its path derivative (p_B', q_B') by eq. (13)
    y_Bd: float
    dp_B: float
    dq_B: float
    speed_A: float  # sqrt(p_A'^2 + q_A'^2)
    rho_A: float  # horizontal gripper tracking error |r_Ad - r_A|
    rho_B: float  # base tracking error |r_Bd - r_B|
    rho_r: float  # projected separation of the reference points
    cos_base: float  # cos(Delta_r - theta_Br)
    cos_arm: float  # cos(Delta_r - theta_Ar)
    S_BA: float  # coordination terms (Sec. 3.3)
    S_AB: float
    R_min: float  # the band [R_min, R_max] this tick: fixed, or at the gripper reference's height (Sec. 3)
    R_max: float


class ReferenceLaw(abc.ABC):
    """The virtual vehicles' dynamics: how fast the two reference points move along their paths."""

    @abc.abstractmethod
    def gripper_rate(self, c: Coordination) -> float:
        """s_A_dot [path units/s] of the gripper reference this tick."""

    @abc.abstractmethod
    def base_rate(self, c: Coordination, s_A_dot: float) -> float:
        """s_B_dot [1/s] of the base reference (|r_B'| = v_B0, eq. 13), given the gripper reference's final
        rate s_A_dot (after any governor)."""

    def base_rate_at_end(self, c: Coordination) -> float:
        """s_B_dot [1/s] once the gripper reference stands at the path's end. The paper's virtual vehicles both
        stop there (0, the default); a law may keep bringing the base reference to its separation."""
        return 0.0


class BaseLaw(abc.ABC):
    """The base's law: its unicycle command toward the base reference."""

    def reset(self, theta_B: float) -> None:
        """Start of a run with the base at heading theta_B [rad]."""

    @abc.abstractmethod
    def command(self, c: Coordination, x_Bd_dot: float, y_Bd_dot: float) -> tuple[float, float, float, float]:
        """(v_B [m/s], omega_B [rad/s], theta_Bd [rad], dtheta_B [rad]); the base reference moves at
        (x_Bd_dot, y_Bd_dot) [m/s]."""


class ReferenceGovernor(abc.ABC):
    """A bound on the gripper reference's rate, applied after the reference law."""

    telemetry_fields: tuple[str, ...] = ()

    def reset(self) -> None:
        """The start of a run: forget anything a previous run left."""

    @abc.abstractmethod
    def limit(self, c: Coordination, s_A_dot: float) -> tuple[float, tuple[float, ...]]:
        """(the bounded s_A_dot, telemetry values)."""


class TaskStage(abc.ABC):
    """Acts on the desired world velocity of the wrist centre before the IK."""

    telemetry_fields: tuple[str, ...] = ()

    def reset(self) -> None:
        """The start of a run: forget anything a previous run left."""

    @abc.abstractmethod
    def apply(self, c: Coordination, r_A_dot: tuple[float, float, float], v_B: float,
              omega_B: float) -> tuple[tuple[float, float, float], tuple[float, ...]]:
        """(the new r_A_dot [m/s], telemetry values)."""


class JointStage(abc.ABC):
    """Acts on the arm's joint rates j1..j3 after the IK: the last word before the command."""

    telemetry_fields: tuple[str, ...] = ()

    def reset(self) -> None:
        """The start of a run: forget anything a previous run left (a stage that measures over time)."""

    @abc.abstractmethod
    def apply(self, c: Coordination, observation: Observation, q_dot: tuple[float, float, float],
              v_B: float, omega_B: float) -> tuple[tuple[float, float, float], tuple[float, ...]]:
        """(the new q_dot [rad/s], telemetry values)."""


# The telemetry every coordinated controller writes (Result.telemetry, the recording's panels).
CORE_FIELDS = (
    "s_A", "s_B", "s_A_dot", "s_B_dot",
    "x_Ad", "y_Ad", "z_Ad", "x_Bd", "y_Bd",
    "x_A", "y_A", "z_A",
    "rho_A", "rho_B", "rho_r", "R_min", "R_max",
    "S_BA", "S_AB", "rho_r_dot_base", "rho_r_dot_arm",
    "theta_Bd", "dtheta_B", "v_B", "omega_B",
    "qd1", "qd2", "qd3", "qd4", "qd5", "qd6",
    "det_J", "singular", "base_limited",
)


class CoordinatedController(Controller):
    """The pipeline of the module docstring, with its parts given at construction."""

    def __init__(self, setup: ControllerSetup, *, reference_law: ReferenceLaw, base_law: BaseLaw,
                 governor: ReferenceGovernor | None = None, task_stages: tuple[TaskStage, ...] = (),
                 joint_stages: tuple[JointStage, ...] = (), errata: Errata = Errata(),
                 wrist_law: WristLaw | None = None):
        super().__init__(setup)
        self.reference_law, self.base_law, self.governor = reference_law, base_law, governor
        self.errata = errata
        self.task_stages, self.joint_stages = tuple(task_stages), tuple(joint_stages)
        sc = setup.scenario
        self.path, self.gains, self.dt, self.geometry = sc.path, sc.gains, setup.ctrl_dt, setup.geometry
        self.ik, self.limits = setup.ik, setup.limits
        # The wrist's part (default: the scenario's tool task, else the hold) and, with a task, the IK's
        # telemetry of the whole pose.
        self.wrist_law = wrist_law if wrist_law is not None else wrist_law_for(setup)
        ik_fields = setup.ik.telemetry_fields if sc.tool is None else setup.ik.pose_telemetry_fields
        parts = ((governor,) if governor is not None else ()) + self.task_stages + self.joint_stages
        self.telemetry_fields = (CORE_FIELDS + sum((p.telemetry_fields for p in parts), ())
                                 + self.wrist_law.telemetry_fields + ik_fields)
        self._pe = np.zeros((3, 3))  # rows: r_Ad, r_Ad', r_Ad''
        # The band: None, fixed [R_min, R_max]; else (the shell it projects, the cylinder, the shoulder height).
        m, ws = sc.gains.height_band_margin, sc.workspace
        self._band = None if m is None else (
            ws.P_min + m, ws.P_max - m, wsp.shoulder_singularity_radius(self.geometry, ws.shoulder_margin + m),
            self.geometry.shoulder_height_m)

    def reset(self, observation: Observation) -> None:
        """The gripper reference at the scenario's s_A, the base reference at its start (default: the base)."""
        start = self.setup.scenario.start
        x_B, y_B, theta_B = observation.base_pose
        self.s_A, self.s_B = start.s_A, 0.0
        ref = start.base_reference if start.base_reference is not None else (x_B, y_B)
        self.x_Bd, self.y_Bd = float(ref[0]), float(ref[1])
        self.theta_AB = float(theta_B)  # heading of the base path, eq. (13)
        self.v_B = self.omega_B = 0.0  # the previous tick's command, for the acceleration limits
        self.wrist_law.reset(observation)
        self.base_law.reset(float(theta_B))
        for part in ((self.governor,) if self.governor is not None else ()) + self.task_stages + self.joint_stages:
            part.reset()

    @property
    def at_path_end(self) -> bool:
        """The gripper reference has reached the end of its path (both virtual vehicles then stop)."""
        return self.s_A >= self.path.s_end

    # ------------------------------------------------------------------------------------------
    def coordinate(self, observation: Observation) -> Coordination:
        """Steps 1-2: the measured wrist, the references and Sec. 3.3's quantities (updates theta_AB)."""
        g = self.gains
        x_B, y_B, theta_B = observation.base_pose
        q = observation.arm_q
        x_A, y_A, z_A = kin.wrist_world_xyz(self.geometry, x_B, y_B, theta_B, q[0], q[1], q[2])
        pe = self._pe
        self.path.eval_into(self.s_A, pe)
        (x_Ad, y_Ad, z_Ad), (dp_A, dq_A, dh_A), _ = pe.tolist()  # as Python floats
        dx_r, dy_r = self.x_Bd - x_Ad, self.y_Bd - y_Ad
        rho_r = math.hypot(dx_r, dy_r)
        if rho_r > _MIN_SEPARATION_M:
            self.theta_AB = math.atan2(-dy_r, -dx_r)  # the base path heads at the gripper reference
        Delta_r = math.atan2(dy_r, dx_r) if rho_r > _MIN_SEPARATION_M else self.theta_AB + math.pi
        theta_Br = self.theta_AB
        dp_B, dq_B = g.v_B0 * math.cos(theta_Br), g.v_B0 * math.sin(theta_Br)  # eq. (13)
        # The gripper path's heading: atan2(q_A', p_A') (corrected; printed with p' and q' swapped).
        theta_Ar = math.atan2(dp_A, dq_A) if self.errata.theta_Ar else math.atan2(dq_A, dp_A)
        cos_base, cos_arm = math.cos(Delta_r - theta_Br), math.cos(Delta_r - theta_Ar)
        if self._band is None:
            R_min, R_max = g.R_min, g.R_max
        else:  # Sec. 3: R_min(z), R_max(z) at the gripper reference's height
            P_lo, P_hi, r_cyl, z_S = self._band
            R_min, R_max = coord.height_band(z_Ad - z_S, P_lo, P_hi, r_cyl, printed=self.errata.band_formula)
        width = 0.0 if self.errata.S_BA_jump else g.coordination_width
        return Coordination(
            x_B, y_B, theta_B, x_A, y_A, z_A, x_Ad, y_Ad, z_Ad, dp_A, dq_A, dh_A, self.x_Bd, self.y_Bd, dp_B, dq_B,
            math.hypot(dp_A, dq_A), math.hypot(x_Ad - x_A, y_Ad - y_A), math.hypot(self.x_Bd - x_B, self.y_Bd - y_B),
            rho_r, cos_base, cos_arm,
            coord.S_BA(cos_base, rho_r, R_max, g.mu_B, width),
            coord.S_AB(cos_arm, rho_r, R_min, g.mu_A, printed_sign=self.errata.S_AB_sign), R_min, R_max)

    def step(self, observation: Observation) -> Tick:
        g, dt = self.gains, self.dt
        c = self.coordinate(observation)
        extra: tuple[float, ...] = ()

        # 3. Virtual vehicles.
        s_A_dot = self.reference_law.gripper_rate(c)
        if self.governor is not None:
            s_A_dot, tm = self.governor.limit(c, s_A_dot)
            extra += tm
        s_B_dot = self.reference_law.base_rate(c, s_A_dot)
        if self.at_path_end:
            s_A_dot, s_B_dot = 0.0, self.reference_law.base_rate_at_end(c)
        x_Bd_dot, y_Bd_dot = c.dp_B * s_B_dot, c.dq_B * s_B_dot

        # 4. Base law, then the base's speed and acceleration limits.
        v_B, omega_B, theta_Bd, dtheta_B = self.base_law.command(c, x_Bd_dot, y_Bd_dot)
        v_B, omega_B, limited = self._limit_base(v_B, omega_B)

        # 5. Arm law (eq. 9), task stages, IK (eq. 4; with a tool task the whole pose), joint stages, wrist law.
        r_dot = (g.k_A * (c.x_Ad - c.x_A), g.k_A * (c.y_Ad - c.y_A), g.k_A * (c.z_Ad - c.z_A))
        for stage in self.task_stages:
            r_dot, tm = stage.apply(c, r_dot, v_B, omega_B)
            extra += tm
        omega_T = self.wrist_law.target(observation, (c.x_A, c.y_A, c.z_A), self.s_A, s_A_dot,
                                        (c.x_Ad, c.y_Ad, c.z_Ad), (c.dp_A, c.dq_A, c.dh_A))
        sol = (self.ik.solve(observation, r_dot, v_B, omega_B) if omega_T is None
               else self.ik.solve_pose(observation, r_dot, omega_T, v_B, omega_B))
        q_dot = sol.q_dot[:3]
        for stage in self.joint_stages:
            q_dot, tm = stage.apply(c, observation, q_dot, v_B, omega_B)
            extra += tm
        q = observation.arm_q
        q_wrist, tm = self.wrist_law.rates(observation, sol.q_dot, q_dot, omega_B)
        extra += tm
        q_dot6 = (q_dot[0], q_dot[1], q_dot[2], *q_wrist)

        # 6. Telemetry, then advance the virtual vehicles over one control period.
        rB, rA = coord.rho_r_rate_terms(g.v_B0, c.cos_base, s_B_dot, c.speed_A, c.cos_arm, s_A_dot)
        telemetry = (
            self.s_A, self.s_B, s_A_dot, s_B_dot,
            c.x_Ad, c.y_Ad, c.z_Ad, c.x_Bd, c.y_Bd,
            c.x_A, c.y_A, c.z_A,
            c.rho_A, c.rho_B, c.rho_r, c.R_min, c.R_max,
            c.S_BA, c.S_AB, rB, rA,
            theta_Bd, dtheta_B, v_B, omega_B,
            *q_dot6,
            kin.jacobian_determinant(self.geometry, q), float(sol.singular), limited,
        ) + extra + sol.telemetry
        s_A, s_end = self.s_A + s_A_dot * dt, self.path.s_end
        s_A = s_A if s_A > 0.0 else 0.0
        self.s_A = s_A if s_A < s_end else s_end  # min(s_end, max(0, s_A)), the same float
        self.s_B += s_B_dot * dt
        self.x_Bd += x_Bd_dot * dt
        self.y_Bd += y_Bd_dot * dt
        self.v_B, self.omega_B = v_B, omega_B
        return Tick(Command(v_B, omega_B, q_dot6), telemetry)

    def _limit_base(self, v: float, omega: float) -> tuple[float, float, float]:
        return limit_base(self.limits, self.dt, self.v_B, self.omega_B, v, omega)


def limit_base(limits, dt: float, v_prev: float, omega_prev: float, v: float, omega: float
               ) -> tuple[float, float, float]:
    """(v_B, omega_B) clipped to the base's speed limits and ramped from the previous command at its
    acceleration limits over dt [s]; the third value is 1.0 when anything was changed."""
    v_c = _clip(v, -limits.v_max, limits.v_max)
    w_c = _clip(omega, -limits.omega_max, limits.omega_max)
    dv, dw = limits.accel_max * dt, limits.alpha_max * dt
    v_c = _clip(v_c, v_prev - dv, v_prev + dv)
    w_c = _clip(w_c, omega_prev - dw, omega_prev + dw)
    return v_c, w_c, float(v_c != v or w_c != omega)


def _clip(x: float, lo: float, hi: float) -> float:
    """max(lo, min(hi, x)), the same float in every case (NaN included), without two builtin calls."""
    m = x if x < hi else hi
    return m if m > lo else lo
