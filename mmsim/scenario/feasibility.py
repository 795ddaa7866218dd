"""Checks of a scenario against the robot it runs on: what the schema alone cannot tell.

`check_scenario(scenario, geometry, limits)` raises `ScenarioError` naming the file's key (`path.z`,
`gains.R_max`, `start.arm_deg[2]`, ...) when the scenario asks for something the arm or the base cannot do.
It takes the robot's constants as arguments (`mmsim.model.spec`), so it never compiles a model; the
loader passes the shipped model's, the runner the model it runs.
"""

from __future__ import annotations

import math

import numpy as np

from mmsim.errors import ScenarioError
from mmsim.model import workspace as wsp
from mmsim.model.spec import ARM_JOINTS, ArmGeometry, RobotLimits
from mmsim.paths import Arc, Line, Path, Polyline, Spline
from mmsim.scenario.types import Scenario

REACH_SAMPLES = 501  # path samples at which the height and the coordination band are checked


class _Fail:
    """Raises ScenarioError for a scenario's file (or its name, when it was built in code)."""

    def __init__(self, scenario: Scenario):
        self.source = scenario.source or f"scenario {scenario.name!r}"

    def __call__(self, field: str, message: str):
        raise ScenarioError(self.source, field, message)


def check_scenario(scenario: Scenario, geometry: ArmGeometry, limits: RobotLimits) -> None:
    """Raise ScenarioError for the first thing in `scenario` that the robot cannot do."""
    fail = _Fail(scenario)
    _workspace_inside_shell(scenario, geometry, fail)
    _reach(scenario, geometry, fail)
    _start(scenario, geometry, fail)


def _workspace_inside_shell(sc: Scenario, geom: ArmGeometry, fail: _Fail) -> None:
    shell, ws = wsp.dextrous_shell(geom), sc.workspace
    where = f"outside the arm's shell [{shell.P_min:.3f}, {shell.P_max:.3f}] m"
    if not shell.P_min < ws.P_min:
        fail("workspace.P_min", f"{ws.P_min} m is {where}")
    if not ws.P_max < shell.P_max:
        fail("workspace.P_max", f"{ws.P_max} m is {where}")


def height_keys(path: Path) -> list[tuple[str, float]]:
    """(TOML key under [path], height [m]) of the keys that set the path's height, to name in an error."""
    if isinstance(path, Line):
        return [("start", path.start[2]), ("end", path.end[2])]
    if isinstance(path, Arc):
        return [("z", path.z_start), ("z_end", path.z_end)]
    if isinstance(path, (Spline, Polyline)):
        return [(f"waypoints[{i}]", p[2]) for i, p in enumerate(path.waypoints)]
    return [("z", path.z)]


def _reach(sc: Scenario, geom: ArmGeometry, fail: _Fail) -> None:
    """The arm reaches every path height, and [R_min, R_max] fits the projected bounds there."""
    ws, gains, path = sc.workspace, sc.gains, sc.path
    z_s = geom.shoulder_height_m
    r_sing = wsp.shoulder_singularity_radius(geom, ws.shoulder_margin)
    z = path.sample(REACH_SAMPLES)[:, 2]
    lo, hi = wsp.projected_bounds(ws.P_min, ws.P_max, z - z_s, r_sing)
    if not np.all(np.isfinite(hi)):
        worst = float(z[np.argmax(np.abs(z - z_s))])
        key = min(height_keys(path), key=lambda kz: abs(kz[1] - worst))[0]
        reach = wsp.height_reach(ws.P_max, r_sing)
        fail(f"path.{key}", f"height {worst:.3f} m is out of the arm's reach: with workspace.P_max = {ws.P_max} m "
                            f"the wrist reaches heights ({z_s - reach:.3f}, {z_s + reach:.3f}) m "
                            f"(shoulder at {z_s:.3f} m)")
    i_hi, i_lo = int(np.argmin(hi)), int(np.argmax(lo))
    if gains.R_max > hi[i_hi]:
        fail("gains.R_max", f"{gains.R_max} m exceeds the largest horizontal reach {hi[i_hi]:.3f} m at path "
                            f"height {z[i_hi]:.3f} m (shoulder at {z_s:.3f} m)")
    if gains.R_min < lo[i_lo]:
        fail("gains.R_min", f"{gains.R_min} m is below the smallest horizontal reach {lo[i_lo]:.3f} m at path "
                            f"height {z[i_lo]:.3f} m (shoulder at {z_s:.3f} m)")


def _start(sc: Scenario, geom: ArmGeometry, fail: _Fail) -> None:
    if sc.start.arm_q is None:
        return
    for i, (name, q) in enumerate(zip(ARM_JOINTS, sc.start.arm_q)):
        lo, hi = math.degrees(geom.q_min[i]), math.degrees(geom.q_max[i])
        a = math.degrees(q)
        if not lo - 1e-9 <= a <= hi + 1e-9:
            fail(f"start.arm_deg[{i}]", f"{name} = {a:.1f} deg is outside its limits [{lo:.1f}, {hi:.1f}] deg")
