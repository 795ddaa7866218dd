"""The outcome of one run: numpy arrays a notebook can use directly, the verdict, and the summary.

Per control tick (`t`): the controller's telemetry by name (the fields it declares), the actual base pose
and wrist centre, the actuator commands, the wrist's distance to the desired path. Per physics step
(`t_step`): the actual shoulder-wrist distance and its horizontal part, from MuJoCo's sensor. The paper's
Figure 4 panels are `telemetry["rho_B"]`, `telemetry["rho_A"]`, `P_step` against [P_min, P_max], and
`projected_distance()` against `projected_bounds()`.

Telemetry, commands, path errors and the per-step distances are stored as float32 (7 significant
digits: a long run's records stay small); the counts and extremes of the summary (`violations`,
`min_margin`, ...) were computed exactly, in float64, while the run went.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mmsim.model import workspace as wsp
from mmsim.output.verdict import Verdict


@dataclasses.dataclass(frozen=True, eq=False)
class Result:
    scenario: str
    controller: str
    ik: str
    seed: int
    sim_dt: float
    ctrl_dt: float
    t: np.ndarray  # (n,) control tick times [s]
    telemetry: dict[str, np.ndarray]  # each (n,), by the controller's telemetry fields
    base_pose: np.ndarray  # (n, 3) actual x [m], y [m], yaw [rad]
    wrist: np.ndarray  # (n, 3) actual wrist centre, world [m]
    ctrl: np.ndarray  # (n, 9) actuator commands sent, after disturbances and clipping [m/s, rad/s]
    path_error: np.ndarray  # (n,) 3-D distance from the actual wrist to the nearest point of the path [m]
    P_step: np.ndarray  # (m,) actual shoulder-wrist distance at every physics step [m]
    horizontal_step: np.ndarray  # (m,) its horizontal part [m]
    P_min: float  # the checked workspace bounds [m]
    P_max: float
    shell_P_min: float  # the arm's shell over joint 3's range [m]
    shell_P_max: float
    shoulder_radius: float  # d3: the horizontal distance of the shoulder singularity [m]
    shoulder_height: float  # the shoulder above the floor [m]
    violations: int  # physics steps whose distance left [P_min, P_max]
    min_margin: float  # smallest distance to either bound [m], negative when violated
    min_distance: float  # [m] over every physics step
    max_distance: float
    min_horizontal: float
    first_violation_s: float | None  # [s] the first physics step outside [P_min, P_max]
    path_s_end: float
    progress_fraction: float  # share of the path the actual wrist has passed along
    completed_at: float  # [s], nan if the path was not completed
    clipped: dict[str, int]  # control ticks whose command was clipped to the actuator's range
    wall_time_s: float
    verdict: Verdict
    fault: str | None = None
    fault_time_s: float | None = None
    interrupted: bool = False
    # How the controller failed (verdict controller_error): at_s, method, exception, its own traceback lines.
    controller_failure: dict | None = None
    output_failures: tuple[str, ...] = ()  # recordings that could not be written, one sentence each
    # With a tool task (docs/orientation.md), per control tick, from the simulated tool; None without one.
    tool_rotation: np.ndarray | None = None  # (n, 3, 3) the actual tool frame (the gripper site's axes), world
    tool_s: np.ndarray | None = None  # (n,) s*: the path parameter of the wrist path's point nearest the wrist
    orientation_error_deg: np.ndarray | None = None  # (n,) the angle of R(s*)^T R_actual [deg]
    tool_path_error: np.ndarray | None = None  # (n,) the actual tool point's distance to the tool path [m]

    # ---------------------------------------------------------------------------------------------
    @property
    def t_step(self) -> np.ndarray:
        """(m,) physics step times [s]."""
        return np.arange(self.P_step.size) * self.sim_dt

    @property
    def completed(self) -> bool:
        return not math.isnan(self.completed_at)

    @property
    def sim_time_s(self) -> float:
        return (self.P_step.size - 1) * self.sim_dt if self.P_step.size else 0.0

    @property
    def singular_ticks(self) -> int:
        """Ticks whose Jacobian the controller's IK found (near) singular (0 if it does not say)."""
        s = self.telemetry.get("singular")
        return int(np.count_nonzero(s)) if s is not None else 0

    @property
    def ik_difference(self) -> np.ndarray | None:
        """(n, 3) mink minus analytic joint rates j1..j3 [rad/s] (`--ik both`), (n, 6) for j1..j6 with a tool
        task, else None."""
        names = tuple(f"ik_diff_qd{i}" for i in range(1, 7 if "ik_diff_qd6" in self.telemetry else 4))
        if not all(n in self.telemetry for n in names):
            return None
        return np.column_stack([self.telemetry[n] for n in names])

    def projected_distance(self) -> np.ndarray:
        """(n,) actual horizontal shoulder-wrist distance per tick [m] (the paper's bottom panel)."""
        return np.hypot(self.wrist[:, 0] - self.base_pose[:, 0], self.wrist[:, 1] - self.base_pose[:, 1])

    def projected_bounds(self, shoulder_margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(R_min(z), R_max(z)) at the actual wrist height per tick [m]; nan where out of reach."""
        return wsp.projected_bounds(self.P_min, self.P_max, self.wrist[:, 2] - self.shoulder_height,
                                    self.shoulder_radius + shoulder_margin)

    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def summary(self) -> dict:
        """What `--summary` writes: strict JSON (null where a value does not exist)."""
        from mmsim.output.summary import summary

        return summary(self)
