"""Checks of a scenario against the robot it runs on: what the schema alone cannot tell.

`check_scenario(scenario, geometry, limits)` raises `ScenarioError` naming the file's key (`path.z`,
`gains.R_max`, `start.arm_deg[2]`, ...) when the scenario asks for something the arm or the base cannot do,
or for a setting the guard's derivation excludes. It takes the robot's constants as arguments
(`mmsim.model.spec`), so it never compiles a model; the loader passes the shipped model's, the runner the
model it runs. What it checks, in order:

- coordinates within MAX_COORDINATE_M of the origin (MuJoCo refuses 1e10 m; the records keep positions to
  about a millimetre at 10 km);
- the workspace inside the arm's shell; every path height reachable; [R_min, R_max] inside the projected
  bounds there;
- speeds the base can carry (v_A0, v_B0 at most its speed limit) and calibrations that do not overflow;
- the guard: kappa ctrl_dt < 1; a margin at least `minimum_guard_margin` (sampling and servo lag) and
  less than half the workspace's width; every path height, and the separation R_d, within its shell;
- the start: joint angles within their limits, the wrist inside the workspace and outside the shoulder's
  singular cylinder, and on an arm branch (the signs of rho and of the elbow, which no path inside the
  workspace can change) from which every path height can be reached within the joint limits.
"""

from __future__ import annotations

import math

import numpy as np

from mmsim.errors import ScenarioError
from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.model.spec import ARM_JOINTS, ArmGeometry, RobotLimits
from mmsim.paths import Arc, Line, Path, Polyline, Spline
from mmsim.paths.tool import ToolPath
from mmsim.scenario.tool_feasibility import check_tool
from mmsim.scenario.types import Scenario

REACH_SAMPLES = 501  # path samples at which the height and the coordination band are checked
MAX_COORDINATE_M = 1e4  # [m] every position of a scenario lies within this of the world origin
MAX_EXPONENT = 700.0  # e^x overflows a double beyond about 709
JOINT_STOP_RAD = 0.02  # the guard stops each joint this far short of its limit (mmsim.control.safety_filter)
BRANCH_R_SAMPLES = 25  # horizontal distances in [R_min, R_max] tried per path height for a branch


class _Fail:
    """Raises ScenarioError for a scenario's file (or its name, when it was built in code)."""

    def __init__(self, scenario: Scenario):
        self.source = scenario.source or f"scenario {scenario.name!r}"

    def __call__(self, field: str, message: str):
        raise ScenarioError(self.source, field, message)


def check_scenario(scenario: Scenario, geometry: ArmGeometry, limits: RobotLimits) -> None:
    """Raise ScenarioError for the first thing in `scenario` that the robot cannot do."""
    fail = _Fail(scenario)
    _coordinates(scenario, fail)
    _workspace_inside_shell(scenario, geometry, fail)
    _reach(scenario, geometry, fail)
    _speeds(scenario, limits, fail)
    _guard(scenario, geometry, limits, fail)
    _start(scenario, geometry, fail)
    check_tool(scenario, geometry, fail)  # the tool's orientation: the wrist's limits along the path


def _coordinates(sc: Scenario, fail: _Fail) -> None:
    far = MAX_COORDINATE_M
    pts = sc.path.sample(REACH_SAMPLES)
    if not np.all(np.abs(pts) <= far):
        worst = float(np.max(np.abs(pts)))
        fail("path", f"reaches {worst:.3g} m from the world origin; keep every coordinate within {far:g} m")
    st = sc.start
    for key, values in (("start.base", st.base_pose[:2]), ("start.base_reference", st.base_reference or ())):
        if any(abs(v) > far for v in values):
            fail(key, f"{max(abs(v) for v in values):.3g} m from the world origin; keep it within {far:g} m")
    for i, ob in enumerate(sc.obstacles):
        for key, values in (("center", ob.pos), ("half_size", ob.size)):
            if any(abs(v) > far for v in values):
                fail(f"obstacles[{i}].{key}", f"{max(abs(v) for v in values):.3g} m; keep it within {far:g} m")


def _workspace_inside_shell(sc: Scenario, geom: ArmGeometry, fail: _Fail) -> None:
    shell, ws = wsp.dextrous_shell(geom), sc.workspace
    where = f"outside the arm's shell [{shell.P_min:.3f}, {shell.P_max:.3f}] m"
    if not shell.P_min < ws.P_min:
        fail("workspace.P_min", f"{ws.P_min} m is {where}")
    if not ws.P_max < shell.P_max:
        fail("workspace.P_max", f"{ws.P_max} m is {where}")


