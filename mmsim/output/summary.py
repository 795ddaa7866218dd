"""The summary JSON of a run (README lists every key): strict JSON, `null` where a value does not exist
(a telemetry field the controller does not write, a margin of a run without a physics step).

`summary(result)` reads a `mmsim.output.result.Result` (which calls it from `Result.summary()`); this module
does not import that one, so the two do not import each other."""

from __future__ import annotations

import math

import numpy as np


def _num(x) -> float | None:
    """A finite float, else None (JSON null)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _extreme(result, name: str, fn) -> float | None:
    a = result.telemetry.get(name)
    if a is None or not a.size or not np.any(np.isfinite(a)):
        return None
    return _num(fn(a[np.isfinite(a)]))


def _figure4(r) -> dict:
    """The paper's Figure 4 bottom panel in numbers: the projected distances against their bounds [m]."""
    if not r.t.size:
        return {}
    proj = r.projected_distance()
    lo, hi = r.projected_bounds()
    ok = np.isfinite(lo) & np.isfinite(hi)
    R = {name: _extreme(r, name, np.min) for name in ("R_min", "R_max")}
    return {
        "projected_distance_min_m": _num(np.min(proj)),
        "projected_distance_max_m": _num(np.max(proj)),
        "projected_min_margin_m": _num(np.min(np.minimum(proj[ok] - lo[ok], hi[ok] - proj[ok]))) if ok.any() else None,
        "rho_r_min_m": _extreme(r, "rho_r", np.min),
        "rho_r_max_m": _extreme(r, "rho_r", np.max),
        "R_min_m": R["R_min"],
        "R_max_m": R["R_max"],
    }


def _tool_tracking(r) -> dict:
    """The tool's errors, measured from the simulated tool frame: orientation [deg], tool point path [m]."""
    a, e = r.orientation_error_deg.astype(np.float64), r.tool_path_error.astype(np.float64)
    rms = lambda x: _num(np.sqrt(np.mean(x * x))) if x.size else None  # noqa: E731
    return {"max_orientation_error_deg": _num(np.max(a)) if a.size else None, "rms_orientation_error_deg": rms(a),
            "max_tool_path_error_m": _num(np.max(e)) if e.size else None, "rms_tool_path_error_m": rms(e)}


def summary(r) -> dict:
    """The summary of the Result r."""
    err = r.path_error.astype(np.float64)
    out = {
        "scenario": r.scenario,
        "controller": r.controller,
        "ik": r.ik,
        "seed": r.seed,
        "sim_time_s": r.sim_time_s,
        "wall_time_s": r.wall_time_s,
        "real_time_factor": _num(r.real_time_factor()),
        "physics_steps": int(r.P_step.size),
        "control_ticks": int(r.t.size),
        "verdict": r.verdict.as_dict(),
        "workspace": {
            "violations": r.violations,
            "first_violation_s": _num(r.first_violation_s),
            "min_margin_m": _num(r.min_margin),
            "P_min_m": r.P_min,
            "P_max_m": r.P_max,
            "min_distance_m": _num(r.min_distance),
            "max_distance_m": _num(r.max_distance),
            "min_horizontal_m": _num(r.min_horizontal),
            "shell_P_min_m": r.shell_P_min,
            "shell_P_max_m": r.shell_P_max,
        },
        "tracking": {
            "max_path_error_m": _num(np.max(err)) if err.size else None,
            "rms_path_error_m": _num(np.sqrt(np.mean(err * err))) if err.size else None,
            "max_rho_A_m": _extreme(r, "rho_A", np.max),
            "max_rho_B_m": _extreme(r, "rho_B", np.max),
            "max_rho_r_m": _extreme(r, "rho_r", np.max),
            "min_rho_r_m": _extreme(r, "rho_r", np.min),
        },
        "figure4": _figure4(r),
        "progress": {
            "fraction": r.progress_fraction,
            "completed": r.completed,
            "completed_at_s": _num(r.completed_at),
        },
        "commands": {"clipped_ticks": r.clipped, "singular_ticks": r.singular_ticks},
        "fault": None if r.fault is None else {"message": r.fault, "sim_time_s": r.fault_time_s},
        "controller_error": r.controller_failure,
        "interrupted": r.interrupted,
    }
    if r.orientation_error_deg is not None:  # a tool task (docs/orientation.md): absent without one
        out["tracking"].update(_tool_tracking(r))
        wrist = r.telemetry.get("wrist_singular")
        out["commands"]["wrist_singular_ticks"] = int(np.count_nonzero(wrist)) if wrist is not None else None
    diff = r.ik_difference
    if diff is not None:
        diff = diff[np.all(np.isfinite(diff), axis=1)].astype(np.float64)
        out["ik_difference"] = {
            "max_rad_s": _num(np.max(np.abs(diff))) if diff.size else None,
            "rms_rad_s": _num(np.sqrt(np.mean(diff**2))) if diff.size else None,
        }
    return out
