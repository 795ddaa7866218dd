"""The outcome of one run: numpy arrays a notebook can use directly, and the summary JSON.

Per control tick (`t`): the controller's telemetry by name (`mmsim.controller.TELEMETRY_FIELDS`), the
actual base pose and wrist centre, the actuator commands. Per physics step (`t_step`): the actual
shoulder-wrist distance and its horizontal part, from MuJoCo's sensor and sites. The paper's Figure 4
panels are `telemetry["rho_B"]`, `telemetry["rho_A"]`, `P_step` against [P_min, P_max], and
`projected_distance()` against `projected_bounds()`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile

import numpy as np

from mmsim import kinematics as kin


@dataclasses.dataclass(frozen=True, eq=False)
class Result:
    scenario: str
    controller: str
    ik: str
    seed: int
    sim_dt: float
    ctrl_dt: float
    t: np.ndarray  # (n,) control tick times [s]
    telemetry: dict[str, np.ndarray]  # each (n,)
    base_pose: np.ndarray  # (n, 3) actual x [m], y [m], yaw [rad]
    wrist: np.ndarray  # (n, 3) actual wrist centre, world [m]
    ctrl: np.ndarray  # (n, 9) actuator commands sent, after clipping [m/s, rad/s]
    t_step: np.ndarray  # (m,) physics step times [s]
    P_step: np.ndarray  # (m,) actual shoulder-wrist distance [m]
    horizontal_step: np.ndarray  # (m,) its horizontal part [m]
    P_min: float  # the checked workspace bounds [m]
    P_max: float
    shell_P_min: float  # the arm's shell over joint 3's range [m]
    shell_P_max: float
    shoulder_radius: float  # d3: the horizontal distance of the shoulder singularity [m]
    path_s_end: float
    completed_at: float  # [s], nan if the path was not completed
    clipped: dict[str, int]  # control ticks whose command was clipped to the actuator's range
    singular_ticks: int  # ticks whose Jacobian was refused as (near) singular
    wall_time_s: float
    fault: str | None = None
    fault_time_s: float | None = None
    interrupted: bool = False
    ik_difference: np.ndarray | None = None  # (n, 3) mink minus analytic joint velocities [rad/s]
    shoulder_height: float = 0.0

    # ---------------------------------------------------------------------------------------------
    @property
    def violations(self) -> int:
        """Physics steps whose actual shoulder-wrist distance left [P_min, P_max]."""
        return int(np.count_nonzero((self.P_step < self.P_min) | (self.P_step > self.P_max)))

    @property
    def min_margin(self) -> float:
        """Smallest distance to either bound over the run [m]; negative when violated."""
        if self.P_step.size == 0:
            return math.nan
        return float(min(np.min(self.P_step - self.P_min), np.min(self.P_max - self.P_step)))

    @property
    def completed(self) -> bool:
        return not math.isnan(self.completed_at)

    @property
    def progress_fraction(self) -> float:
        s = self.telemetry["s_A"]
        return float(min(1.0, s[-1] / self.path_s_end)) if s.size else 0.0

    def projected_distance(self) -> np.ndarray:
        """(n,) actual horizontal shoulder-wrist distance per tick [m] (the paper's bottom panel)."""
        return np.hypot(self.wrist[:, 0] - self.base_pose[:, 0], self.wrist[:, 1] - self.base_pose[:, 1])

    def projected_bounds(self, shoulder_margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(R_min(z), R_max(z)) at the actual wrist height per tick [m]; nan where out of reach."""
        lo = np.full(self.t.size, np.nan)
        hi = np.full(self.t.size, np.nan)
        for i, z in enumerate(self.wrist[:, 2]):
            try:
                lo[i], hi[i] = kin.projected_bounds(
                    self.P_min, self.P_max, z - self.shoulder_height, self.shoulder_radius + shoulder_margin
                )
            except ValueError:
                pass
        return lo, hi

    def real_time_factor(self) -> float:
        sim = float(self.t_step[-1]) if self.t_step.size else 0.0
        return sim / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def _figure4(self) -> dict:
        """The paper's Figure 4 bottom panel in numbers: the projected distances against their bounds [m]."""
        tm = self.telemetry
        if not self.t.size:
            return {}
        proj = self.projected_distance()
        lo, hi = self.projected_bounds()
        ok = np.isfinite(lo) & np.isfinite(hi)
        rho_r = tm["rho_r"]
        return {
            "projected_distance_min_m": float(np.min(proj)),
            "projected_distance_max_m": float(np.max(proj)),
            "projected_min_margin_m": float(np.min(np.minimum(proj[ok] - lo[ok], hi[ok] - proj[ok])))
            if ok.any() else math.nan,
            "rho_r_min_m": _min(rho_r),
            "rho_r_max_m": _max(rho_r),
            "R_min_m": float(tm["R_min"][0]),
            "R_max_m": float(tm["R_max"][0]),
        }

    def summary(self) -> dict:
        tm = self.telemetry
        sim_time = float(self.t_step[-1]) if self.t_step.size else 0.0
        out = {
            "scenario": self.scenario,
            "controller": self.controller,
            "ik": self.ik,
            "seed": self.seed,
            "sim_time_s": sim_time,
            "wall_time_s": self.wall_time_s,
            "real_time_factor": self.real_time_factor(),
            "physics_steps": int(self.P_step.size),
            "control_ticks": int(self.t.size),
            "workspace": {
                "violations": self.violations,
                "min_margin_m": self.min_margin,
                "P_min_m": self.P_min,
                "P_max_m": self.P_max,
                "min_distance_m": float(np.min(self.P_step)) if self.P_step.size else math.nan,
                "max_distance_m": float(np.max(self.P_step)) if self.P_step.size else math.nan,
                "min_horizontal_m": float(np.min(self.horizontal_step)) if self.P_step.size else math.nan,
                "shell_P_min_m": self.shell_P_min,
                "shell_P_max_m": self.shell_P_max,
            },
            "tracking": {
                "max_rho_A_m": _max(tm["rho_A"]),
                "max_rho_B_m": _max(tm["rho_B"]),
                "max_rho_r_m": _max(tm["rho_r"]),
                "min_rho_r_m": _min(tm["rho_r"]),
            },
            "figure4": self._figure4(),
            "progress": {
                "fraction": self.progress_fraction,
                "completed": self.completed,
                "completed_at_s": None if not self.completed else self.completed_at,
            },
            "commands": {"clipped_ticks": self.clipped, "singular_ticks": self.singular_ticks},
            "fault": None if self.fault is None else {"message": self.fault, "sim_time_s": self.fault_time_s},
            "interrupted": self.interrupted,
        }
        if self.ik_difference is not None and self.ik_difference.size:
            diff = self.ik_difference[np.all(np.isfinite(self.ik_difference), axis=1)]
            out["ik_difference"] = {
                "max_rad_s": float(np.max(np.abs(diff))) if diff.size else math.nan,
                "rms_rad_s": float(np.sqrt(np.mean(diff**2))) if diff.size else math.nan,
            }
        return out


def _max(a: np.ndarray) -> float:
    return float(np.nanmax(a)) if a.size else math.nan


def _min(a: np.ndarray) -> float:
    return float(np.nanmin(a)) if a.size else math.nan


def write_json_atomic(path: str, payload: dict) -> None:
    """Write JSON to a temporary file beside `path`, then rename it into place."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".json", dir=folder)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(payload, f, indent=2, allow_nan=True)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