def height_keys(path: Path) -> list[tuple[str, float]]:
    """(TOML key under [path], height [m]) of the keys that set the path's height, to name in an error."""
    if isinstance(path, ToolPath):  # the wrist centre's path of a tool task: [path] sets the tool point's
        return height_keys(path.tool)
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


def _speeds(sc: Scenario, limits: RobotLimits, fail: _Fail) -> None:
    g = sc.gains
    for key, v in (("v_B0", g.v_B0), ("v_A0", g.v_A0)):
        if v > limits.v_max:
            what = "base reference" if key == "v_B0" else "gripper reference (the base must carry the wrist)"
            fail(f"gains.{key}", f"{v:g} m/s is above the base's speed limit {limits.v_max:g} m/s: the {what} "
                                 "would run away from the robot")
    for key, exponent, formula in (("c_A", g.alpha_A * g.v_A0 / g.k_A, "alpha_A v_A0 / k_A"),
                                   ("c_B", g.alpha_B * g.v_B0 / g.gamma, "alpha_B v_B0 / gamma")):
        if getattr(g, key) is None and exponent > MAX_EXPONENT:
            fail(f"gains.{key}", f"the calibration e^({formula}) = e^{exponent:.3g} overflows; set gains.{key} or "
                                 "smaller gains")


def minimum_guard_margin(geometry: ArmGeometry, limits: RobotLimits, P_min: float, ctrl_dt: float,
                         kappa: float) -> float:
    """The smallest guard margin [m] the guard's derivation (mmsim.control.safety_filter) allows.

    The barrier holds at each tick's start; over the tick [ctrl_dt s] the held rate of joint 3 changes
    |e|^2 by at most |d2(P^2)/dq3^2| q3_dot^2 dt^2 / 2 = a2 L q3_dot_max^2 dt^2 (L = hypot(a3, d4)), which
    at the inner bound is a2 L q3_dot_max^2 dt^2 / (2 P_min) of distance; and joint 3's servo keeps the
    previous rate for about its time constant tau3 after the command changes, by at most kappa dt of its
    speed limit near the shell: |P'|max kappa dt q3_dot_max tau3 more, |P'|max = a2 L / P_min.
    """
    L = math.hypot(geometry.a3, geometry.d4)
    qd3 = limits.q_dot_max[2]
    sampling = geometry.a2 * L * qd3 * qd3 * ctrl_dt * ctrl_dt / (2.0 * P_min)
    lag = geometry.a2 * L / P_min * kappa * ctrl_dt * qd3 * limits.servo_time_constant_s[2]
    return sampling + lag


def _guard(sc: Scenario, geom: ArmGeometry, limits: RobotLimits, fail: _Fail) -> None:
    gd, ws, dt = sc.guard, sc.workspace, sc.rates.ctrl_dt
    if gd.kappa * dt >= 1.0:
        fail("guard.kappa", f"kappa * rates.ctrl_dt must be < 1 for the sampled barrier, got {gd.kappa} * {dt} = "
                            f"{gd.kappa * dt:.3g}")
    low = minimum_guard_margin(geom, limits, ws.P_min, dt, gd.kappa)
    if gd.margin < low:
        fail("guard.margin", f"{gd.margin} m is below {low:.2g} m, what sampling at rates.ctrl_dt = {dt} s and the "
                             "servos' lag need (docs/paper.md, section 6)")
    half = 0.5 * (ws.P_max - ws.P_min)
    if gd.margin >= half:
        fail("guard.margin", f"{gd.margin} m leaves no workspace: it must be below half of [P_min, P_max], {half:.3g} m")
    P_out, P_in = ws.P_max - gd.margin, ws.P_min + gd.margin
    r_cyl = wsp.shoulder_singularity_radius(geom, ws.shoulder_margin + gd.margin)
    z = sc.path.sample(REACH_SAMPLES)[:, 2]
    dz = z - geom.shoulder_height_m
    lo, hi = wsp.projected_bounds(P_in, P_out, dz, r_cyl)
    if not np.all(np.isfinite(hi)):
        worst = float(z[np.argmax(np.abs(dz))])
        fail("guard.margin", f"with the guard's margin the wrist cannot reach the path's height {worst:.3f} m "
                             f"(the guard keeps [{P_in:.3f}, {P_out:.3f}] m outside a cylinder of {r_cyl:.3f} m)")
    R_d = gd.R_d if gd.R_d is not None else 0.5 * (sc.gains.R_min + sc.gains.R_max)
    bad = np.flatnonzero((R_d < lo) | (R_d > hi))
    if bad.size:
        i = int(bad[0])
        key = "guard.R_d" if gd.R_d is not None else "guard.margin"
        fail(key, f"the separation R_d = {R_d:.3f} m is outside the guard's projected bounds [{lo[i]:.3f}, "
                  f"{hi[i]:.3f}] m at path height {z[i]:.3f} m: the gripper reference would wait there for good")


