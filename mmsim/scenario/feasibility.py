"""Checks of a scenario against the robot it runs on: what the schema alone cannot tell.

`check_scenario(scenario, geometry, limits)` raises `ScenarioError` naming the file's key (`path.z`,
`gains.R_max`, `start.arm_deg[2]`, ...) when the scenario asks for something the arm or the base cannot do,
or for a setting the guard's derivation excludes. It takes the robot's constants as arguments
(`mmsim.model.spec`), so it never compiles a model; the loader passes the shipped model's, the runner the
model it runs. What it checks, in order:

- coordinates within MAX_COORDINATE_M of the origin (MuJoCo refuses 1e10 m; the records keep positions to
  about a millimetre at 10 km);
- the workspace inside the arm's shell; every path height reachable; [R_min, R_max] inside the projected
  bounds there (or, with the height-dependent band, that band not empty at any path height);
- speeds the base can carry (v_A0, v_B0 at most its speed limit) and calibrations that do not overflow;
- the guard: kappa ctrl_dt < 1; a margin at least `minimum_guard_margin` (sampling and servo lag) and
  less than half the workspace's width; every path height, and the separation R_d, within its shell;
- the start: joint angles within their limits, the wrist inside the workspace and outside the shoulder's
  singular cylinder, and on an arm branch (the signs of rho and of the elbow, which no path inside the
  workspace can change) from which every path height can be reached within the joint limits.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from mmsim.errors import ScenarioError
from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.model.spec import ARM_JOINTS, JOINT_STOP_RAD, ArmGeometry, RobotLimits
from mmsim.paths import Arc, Line, Path, Polyline, Scaled, Spline
from mmsim.paths.tool import ToolPath
from mmsim.paths.transformed import Transformed
from mmsim.scenario.tool_feasibility import check_tool
from mmsim.scenario.types import Push, Scenario

REACH_SAMPLES = 501  # path samples at which the height and the coordination band are checked
MAX_COORDINATE_M = 1e4  # [m] every position of a scenario lies within this of the world origin
MAX_EXPONENT = 700.0  # e^x overflows a double beyond about 709
BRANCH_R_SAMPLES = 25  # horizontal distances in [R_min, R_max] tried per path height for a branch


class _Fail:
    """Raises ScenarioError for a scenario's file (or its name, when it was built in code)."""

    def __init__(self, scenario: Scenario):
        self.source = scenario.source or f"scenario {scenario.name!r}"

    def __call__(self, field: str, message: str):
        raise ScenarioError(self.source, field, message)


def check_scenario(scenario: Scenario, geometry: ArmGeometry, limits: RobotLimits,
                   scene_names: frozenset[str] = frozenset()) -> None:
    """Raise ScenarioError for the first thing in `scenario` that the robot cannot do. scene_names: the geom
    names the scene already has (an obstacle may not take one)."""
    fail = _Fail(scenario)
    _obstacle_names(scenario, scene_names, fail)
    _coordinates(scenario, fail)
    _workspace_inside_shell(scenario, geometry, fail)
    _reach(scenario, geometry, fail)
    _speeds(scenario, limits, fail)
    _guard(scenario, geometry, limits, fail)
    _start(scenario, geometry, fail)
    check_tool(scenario, geometry, fail)  # the tool's orientation: the wrist's limits along the path


# Scenarios checked against a robot, by id (a weak reference: a scenario that is gone is forgotten).
_CHECKED: dict[int, tuple[weakref.ref, tuple]] = {}


def ensure_checked(scenario: Scenario, robot) -> None:
    """check_scenario against robot's geometry, limits and geom names, unless this very scenario passed that
    check already (load_scenario checks against the shipped robot; the runner then does not check again)."""
    key = (robot.geometry, robot.limits, getattr(robot, "geom_names", frozenset()))
    seen = _CHECKED.get(id(scenario))
    if seen is not None and seen[0]() is scenario and seen[1] == key:
        return
    check_scenario(scenario, *key)
    ident = id(scenario)
    _CHECKED[ident] = (weakref.ref(scenario, lambda _, ident=ident: _CHECKED.pop(ident, None)), key)


