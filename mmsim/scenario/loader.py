"""Scenario files: TOML in, validated `Scenario` out. The schema is scenarios/README.md.

`parse_scenario` checks the schema (types, ranges, keys); it knows nothing of the robot and never compiles
a model. `load_scenario` reads a file (or a shipped scenario by name), parses it and then checks it against
the robot (`mmsim.scenario.feasibility`: the arm reaches the path, the start is safe, the speeds are
possible). Every problem raises `ScenarioError(file, field, message)`, field the dotted TOML key. Files give
angles in degrees (keys `*_deg`); the dataclasses hold radians.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections.abc import Callable
from pathlib import Path as FilePath

from mmsim.errors import CONTROL_CHARACTERS, PathError, ScenarioError, printable
from mmsim.model.spec import ARM_BODIES, ARM_JOINTS
from mmsim.paths import Arc, FigureEight, Line, Path, Polyline, Sine, Spline
from mmsim.scenario import shipped
from mmsim.scenario.check_table import parse_check
from mmsim.scenario.feasibility import MAX_COORDINATE_M
from mmsim.scenario.parameters import read_ranges
from mmsim.scenario.toml_table import REQUIRED, Table, numbers
from mmsim.scenario.tool_table import parse_tool
from mmsim.scenario.types import (ActuatorWeakness, BaseHold, Disturbance, Gains, Guard, Obstacle, OdometryNoise,
                                  Printed, Push, Rates, Scenario, Start, Sweep, Workspace)

MAX_SIM_DT_S = 0.005  # [s] larger physics steps are not stable with this model
MIN_SIM_DT_S = 1e-5  # [s] smaller steps gain nothing for this model and cost without end
MAX_STEPS_PER_TICK = 10_000  # physics steps in one control period
MAX_CTRL_DT_S = 1.0  # [s] a control period beyond a second is not closed-loop control of this robot
DT_REL_TOL = 1e-9  # ctrl_dt / sim_dt must be within this (relative) of an integer
MIN_HORIZONTAL_SPEED = 1e-6  # the paper's virtual vehicle divides by |(p', q')|
# [s] simulated time is a double with sim_dt resolution; beyond this the step would lose digits.
MAX_DURATION_S = 1e8
MAX_SEED = 2**63 - 1
MAX_EXPONENT = 700.0  # e^x overflows a double beyond about 709.8
MAX_CALIBRATION = 1e6  # c_A, c_B: the paper's are near 1 (e^(alpha v / gain))
MAX_PHI = 10.0  # the guard's separation law moves the base reference at most phi_max times v_B0
MAX_FORCE_N = 1e4  # [N] a push: far beyond every actuator's force limit, within what the physics integrates
MAX_SIGMA_XY_M = 1e3  # [m] odometry noise
MAX_SIGMA_YAW_DEG = 360.0
MAX_FILE_BYTES = 16 * 2**20  # a scenario file is a few kB; a waypoint list of 2000 m at 1 cm is under 4 MiB
MAX_PATH_LENGTH_M = 2000.0  # [m] about half an hour at the base's speed limit; the path is sampled every 1 cm
# The key that sets a path's length, by type (to name in an error).
_LENGTH_KEY = {"line": "end", "arc": "sweep_deg", "circle": "radius", "sine": "length", "figure_eight": "laps",
               "spline": "waypoints", "polyline": "waypoints"}


def _rates(t: Table) -> Rates:
    rates = numbers(t, Rates, at_least={"sim_dt": MIN_SIM_DT_S},
                    at_most={"sim_dt": MAX_SIM_DT_S, "ctrl_dt": MAX_CTRL_DT_S, "log_dt": MAX_DURATION_S})
    if "log_dt" not in t.data:  # the default, but never below the control period it logs
        rates = dataclasses.replace(rates, log_dt=max(Rates.log_dt, rates.ctrl_dt))
    steps = round(rates.ctrl_dt / rates.sim_dt)
    if steps < 1 or abs(steps * rates.sim_dt - rates.ctrl_dt) > DT_REL_TOL * rates.ctrl_dt:
        t.fail("ctrl_dt", f"must be a whole multiple of rates.sim_dt = {rates.sim_dt} s, got {rates.ctrl_dt} s")
    if steps > MAX_STEPS_PER_TICK:
        t.fail("ctrl_dt", f"is {steps} physics steps of rates.sim_dt = {rates.sim_dt} s; at most {MAX_STEPS_PER_TICK}")
    if rates.log_dt < rates.ctrl_dt:
        t.fail("log_dt", f"must be >= rates.ctrl_dt = {rates.ctrl_dt} s, got {rates.log_dt} s")
    return rates


def _gains(t: Table, rates: Rates) -> Gains:
    gains = numbers(t, Gains, nonnegative={"coordination_width", "height_band_margin"},
                    at_most={"mu_B": MAX_EXPONENT, "c_A": MAX_CALIBRATION, "c_B": MAX_CALIBRATION})
    if gains.R_min >= gains.R_max:
        t.fail("R_min", f"must be < gains.R_max = {gains.R_max} m, got {gains.R_min} m")
    if gains.mu_A * gains.R_min > MAX_EXPONENT:  # S_AB = 1 - sgn(...) e^(mu_A (R_min - rho_r)), rho_r >= 0
        t.fail("mu_A", f"mu_A * gains.R_min must be <= {MAX_EXPONENT:g} (S_AB's exponential), got {gains.mu_A} * "
                       f"{gains.R_min} = {gains.mu_A * gains.R_min:.4g}")
    for key in ("k_A", "k_B"):
        k = getattr(gains, key)
        if k * rates.ctrl_dt >= 1.0:
            t.fail(key, f"{key} * rates.ctrl_dt must be < 1 for a stable sampled loop, "
                        f"got {k} * {rates.ctrl_dt} = {k * rates.ctrl_dt:.3g}")
    return gains


def _workspace(t: Table) -> Workspace:
    ws = numbers(t, Workspace, nonnegative={"shoulder_margin"})
    if ws.P_min >= ws.P_max:
        t.fail("P_min", f"must be < workspace.P_max = {ws.P_max} m, got {ws.P_min} m")
    return ws


def _guard(t: Table, gains: Gains) -> Guard:
    guard = numbers(t, Guard, nonnegative={"margin", "joint_limit_margin"},
                    at_most={"phi_max": MAX_PHI, "joint_limit_margin": math.pi})
    if guard.R_d is not None and not gains.R_min < guard.R_d < gains.R_max:
        t.fail("R_d", f"must lie in (gains.R_min, gains.R_max) = ({gains.R_min}, {gains.R_max}) m, "
                      f"got {guard.R_d} m")
    return guard


def _printed(t: Table) -> Printed:
    t.allow(("S_BA_jump",))
    return Printed(S_BA_jump=t.flag("S_BA_jump", False))


# --- the path -------------------------------------------------------------------------------------


def _circle(t: Table) -> Arc:
    sweep = -2.0 * math.pi if t.flag("clockwise", False) else 2.0 * math.pi
    return Arc(t.vec("center", 2), t.num("radius"), t.angle("start_angle_deg", 0.0), sweep, t.num("z"))


# type -> (its keys besides `type`, builder)
_PATHS: dict[str, tuple[tuple[str, ...], Callable[[Table], Path]]] = {
    "line": (("start", "end"), lambda t: Line(t.vec("start", 3), t.vec("end", 3))),
    "arc": (("center", "radius", "start_angle_deg", "sweep_deg", "z", "z_end"),
            lambda t: Arc(t.vec("center", 2), t.num("radius"), t.angle("start_angle_deg"),
                          math.radians(t.num("sweep_deg")), t.num("z"), t.num("z_end", None))),
    "circle": (("center", "radius", "z", "start_angle_deg", "clockwise"), _circle),
    "sine": (("start", "heading_deg", "length", "amplitude", "wavelength", "z"),
             lambda t: Sine(t.vec("start", 2), t.angle("heading_deg"), t.num("length"),
                            t.num("amplitude"), t.num("wavelength"), t.num("z"))),
    "figure_eight": (("center", "half_width", "half_height", "z", "heading_deg", "start_angle_deg", "laps"),
                     lambda t: FigureEight(t.vec("center", 2), t.num("half_width"), t.num("half_height"),
                                           t.num("z"), t.angle("heading_deg", 0.0),
                                           t.angle("start_angle_deg", 0.0), t.num("laps", 1.0))),
    "spline": (("waypoints",), lambda t: Spline(t.points("waypoints", 3))),
    "polyline": (("waypoints", "corner_radius"),
                 lambda t: Polyline(t.points("waypoints", 3), t.num("corner_radius"))),
}
# Constructor parameters whose TOML key differs.
_PATH_PARAM_KEYS = {"sweep_rad": "sweep_deg", "start_angle_rad": "start_angle_deg", "heading_rad": "heading_deg",
                    "z_start": "z"}


def _path(t: Table) -> Path:
    kind = t.choice("type", _PATHS)
    keys, build = _PATHS[kind]
    t.allow(("type",) + keys)
    try:
        path = build(t)
    except PathError as e:  # names the constructor's parameter: map it to the file's key
        key = _PATH_PARAM_KEYS.get(e.parameter, e.parameter)
        if key not in keys:
            raise ScenarioError(t.source, t.prefix, str(e)) from None
        t.fail(key if e.index is None else f"{key}[{e.index}]", e.message)
    if path.min_horizontal_speed() <= MIN_HORIZONTAL_SPEED:
        raise ScenarioError(t.source, t.prefix, "the path's horizontal speed |(dx/ds, dy/ds)| vanishes somewhere; "
                            "the virtual vehicle needs it > 0")
    length = _length(path)
    if not length <= MAX_PATH_LENGTH_M:
        t.fail(_LENGTH_KEY[kind], f"makes the path {length:.4g} m long; at most {MAX_PATH_LENGTH_M:g} m")
    return path


def _length(path: Path) -> float:
    """The path's 3-D length [m]: s_end times the largest speed |dr/ds| of 2001 samples (exact where the
    speed is constant: lines, arcs, fillets)."""
    return path.s_end * path.max_speed()


# --- start, disturbances, obstacles ---------------------------------------------------------------


def _pose(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """(x, y, yaw_deg) -> (x, y, yaw_rad), the yaw as the same direction in (-pi, pi]."""
    return (v[0], v[1], math.radians(math.remainder(v[2], 360.0)))


def _start(t: Table, path: Path) -> Start:
    arm_deg = t.vec("arm_deg", 6, None)
    s_A = t.num("s_A", 0.0, ge=0.0)
    if s_A > path.s_end:
        t.fail("s_A", f"must be in [0, s_end = {path.s_end:.4g}] of the path, got {s_A}")
    return Start(base_pose=_pose(t.vec("base", 3, (0.0, 0.0, 0.0))),
                 arm_q=None if arm_deg is None else tuple(math.radians(a) for a in arm_deg),
                 base_reference=t.vec("base_reference", 2, None), s_A=s_A)


_DISTURBANCE_KEYS: dict[str, tuple[tuple[str, ...], Callable]] = {
    BaseHold.kind: ((), lambda t, w: BaseHold(*w)),
    Push.kind: (("body", "force"),
                lambda t, w: Push(*w, body=t.choice("body", ("base",) + ARM_BODIES), force=_force(t))),
    OdometryNoise.kind: (("sigma_xy", "sigma_yaw_deg", "bias"),
                         lambda t, w: OdometryNoise(*w, sigma_xy=t.num("sigma_xy", 0.0, ge=0.0, le=MAX_SIGMA_XY_M),
                                                    sigma_yaw=math.radians(t.num("sigma_yaw_deg", 0.0, ge=0.0,
                                                                                 le=MAX_SIGMA_YAW_DEG)),
                                                    bias=_bias(t))),
    ActuatorWeakness.kind: (("joint", "fraction"),
                            lambda t, w: ActuatorWeakness(*w, joint=t.choice("joint", ("base",) + ARM_JOINTS),
                                                          fraction=t.num("fraction", ge=0.0, le=1.0))),
}


def _bias(t: Table) -> tuple[float, float, float]:
    """The odometry bias (dx [m], dy [m], dyaw as a direction [rad]); |dx|, |dy| at most MAX_SIGMA_XY_M."""
    bias = t.vec("bias", 3, (0.0, 0.0, 0.0))
    if not max(abs(bias[0]), abs(bias[1])) <= MAX_SIGMA_XY_M:
        t.fail("bias", f"x and y must be within +-{MAX_SIGMA_XY_M:g} m, got [{bias[0]}, {bias[1]}]")
    return _pose(bias)


def _force(t: Table) -> tuple[float, float, float]:
    force = t.vec("force", 3)
    magnitude = math.hypot(*force)
    if magnitude > MAX_FORCE_N:
        t.fail("force", f"is {magnitude:.4g} N; at most {MAX_FORCE_N:g} N (far beyond what any of the robot's "
                        "actuators resists)")
    return force


def _window(t: Table, start_default: object = REQUIRED, end_default: object = REQUIRED) -> tuple[float, float]:
    start, end = t.num("start", start_default, ge=0.0, le=MAX_DURATION_S), t.num("end", end_default)
    if end <= start:
        t.fail("end", f"must be > start = {start} s, got {end} s")
    return start, end


def _disturbance(t: Table) -> Disturbance:
    kind = t.choice("type", _DISTURBANCE_KEYS)
    keys, build = _DISTURBANCE_KEYS[kind]
    t.allow(("type", "start", "end") + keys)
    return build(t, _window(t))


def _obstacles(tables: list[Table]) -> tuple[Obstacle, ...]:
    seen: dict[str, str] = {}
    out = []
    for i, t in enumerate(tables):
        t.allow(("name", "center", "half_size", "yaw_deg", "start", "end"))
        name = _name(t, f"obstacle_{i}")
        if not name:
            t.fail("name", "must not be empty")
        if name in seen:
            t.fail("name", f"duplicate obstacle name {name!r} (also {seen[name]})")
        seen[name] = t.prefix
        start, end = _window(t, 0.0, math.inf)
        out.append(Obstacle(name=name, pos=t.vec("center", 3), size=t.vec("half_size", 3, gt=0.0),
                            yaw=t.angle("yaw_deg", 0.0), start=start, end=end))
    return tuple(out)


def _sweep(t: Table, rates: Rates, has_tool: bool) -> Sweep:
    t.allow(("base_offset_xy", "base_offset_yaw_deg", "disturbance_shift", "disturbance_duration_scale",
             "disturbance_magnitude_scale", "ctrl_dt", "path_scale", "gains", "tool"))
    scales = {}
    for key in ("disturbance_duration_scale", "disturbance_magnitude_scale"):
        lo, hi = t.vec(key, 2, (1.0, 1.0), ge=0.0)
        if lo > hi:
            t.fail(key, f"must be [lo, hi] with lo <= hi, got [{lo}, {hi}]")
        scales[key] = (lo, hi)
    return Sweep(base_offset_xy=t.num("base_offset_xy", 0.0, ge=0.0, le=MAX_COORDINATE_M),
                 base_offset_yaw=math.radians(t.num("base_offset_yaw_deg", 0.0, ge=0.0)),
                 disturbance_shift=t.num("disturbance_shift", 0.0, ge=0.0, le=MAX_DURATION_S), **scales,
                 parameters=read_ranges(t, rates.sim_dt, has_tool))


def check_values(scenario: Scenario) -> None:
    """The loader's own checks of [rates], [gains], [guard], [tool]'s k_O, the path's speed, and the bounds
    on the disturbances and the obstacles, on a scenario's values, as if a file had given them
    (a sweep's drawn trial): ScenarioError naming the field (`gains.k_A`, `disturbances[0].force`, ...)."""
    source = scenario.source or f"scenario {scenario.name!r}"

    def table(prefix: str, values: object) -> Table:
        return Table(source, prefix, {k: v for k, v in dataclasses.asdict(values).items() if v is not None}, None)

    rates = _rates(table("rates", scenario.rates))
    _guard(table("guard", scenario.guard), _gains(table("gains", scenario.gains), rates))
    tool = scenario.tool
    if tool is not None and tool.k_O * rates.ctrl_dt >= 1.0:  # as [tool] checks it (a drawn k_O or ctrl_dt)
        raise ScenarioError(source, "tool.k_O", f"k_O * rates.ctrl_dt must be < 1 for a stable sampled loop, got "
                                                f"{tool.k_O} * {rates.ctrl_dt} = {tool.k_O * rates.ctrl_dt:.3g}")
    if scenario.path.min_horizontal_speed() <= MIN_HORIZONTAL_SPEED:
        raise ScenarioError(source, "path", "the path's horizontal speed |(dx/ds, dy/ds)| vanishes somewhere")
    _check_windows(source, scenario)


def _check_windows(source: str, scenario: Scenario) -> None:
    """The loader's bounds on the disturbances and the obstacles (what a sweep's trial moves and scales), on
    their values (the start pose's distance is `mmsim.scenario.feasibility`'s)."""
    for prefix, item in ([(f"disturbances[{i}]", d) for i, d in enumerate(scenario.disturbances)]
                         + [(f"obstacles[{i}]", ob) for i, ob in enumerate(scenario.obstacles)]):
        if not item.start <= MAX_DURATION_S:
            raise ScenarioError(source, f"{prefix}.start", f"must be <= {MAX_DURATION_S:g} s, got {item.start} s")
        if isinstance(item, Push):
            magnitude = math.hypot(*item.force)
            if not magnitude <= MAX_FORCE_N:
                raise ScenarioError(source, f"{prefix}.force", f"is {magnitude:.4g} N; at most {MAX_FORCE_N:g} N")
        elif isinstance(item, OdometryNoise):
            if not item.sigma_xy <= MAX_SIGMA_XY_M:
                raise ScenarioError(source, f"{prefix}.sigma_xy",
                                    f"must be <= {MAX_SIGMA_XY_M:g} m, got {item.sigma_xy}")
            if not item.sigma_yaw <= math.radians(MAX_SIGMA_YAW_DEG):
                raise ScenarioError(source, f"{prefix}.sigma_yaw_deg", f"must be <= {MAX_SIGMA_YAW_DEG:g}, got "
                                                                      f"{math.degrees(item.sigma_yaw):.6g}")
            if not max(abs(item.bias[0]), abs(item.bias[1])) <= MAX_SIGMA_XY_M:
                raise ScenarioError(source, f"{prefix}.bias", f"x and y must be within +-{MAX_SIGMA_XY_M:g} m, got "
                                                             f"[{item.bias[0]}, {item.bias[1]}]")


# --- entry points ---------------------------------------------------------------------------------

_TOP_KEYS = ("name", "description", "duration", "seed", "completion_tolerance", "on_path_tolerance",
             "stall_timeout", "rates", "path", "start", "gains", "workspace", "guard", "printed", "disturbances",
             "obstacles", "sweep", "check", "tool")


def _name(t: Table, default: str) -> str:
    """A `name` (printed, and written into reports and tables): text without control characters. A default
    taken from the file's name is written with its control characters escaped (\\x1b)."""
    value = t.text("name", default)
    if CONTROL_CHARACTERS.search(value):
        if "name" in t.data:
            bad = CONTROL_CHARACTERS.search(value).group()
            t.fail("name", f"must be printable text, got the control character {bad!r} in {value!r}")
        value = printable(value)
    return value


def _tolerance(top: Table, key: str, default: float, path: Path) -> float:
    """The completion tolerance [m]: > 0, and, when the file gives it, shorter than the path (one as long
    would count the path as done wherever the wrist is; the default is kept for paths shorter than it)."""
    value = top.num(key, default, gt=0.0)
    length = _length(path)
    if key in top.data and not value < length:
        top.fail(key, f"must be shorter than the path ({length:.4g} m), got {value} m")
    return value


def parse_scenario(text: str, source: str) -> Scenario:
    """A Scenario from TOML text, schema checks only; source names the file in messages and Scenario.source."""
    try:
        data = tomllib.loads(text)
    except ValueError as e:  # TOMLDecodeError, and an integer of more digits than Python converts
        raise ScenarioError(source, "", f"invalid TOML: {' '.join(str(e).split())}") from None
    top = Table(source, "", data, _TOP_KEYS)
    d = {f.name: f.default for f in dataclasses.fields(Scenario)}
    rates = _rates(top.sub("rates", None))
    gains = _gains(top.sub("gains", None), rates)
    path = _path(top.sub("path", None, required=True))
    # [tool]: the tool's whole pose; [path] is then the tool point's, and the wrist centre follows tool.path.
    tool = parse_tool(top.sub("tool", None), path, rates) if "tool" in top.data else None
    path = path if tool is None else tool.path
    duration = top.num("duration", d["duration"], gt=0.0, le=MAX_DURATION_S)
    return Scenario(
        name=_name(top, FilePath(source).stem), source=source, path=path, duration=duration,
        seed=top.integer("seed", d["seed"], ge=0, le=MAX_SEED), description=top.text("description", ""),
        start=_start(top.sub("start", ("base", "arm_deg", "base_reference", "s_A")), path),
        gains=gains, workspace=_workspace(top.sub("workspace", None)), rates=rates,
        guard=_guard(top.sub("guard", None), gains), printed=_printed(top.sub("printed", None)),
        disturbances=tuple(_disturbance(t) for t in top.array("disturbances")),
        obstacles=_obstacles(top.array("obstacles")),
        completion_tolerance=_tolerance(top, "completion_tolerance", d["completion_tolerance"], path),
        on_path_tolerance=top.num("on_path_tolerance", d["on_path_tolerance"], gt=0.0),
        stall_timeout=top.num("stall_timeout", d["stall_timeout"], gt=0.0, le=MAX_DURATION_S),
        sweep=_sweep(top.sub("sweep", None), rates, tool is not None), tool=tool,
        check=parse_check(top.sub("check", None), duration, MAX_DURATION_S))


def read_scenario(path: str | os.PathLike) -> Scenario:
    """Read and parse a scenario file (schema checks only); problems raise ScenarioError naming the file.

    A bare name ("u_turn": no folder, no `.toml`) is a shipped scenario, or the checkout's when the current
    folder is in an mmsim checkout (`mmsim.scenario.shipped`).
    """
    if shipped.is_name(path):
        path = shipped.resolve(os.fspath(path))
    source = os.fspath(path)
    try:
        with FilePath(source).open("rb") as f:  # at most a byte more than a scenario may hold (/dev/zero never ends)
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(source, "", "file not found") from None
    except IsADirectoryError:
        raise ScenarioError(source, "", "is a directory, not a scenario file") from None
    except OSError as e:
        raise ScenarioError(source, "", f"cannot read the file: {e.strerror or e}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(source, "", f"is larger than {MAX_FILE_BYTES // 2**20} MiB: not a scenario file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(source, "", f"not UTF-8 text (byte {e.start})") from None
    return parse_scenario(text, source)


def load_scenario(path: str | os.PathLike, robot=None) -> Scenario:
    """Read, parse and check a scenario file, or a shipped scenario by name, against the robot (default: the
    shipped model's).

    robot: anything with `geometry`, `limits` and `geom_names` (a `mmsim.model.robot.Robot`). Every problem
    raises ScenarioError naming the file and the field.
    """
    from mmsim.scenario.feasibility import ensure_checked

    scenario = read_scenario(path)
    if robot is None:
        from mmsim.model.robot import shipped_robot

        robot = shipped_robot()
    ensure_checked(scenario, robot)
    return scenario


def with_overrides(scenario: Scenario, duration: float | None = None, seed: int | None = None) -> Scenario:
    """The scenario with the command line's --duration [s] and --seed, where given."""
    changes: dict[str, object] = {}
    if duration is not None:
        if not (math.isfinite(duration) and 0.0 < duration <= MAX_DURATION_S):
            raise ScenarioError(scenario.source, "duration",
                                f"override must be in (0, {MAX_DURATION_S:g}] s, got {duration}")
        changes["duration"] = float(duration)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise ScenarioError(scenario.source, "seed", f"override must be an integer in [0, {MAX_SEED}], got {seed!r}")
        changes["seed"] = seed
    return dataclasses.replace(scenario, **changes)