def _start(sc: Scenario, geom: ArmGeometry, fail: _Fail) -> None:
    if sc.start.arm_q is None:
        return
    for i, (name, q) in enumerate(zip(ARM_JOINTS, sc.start.arm_q)):
        lo, hi = math.degrees(geom.q_min[i]), math.degrees(geom.q_max[i])
        a = math.degrees(q)
        if not lo - 1e-9 <= a <= hi + 1e-9:
            fail(f"start.arm_deg[{i}]", f"{name} = {a:.1f} deg is outside its limits [{lo:.1f}, {hi:.1f}] deg")
    q = sc.start.arm_q
    ws = sc.workspace
    e = kin.wrist_in_shoulder(geom, np.array(q))
    P, horizontal = float(np.linalg.norm(e)), math.hypot(e[0], e[1])
    if not ws.P_min <= P <= ws.P_max:
        fail("start.arm_deg", f"puts the wrist {P:.3f} m from the shoulder, outside the workspace "
                              f"[{ws.P_min}, {ws.P_max}] m")
    r_sing = wsp.shoulder_singularity_radius(geom, ws.shoulder_margin)
    if horizontal < r_sing:
        fail("start.arm_deg", f"puts the wrist {horizontal:.3f} m from axis 1, inside the shoulder's singular "
                              f"cylinder of {r_sing:.3f} m (d3 + workspace.shoulder_margin)")
    _branch(sc, geom, q, fail)


def _branch(sc: Scenario, geom: ArmGeometry, q, fail: _Fail) -> None:
    """The start's branch (sign of rho, sign of the elbow) must reach every path height within the limits."""
    rho, _, _, _ = kin.planar_terms(geom, q[1], q[2])
    L = math.hypot(geom.a3, geom.d4)
    beta = math.atan2(geom.d4, geom.a3)  # a3 c23 - d4 s23 = L cos(q2 + q3 + beta)
    elbow = math.sin(q[2] + beta)  # > 0 and < 0: the two elbow branches; 0 is the straight or folded arm
    shoulder = 1.0 if rho > 0 else -1.0
    q2_lo, q2_hi = geom.q_min[1] + JOINT_STOP_RAD, geom.q_max[1] - JOINT_STOP_RAD
    q3_lo, q3_hi = geom.q_min[2] + JOINT_STOP_RAD, geom.q_max[2] - JOINT_STOP_RAD
    R = np.linspace(sc.gains.R_min, sc.gains.R_max, BRANCH_R_SAMPLES)
    r_plane = shoulder * np.sqrt(np.maximum(R * R - geom.d3 * geom.d3, 0.0))  # signed distance in the arm's plane
    for z in sc.path.sample(REACH_SAMPLES // 10)[:, 2]:
        dz = z - geom.shoulder_height_m
        D2 = r_plane * r_plane + dz * dz
        cos_rel = np.clip((D2 - geom.a2**2 - L * L) / (2.0 * geom.a2 * L), -1.0, 1.0)
        rel = math.copysign(1.0, elbow) * np.arccos(cos_rel)  # q3 + beta on the start's elbow branch
        q3 = _wrap_into(rel - beta, q3_lo)
        q2 = _wrap_into(np.arctan2(dz, r_plane) - np.arctan2(L * np.sin(rel), geom.a2 + L * np.cos(rel)), q2_lo)
        if np.any((q2 <= q2_hi) & (q3 <= q3_hi)):
            continue
        straight = math.degrees(-beta)
        branch = f"j3 {'above' if elbow > 0 else 'below'} the straight arm's {straight:.1f} deg"
        fail("start.arm_deg", f"starts the arm on the branch {branch} with the wrist {'in front of' if rho > 0 else 'behind'} "
                              f"axis 1, which no motion inside the workspace can leave, and from it the path's height "
                              f"{z:.3f} m cannot be reached within j2's and j3's limits; start with j3 "
                              f"{'below' if elbow > 0 else 'above'} {straight:.1f} deg (the home pose has -170 deg)")



def _wrap_into(angle, low: float):
    """angle + 2 pi k, the smallest that is >= low [rad] (elementwise)."""
    return low + np.mod(np.asarray(angle) - low, 2.0 * math.pi)