def _obstacle_names(sc: Scenario, names: frozenset[str], fail: _Fail) -> None:
    for i, ob in enumerate(sc.obstacles):
        if ob.name in names:
            fail(f"obstacles[{i}].name", f"{ob.name!r} is already the name of a part of the robot's scene; name the "
                                         "obstacle otherwise")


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
    if isinstance(path, Scaled):  # a sweep's path_scale keeps the heights
        return height_keys(path.path)
    if isinstance(path, ToolPath):  # the wrist centre's path of a tool task: [path] sets the tool point's
        return height_keys(path.tool)
    if isinstance(path, Line):
        return [("start", path.start[2]), ("end", path.end[2])]
    if isinstance(path, Arc):
        return [("z", path.z_start), ("z_end", path.z_end)]
    if isinstance(path, (Spline, Polyline)):
        return [(f"waypoints[{i}]", p[2]) for i, p in enumerate(path.waypoints)]
    if isinstance(path, Transformed):  # moved in the floor plane: the same heights
        return height_keys(path.path)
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
    if gains.height_band_margin is not None:
        _height_band(sc, geom, z, fail)
        return
    i_hi, i_lo = int(np.argmin(hi)), int(np.argmax(lo))
    if gains.R_max > hi[i_hi]:
        fail("gains.R_max", f"{gains.R_max} m exceeds the largest horizontal reach {hi[i_hi]:.3f} m at path "
                            f"height {z[i_hi]:.3f} m (shoulder at {z_s:.3f} m)")
    if gains.R_min < lo[i_lo]:
        fail("gains.R_min", f"{gains.R_min} m is below the smallest horizontal reach {lo[i_lo]:.3f} m at path "
                            f"height {z[i_lo]:.3f} m (shoulder at {z_s:.3f} m)")


def _height_band(sc: Scenario, geom: ArmGeometry, z: np.ndarray, fail: _Fail) -> None:
    """The height-dependent band (gains.height_band_margin) is not empty at any height of the path."""
    ws, m = sc.workspace, sc.gains.height_band_margin
    r = wsp.shoulder_singularity_radius(geom, ws.shoulder_margin + m)
    lo, hi = wsp.projected_bounds(ws.P_min + m, ws.P_max - m, z - geom.shoulder_height_m, r)
    if not np.all(np.isfinite(hi)):
        worst = float(z[np.flatnonzero(~np.isfinite(hi))[0]])
        fail("gains.height_band_margin", f"{m} m leaves no band at path height {worst:.3f} m: the workspace "
                                         f"[{ws.P_min + m:.3f}, {ws.P_max - m:.3f}] m does not reach outside the "
                                         f"singular cylinder of {r:.3f} m there")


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


class MarginTerms(NamedTuple):
    """What the guard's margin must cover [m] (docs/paper.md, section 6); `total` is the loader's minimum."""

    sampling: float  # the held rate of joint 3 bends P over one control period
    lag: float  # joint 3's servo reaches a new command only after about its time constant
    load: float  # a load that starts or stops is measured one period late; a sudden stop of the base

    @property
    def total(self) -> float:
        return self.sampling + self.lag + self.load


class Load(NamedTuple):
    """A force that starts and stops on a body: a scenario's push (or any load of known size)."""

    body: str  # `base` or `link1`..`link6`
    force_N: float  # its magnitude [N]
    start: float  # [s]
    end: float  # [s]


def guard_margin_terms(geometry: ArmGeometry, limits: RobotLimits, P_min: float, ctrl_dt: float, kappa: float,
                       loads: Iterable[Load] = (), base_can_hit: bool = False) -> MarginTerms:
    """The smallest guard margin's terms [m] (mmsim.control.safety_filter's derivation, docs/paper.md section 6).

    The distance P depends on joint 3 alone, |dP/dq3| <= a2 L / P_min =: P'max (L = hypot(a3, d4)), so each
    term is a drift of joint 3 the barrier, evaluated at the start of each control period [dt s], does not
    see coming:
    - sampling: over the period the held rate of joint 3 changes |e|^2 by at most a2 L q3_dot_max^2 dt^2, at
      the inner bound a2 L q3_dot_max^2 dt^2 / (2 P_min) of distance;
    - lag: joint 3's servo keeps the previous rate for about its time constant tau3 after the command
      changes, by at most kappa dt of its speed limit near the shell: P'max kappa dt q3_dot_max tau3;
    - load: the barrier meets a persisting load by the servo's error it measured over the last period, so
      only a change of load is unseen: a step d_tau on joint 3 drifts it by d_tau (dt + tau3) / kv3 before it
      is met (a period unmeasured, then the servo's own lag). The steps: each push's share of joint 3 at the
      instants pushes start or stop (|F| times its body's lever about j3, plus the base's acceleration
      |F| / m times j3's coupling to it), a stop of the base at its servo's force limit (a hold) at any
      time; and the impulse j1 and j2 pass on when a push loads them, |M3j| |F| r_j / (kv_j kv3). With
      base_can_hit (the scenario has obstacles), the base may also lose its whole speed at once on contact:
      j3's coupling times v_max / kv3. A load beyond a joint's torque limit is counted at the limit: the
      joint gives way, and no margin would hold the workspace against it (README, the guarantee's limits).
    Without `limits.servos` (constants given by hand) the load term is 0.
    """
    L = math.hypot(geometry.a3, geometry.d4)
    qd3 = limits.q_dot_max[2]
    slope = geometry.a2 * L / P_min  # P'max [m/rad]
    tau3 = limits.servo_time_constant_s[2]
    sampling = geometry.a2 * L * qd3 * qd3 * ctrl_dt * ctrl_dt / (2.0 * P_min)
    lag = slope * kappa * ctrl_dt * qd3 * tau3
    sv = limits.servos
    if sv is None:
        return MarginTerms(sampling, lag, 0.0)
    kv1, kv2, kv3 = sv.kv[:3]
    coupling = sv.base_coupling_kg_m / sv.total_mass_kg  # j3's load per newton on the robot [N m / N]
    steps: dict[float, list[float]] = {}  # instant -> [torque step on j3 [N m], impulse drift of j3 [rad]]
    t1_max, t2_max, t3_max = sv.torque_max[:3]
    for ld in loads:
        r1, r2, r3 = sv.lever(ld.body)
        # A load beyond a joint's torque limit is not resisted at all (no margin covers it): counted at the limit.
        torque = min(t3_max, ld.force_N * (r3 + coupling))
        impulse = (sv.arm_coupling_kg_m2[0] * min(t1_max, ld.force_N * r1) / kv1
                   + sv.arm_coupling_kg_m2[1] * min(t2_max, ld.force_N * r2) / kv2) / kv3
        for t in (ld.start, ld.end):
            step = steps.setdefault(t, [0.0, 0.0])
            step[0] += torque
            step[1] += impulse
    base_stop = sv.base_coupling_kg_m * math.sqrt(2.0) * sv.base_force_max_N / sv.total_mass_kg  # [N m]
    worst = max((min(t3_max, torque) * (ctrl_dt + tau3) / kv3 + impulse for torque, impulse in steps.values()),
                default=0.0)
    drift = worst + base_stop * (ctrl_dt + tau3) / kv3  # [rad]
    if base_can_hit:
        drift += sv.base_coupling_kg_m * limits.v_max / kv3
    return MarginTerms(sampling, lag, slope * drift)


def minimum_guard_margin(geometry: ArmGeometry, limits: RobotLimits, P_min: float, ctrl_dt: float, kappa: float,
                         loads: Iterable[Load] = (), base_can_hit: bool = False) -> float:
    """The smallest guard margin [m] the guard's derivation allows (the sum of `guard_margin_terms`)."""
    return guard_margin_terms(geometry, limits, P_min, ctrl_dt, kappa, loads, base_can_hit).total


def scenario_loads(sc: Scenario) -> tuple[Load, ...]:
    """The scenario's pushes as loads."""
    return tuple(Load(d.body, math.sqrt(sum(f * f for f in d.force)), d.start, d.end)
                 for d in sc.disturbances if isinstance(d, Push))


def _guard(sc: Scenario, geom: ArmGeometry, limits: RobotLimits, fail: _Fail) -> None:
    gd, ws, dt = sc.guard, sc.workspace, sc.rates.ctrl_dt
    if gd.kappa * dt >= 1.0:
        fail("guard.kappa", f"kappa * rates.ctrl_dt must be < 1 for the sampled barrier, got {gd.kappa} * {dt} = "
                            f"{gd.kappa * dt:.3g}")
    terms = guard_margin_terms(geom, limits, ws.P_min, dt, gd.kappa, scenario_loads(sc), bool(sc.obstacles))
    if gd.margin < terms.total:
        fail("guard.margin", f"{gd.margin} m is below {terms.total:.2g} m, what sampling at rates.ctrl_dt = {dt} s "
                             f"({terms.sampling:.2g} m), the servos' lag ({terms.lag:.2g} m) and the loads the "
                             f"scenario can put on joint 3 ({terms.load:.2g} m) need (docs/paper.md, section 6)")
    half = 0.5 * (ws.P_max - ws.P_min)
    if gd.margin >= half:
        fail("guard.margin", f"{gd.margin} m leaves no workspace: it must be below half of [P_min, P_max], {half:.3g} m")
    P_out, P_in, r_cyl, z_shoulder = wsp.WorkspaceBounds.of(geom, ws, gd)  # what the guard keeps
    z = sc.path.sample(REACH_SAMPLES)[:, 2]
    dz = z - z_shoulder
    lo, hi = wsp.projected_bounds(P_in, P_out, dz, r_cyl)
    if not np.all(np.isfinite(hi)):
        worst = float(z[np.argmax(np.abs(dz))])
        fail("guard.margin", f"with the guard's margin the wrist cannot reach the path's height {worst:.3f} m "
                             f"(the guard keeps [{P_in:.3f}, {P_out:.3f}] m outside a cylinder of {r_cyl:.3f} m)")
    R_d = gd.separation(sc.gains)
    bad = np.flatnonzero((R_d < lo) | (R_d > hi))
    if bad.size:
        i = int(bad[0])
        key = "guard.R_d" if gd.R_d is not None else "guard.margin"
        fail(key, f"the separation R_d = {R_d:.3f} m is outside the guard's projected bounds [{lo[i]:.3f}, "
                  f"{hi[i]:.3f}] m at path height {z[i]:.3f} m: the gripper reference would wait there for good")
    # On the move the base trails its reference by its steady lag (eq. 12's equilibrium at the gripper
    # reference's speed), so the gripper reference runs about R_d + lag from the shoulder: the governor would
    # hold it back (the run creeping along) if that is beyond the guard's reach.
    lag = steady_base_lag(sc.gains)
    far = np.flatnonzero(R_d + lag > hi)
    if far.size:
        i = int(far[0])
        key = "guard.R_d" if gd.R_d is not None else "gains.R_max"
        fail(key, f"the base keeps R_d = {R_d:.3f} m from the gripper reference and trails its own reference by "
                  f"{lag:.3f} m on the move (gamma rho_B = v_A0 c_B e^(-alpha_B rho_B)), which puts the gripper "
                  f"reference {R_d + lag:.3f} m from the shoulder, beyond the guard's reach {hi[i]:.3f} m at path "
                  f"height {z[i]:.3f} m: the reference would creep; lower the band (or guard.R_d)")


def steady_base_lag(gains) -> float:
    """rho_B [m] where gamma rho_B = v_A0 c_B e^(-alpha_B rho_B): the base's steady distance behind its reference
    while that moves at the gripper reference's speed v_A0 (eq. 12's equilibrium; with v_A0 = v_B0 and the
    paper's c_B it is v_B0 / gamma). Solved by bisection on [0, v_A0 c_B / gamma]."""
    c_B = gains.c_B_value
    lo, hi = 0.0, gains.v_A0 * c_B / gains.gamma
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if gains.gamma * mid < gains.v_A0 * c_B * math.exp(-gains.alpha_B * mid):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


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
