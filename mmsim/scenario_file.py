"""Scenario files: TOML in, validated `mmsim.scenario.Scenario` out. The schema is scenarios/README.md.

Every problem raises `ScenarioError(file, field, message)`, field the dotted TOML key
(`gains.k_A`, `disturbances[1].start`), so the CLI can print one line and exit 2. Files give angles in
degrees (keys `*_deg`); the dataclasses hold radians.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import operator
import os
import re
from collections.abc import Callable, Iterable
from pathlib import Path as FilePath
from typing import NoReturn, TypeVar

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from mmsim import kinematics as kin
from mmsim.errors import ScenarioError
from mmsim.paths import Arc, FigureEight, Line, Path, Polyline, Sine, Spline
from mmsim.robot import ARM_BODIES, ARM_JOINTS, Robot, load_scene
from mmsim.scenario import (ActuatorWeakness, BaseHold, Disturbance, Gains, Guard, Obstacle, Sweep,
                            OdometryNoise, Push, Rates, Scenario, Start, Workspace)

MAX_SIM_DT_S = 0.005  # [s] larger physics steps are not stable with this model
DT_REL_TOL = 1e-9  # ctrl_dt / sim_dt must be within this (relative) of an integer
MIN_HORIZONTAL_SPEED = 1e-6  # the paper's virtual vehicle divides by |(p', q')|
REACH_SAMPLES = 501  # path samples at which the height and the coordination band are checked

_REQUIRED = object()  # default marker: the key must be present
_BOUNDS = {"gt": (">", operator.gt), "ge": (">=", operator.ge), "lt": ("<", operator.lt),
           "le": ("<=", operator.le)}
_TYPE_NAMES = {str: "a string", bool: "a boolean", int: "an integer", float: "a float",
               list: "an array", dict: "a table"}


@functools.lru_cache(maxsize=1)
def _arm() -> tuple[kin.ArmGeometry, kin.Shell]:
    """The arm's geometry and dextrous shell, read once from the model (compiling takes ~50 ms)."""
    geom = Robot.from_model(load_scene()).geometry
    return geom, kin.dextrous_shell(geom)


def _type_name(value: object) -> str:
    return _TYPE_NAMES.get(type(value), "a date/time")


def _got(value: object) -> str:
    """The type and value as TOML spells them, for messages: `a boolean true`, `a string 'x'`."""
    shown = str(value).lower() if isinstance(value, bool) else repr(value)
    return f"{_type_name(value)} {shown}" if not isinstance(value, (dict, list)) else _type_name(value)


class _Table:
    """One TOML table being read: typed getters that raise ScenarioError naming the dotted field."""

    def __init__(self, source: str, prefix: str, data: object, keys: Iterable[str] | None):
        self.source, self.prefix = source, prefix
        if not isinstance(data, dict):
            raise ScenarioError(source, prefix, f"must be a table, got {_type_name(data)}")
        self.data = data
        if keys is not None:
            self.allow(keys)

    def allow(self, keys: Iterable[str]) -> None:
        """Reject every key not in keys; the message lists the allowed ones."""
        allowed = sorted(keys)
        for key in self.data:
            if key not in allowed:
                self.fail(key, f"unknown key; allowed keys here: {', '.join(allowed)}")

    def field(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str, message: str) -> NoReturn:
        raise ScenarioError(self.source, self.field(key), message)

    def _absent(self, key: str, default: object) -> bool:
        """True when key is missing and has a default; raises when it is missing and required."""
        if key in self.data:
            return False
        if default is _REQUIRED:
            self.fail(key, "missing (required)")
        return True

    def _number(self, key: str, value: object, bounds: dict[str, float]) -> float:
        """A finite int or float (not a bool) within bounds {gt|ge|lt|le: limit}."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {_got(value)}")
        x = float(value)
        if not math.isfinite(x):
            self.fail(key, f"must be finite, got {x}")
        for op, limit in bounds.items():
            symbol, holds = _BOUNDS[op]
            if not holds(x, limit):
                self.fail(key, f"must be {symbol} {limit:g}, got {x}")
        return x

    def num(self, key: str, default: object = _REQUIRED, **bounds: float) -> float | None:
        """A number within bounds (keywords gt, ge, lt, le); the default (may be None) if absent."""
        return default if self._absent(key, default) else self._number(key, self.data[key], bounds)

    def vec(self, key: str, n: int, default: object = _REQUIRED, **bounds: float) -> tuple | None:
        """An array of exactly n numbers, each within bounds (as `num`)."""
        return default if self._absent(key, default) else self._vector(key, self.data[key], n, bounds)

    def _vector(self, key: str, value: object, n: int, bounds: dict[str, float]) -> tuple:
        if not isinstance(value, list):
            self.fail(key, f"must be an array of {n} numbers, got {_got(value)}")
        if len(value) != n:
            self.fail(key, f"must be an array of {n} numbers, got {len(value)}")
        return tuple(self._number(f"{key}[{i}]", v, bounds) for i, v in enumerate(value))

    def _typed(self, key: str, default: object, kind: type, what: str) -> object:
        if self._absent(key, default):
            return default
        value = self.data[key]
        if type(value) is not kind:  # exact: a bool is not an int
            self.fail(key, f"must be {what}, got {_got(value)}")
        return value

    def points(self, key: str, n: int) -> tuple[tuple, ...]:
        """A required array of points, each an array of n numbers."""
        self._absent(key, _REQUIRED)
        value = self.data[key]
        if not isinstance(value, list):
            self.fail(key, f"must be an array of [x, y, z] points, got {_type_name(value)}")
        return tuple(self._vector(f"{key}[{i}]", p, n, {}) for i, p in enumerate(value))

    def integer(self, key: str, default: object = _REQUIRED, ge: int = 0) -> int:
        value = self._typed(key, default, int, "an integer")
        if value < ge:
            self.fail(key, f"must be >= {ge}, got {value}")
        return value

    def text(self, key: str, default: object = _REQUIRED) -> str:
        return self._typed(key, default, str, "a string")

    def flag(self, key: str, default: object = _REQUIRED) -> bool:
        return self._typed(key, default, bool, "true or false")

    def choice(self, key: str, options: Iterable[str]) -> str:
        value, options = self.text(key), list(options)
        if value not in options:
            self.fail(key, f"unknown {key} {value!r}; one of: {', '.join(options)}")
        return value

    def sub(self, key: str, keys: Iterable[str] | None, required: bool = False) -> _Table:
        """A sub-table ([key]); absent and not required: an empty one (all defaults)."""
        data = {} if self._absent(key, _REQUIRED if required else {}) else self.data[key]
        return _Table(self.source, self.field(key), data, keys)

    def array(self, key: str) -> list[_Table]:
        """An array of tables ([[key]]), each as an unchecked _Table (call `allow` on it)."""
        value = [] if self._absent(key, []) else self.data[key]
        if not isinstance(value, list):
            self.fail(key, f"must be an array of tables ([[{key}]]), got {_type_name(value)}")
        return [_Table(self.source, f"{self.field(key)}[{i}]", v, None) for i, v in enumerate(value)]


# --- tables backed one-to-one by a dataclass of numbers ------------------------------------------


_T = TypeVar("_T")


def _numbers(t: _Table, cls: type[_T], nonnegative: Iterable[str] = ()) -> _T:
    """cls(**keys of t): every field a number > 0, or >= 0 for those in nonnegative."""
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    t.allow(defaults)
    return cls(**{k: t.num(k, d, **({"ge": 0.0} if k in nonnegative else {"gt": 0.0}))
                  for k, d in defaults.items()})


def _rates(t: _Table) -> Rates:
    rates = _numbers(t, Rates)
    if rates.sim_dt > MAX_SIM_DT_S:
        t.fail("sim_dt", f"must be <= {MAX_SIM_DT_S} s for a stable simulation, got {rates.sim_dt} s")
    steps = round(rates.ctrl_dt / rates.sim_dt)
    if steps < 1 or abs(steps * rates.sim_dt - rates.ctrl_dt) > DT_REL_TOL * rates.ctrl_dt:
        t.fail("ctrl_dt", f"must be a whole multiple of rates.sim_dt = {rates.sim_dt} s, "
                          f"got {rates.ctrl_dt} s")
    if rates.log_dt < rates.ctrl_dt:
        t.fail("log_dt", f"must be >= rates.ctrl_dt = {rates.ctrl_dt} s, got {rates.log_dt} s")
    return rates


def _gains(t: _Table, rates: Rates) -> Gains:
    gains = _numbers(t, Gains, nonnegative={"coordination_width"})
    if gains.R_min >= gains.R_max:
        t.fail("R_min", f"must be < gains.R_max = {gains.R_max} m, got {gains.R_min} m")
    for key in ("k_A", "k_B"):
        k = getattr(gains, key)
        if k * rates.ctrl_dt >= 1.0:
            t.fail(key, f"{key} * rates.ctrl_dt must be < 1 for a stable sampled loop, "
                        f"got {k} * {rates.ctrl_dt} = {k * rates.ctrl_dt:.3g}")
    return gains


def _workspace(t: _Table) -> Workspace:
    ws = _numbers(t, Workspace, nonnegative={"shoulder_margin"})
    shell = _arm()[1]
    where = f"outside the arm's shell [{shell.P_min:.3f}, {shell.P_max:.3f}] m"
    if not shell.P_min < ws.P_min:
        t.fail("P_min", f"{ws.P_min} m is {where}")
    if not ws.P_max < shell.P_max:
        t.fail("P_max", f"{ws.P_max} m is {where}")
    if ws.P_min >= ws.P_max:
        t.fail("P_min", f"must be < workspace.P_max = {ws.P_max} m, got {ws.P_min} m")
    return ws


def _guard(t: _Table, gains: Gains) -> Guard:
    guard = _numbers(t, Guard, nonnegative={"margin", "joint_limit_margin"})
    if guard.R_d is not None and not gains.R_min < guard.R_d < gains.R_max:
        t.fail("R_d", f"must lie in (gains.R_min, gains.R_max) = ({gains.R_min}, {gains.R_max}) m, "
                      f"got {guard.R_d} m")
    return guard


# --- the path -------------------------------------------------------------------------------------


def _circle(t: _Table) -> Arc:
    sweep = -2.0 * math.pi if t.flag("clockwise", False) else 2.0 * math.pi
    return Arc(t.vec("center", 2), t.num("radius"), math.radians(t.num("start_angle_deg", 0.0)),
               sweep, t.num("z"))


# type -> (its keys besides `type`, builder)
_PATHS: dict[str, tuple[tuple[str, ...], Callable[[_Table], Path]]] = {
    "line": (("start", "end"), lambda t: Line(t.vec("start", 3), t.vec("end", 3))),
    "arc": (("center", "radius", "start_angle_deg", "sweep_deg", "z", "z_end"),
            lambda t: Arc(t.vec("center", 2), t.num("radius"), math.radians(t.num("start_angle_deg")),
                          math.radians(t.num("sweep_deg")), t.num("z"), t.num("z_end", None))),
    "circle": (("center", "radius", "z", "start_angle_deg", "clockwise"), _circle),
    "sine": (("start", "heading_deg", "length", "amplitude", "wavelength", "z"),
             lambda t: Sine(t.vec("start", 2), math.radians(t.num("heading_deg")), t.num("length"),
                            t.num("amplitude"), t.num("wavelength"), t.num("z"))),
    "figure_eight": (("center", "half_width", "half_height", "z", "heading_deg", "start_angle_deg",
                      "laps"),
                     lambda t: FigureEight(t.vec("center", 2), t.num("half_width"),
                                           t.num("half_height"), t.num("z"),
                                           math.radians(t.num("heading_deg", 0.0)),
                                           math.radians(t.num("start_angle_deg", 0.0)),
                                           t.num("laps", 1.0))),
    "spline": (("waypoints",), lambda t: Spline(t.points("waypoints", 3))),
    "polyline": (("waypoints", "corner_radius"),
                 lambda t: Polyline(t.points("waypoints", 3), t.num("corner_radius"))),
}
# Constructor parameters whose TOML key differs.
_PATH_PARAM_KEYS = {"sweep_rad": "sweep_deg", "start_angle_rad": "start_angle_deg",
                    "heading_rad": "heading_deg", "z_start": "z"}


def _path(t: _Table) -> Path:
    kind = t.choice("type", _PATHS)
    keys, build = _PATHS[kind]
    t.allow(("type",) + keys)
    try:
        path = build(t)
    except ValueError as e:  # the constructor's message starts with its parameter's name
        message = " ".join(str(e).split())
        m = re.match(r"([A-Za-z_]\w*)(\[\d+\])?", message)
        param = m.group(1) if m else ""
        key = _PATH_PARAM_KEYS.get(param, param)
        if key not in keys:
            raise ScenarioError(t.source, t.prefix, message) from None
        t.fail(key + (m.group(2) or ""), key + message[len(param):])
    if path.min_horizontal_speed() <= MIN_HORIZONTAL_SPEED:
        raise ScenarioError(t.source, t.prefix, "the path's horizontal speed |(dx/ds, dy/ds)| "
                            "vanishes somewhere; the virtual vehicle needs it > 0")
    return path


def _height_keys(path: Path) -> list[tuple[str, float]]:
    """(TOML key, height [m]) of the keys that set the path's height, to name in a reach error."""
    if isinstance(path, Line):
        return [("start", path.start[2]), ("end", path.end[2])]
    if isinstance(path, Arc):
        return [("z", path.z_start), ("z_end", path.z_end)]
    if isinstance(path, (Spline, Polyline)):
        return [(f"waypoints[{i}]", p[2]) for i, p in enumerate(path.waypoints)]
    return [("z", path.z)]


def _check_reach(t_path: _Table, t_gains: _Table, path: Path, ws: Workspace, gains: Gains) -> None:
    """The arm reaches every path height, and [R_min, R_max] fits the projected bounds there."""
    geom = _arm()[0]
    z_s = geom.shoulder_height_m
    r_sing = kin.shoulder_singularity_radius(geom, ws.shoulder_margin)
    z = path.sample(REACH_SAMPLES)[:, 2]
    bounds = np.empty((len(z), 2))
    for i, zi in enumerate(z):
        try:
            bounds[i] = kin.projected_bounds(ws.P_min, ws.P_max, zi - z_s, r_sing)
        except ValueError:
            worst = z[np.argmax(np.abs(z - z_s))]
            key = min(_height_keys(path), key=lambda kz: abs(kz[1] - worst))[0]
            reach = math.sqrt(ws.P_max ** 2 - r_sing ** 2)
            t_path.fail(key, f"height {worst:.3f} m is out of the arm's reach: with workspace.P_max = "
                             f"{ws.P_max} m the wrist reaches heights ({z_s - reach:.3f}, "
                             f"{z_s + reach:.3f}) m (shoulder at {z_s:.3f} m)")
    i_hi, i_lo = int(np.argmin(bounds[:, 1])), int(np.argmax(bounds[:, 0]))
    if gains.R_max > bounds[i_hi, 1]:
        t_gains.fail("R_max", f"{gains.R_max} m exceeds the largest horizontal reach "
                              f"{bounds[i_hi, 1]:.3f} m at path height {z[i_hi]:.3f} m "
                              f"(shoulder at {z_s:.3f} m)")
    if gains.R_min < bounds[i_lo, 0]:
        t_gains.fail("R_min", f"{gains.R_min} m is below the smallest horizontal reach "
                              f"{bounds[i_lo, 0]:.3f} m at path height {z[i_lo]:.3f} m "
                              f"(shoulder at {z_s:.3f} m)")


# --- start, disturbances, obstacles ---------------------------------------------------------------


def _pose(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """(x, y, yaw_deg) -> (x, y, yaw_rad)."""
    return (v[0], v[1], math.radians(v[2]))


def _start(t: _Table, path: Path) -> Start:
    geom = _arm()[0]
    arm_deg = t.vec("arm_deg", 6, None)
    if arm_deg is not None:
        for i, (name, a) in enumerate(zip(ARM_JOINTS, arm_deg)):
            lo, hi = math.degrees(geom.q_min[i]), math.degrees(geom.q_max[i])
            if not lo <= a <= hi:
                t.fail(f"arm_deg[{i}]", f"{name} = {a} deg is outside its limits [{lo:.1f}, {hi:.1f}] deg")
    s_A = t.num("s_A", 0.0, ge=0.0)
    if s_A > path.s_end:
        t.fail("s_A", f"must be in [0, s_end = {path.s_end:.4g}] of the path, got {s_A}")
    return Start(base_pose=_pose(t.vec("base", 3, (0.0, 0.0, 0.0))),
                 arm_q=None if arm_deg is None else tuple(math.radians(a) for a in arm_deg),
                 base_reference=t.vec("base_reference", 2, None), s_A=s_A)


_DISTURBANCES: dict[str, tuple[tuple[str, ...], Callable]] = {
    "base_hold": ((), lambda t, w: BaseHold(*w)),
    "push": (("body", "force"),
             lambda t, w: Push(*w, body=t.choice("body", ("base",) + ARM_BODIES), force=t.vec("force", 3))),
    "odometry_noise": (("sigma_xy", "sigma_yaw_deg", "bias"),
                       lambda t, w: OdometryNoise(*w, sigma_xy=t.num("sigma_xy", 0.0, ge=0.0),
                                                  sigma_yaw=math.radians(t.num("sigma_yaw_deg", 0.0, ge=0.0)),
                                                  bias=_pose(t.vec("bias", 3, (0.0, 0.0, 0.0))))),
    "actuator_weakness": (("joint", "fraction"),
                          lambda t, w: ActuatorWeakness(*w, joint=t.choice("joint", ("base",) + ARM_JOINTS),
                                                        fraction=t.num("fraction", ge=0.0, le=1.0))),
}


def _disturbance(t: _Table) -> Disturbance:
    kind = t.choice("type", _DISTURBANCES)
    keys, build = _DISTURBANCES[kind]
    t.allow(("type", "start", "end") + keys)
    start, end = t.num("start", ge=0.0), t.num("end")
    if end <= start:
        t.fail("end", f"must be > start = {start} s, got {end} s")
    return build(t, (start, end))


def _obstacles(tables: list[_Table]) -> tuple[Obstacle, ...]:
    seen: dict[str, str] = {}
    out = []
    for i, t in enumerate(tables):
        t.allow(("name", "center", "half_size", "yaw_deg", "start", "end"))
        name = t.text("name", f"obstacle_{i}")
        if not name:
            t.fail("name", "must not be empty")
        if name in seen:
            t.fail("name", f"duplicate obstacle name {name!r} (also {seen[name]})")
        seen[name] = t.prefix
        start, end = t.num("start", 0.0, ge=0.0), t.num("end", math.inf)
        if end <= start:
            t.fail("end", f"must be > start = {start} s, got {end} s")
        out.append(Obstacle(name=name, pos=t.vec("center", 3), size=t.vec("half_size", 3, gt=0.0),
                            yaw=math.radians(t.num("yaw_deg", 0.0)), start=start, end=end))
    return tuple(out)


def _sweep(t: _Table) -> Sweep:
    t.allow(("base_offset_xy", "base_offset_yaw_deg", "disturbance_shift", "disturbance_duration_scale",
             "disturbance_magnitude_scale"))
    scales = {}
    for key in ("disturbance_duration_scale", "disturbance_magnitude_scale"):
        lo, hi = t.vec(key, 2, (1.0, 1.0), ge=0.0)
        if lo > hi:
            t.fail(key, f"must be [lo, hi] with lo <= hi, got [{lo}, {hi}]")
        scales[key] = (lo, hi)
    return Sweep(base_offset_xy=t.num("base_offset_xy", 0.0, ge=0.0),
                 base_offset_yaw=math.radians(t.num("base_offset_yaw_deg", 0.0, ge=0.0)),
                 disturbance_shift=t.num("disturbance_shift", 0.0, ge=0.0), **scales)


# --- entry points ---------------------------------------------------------------------------------

_TOP_KEYS = ("name", "description", "duration", "seed", "completion_tolerance", "rates", "path",
             "start", "gains", "workspace", "guard", "disturbances", "obstacles", "sweep")


def parse_scenario(text: str, source: str) -> Scenario:
    """A Scenario from TOML text; source names the file in error messages and in Scenario.source."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(source, "", f"invalid TOML: {' '.join(str(e).split())}") from None
    top = _Table(source, "", data, _TOP_KEYS)
    defaults = {f.name: f.default for f in dataclasses.fields(Scenario)}
    name = top.text("name", FilePath(source).stem)
    description = top.text("description", "")
    duration = top.num("duration", defaults["duration"], gt=0.0)
    seed = top.integer("seed", defaults["seed"], ge=0)
    tolerance = top.num("completion_tolerance", defaults["completion_tolerance"], gt=0.0)
    rates = _rates(top.sub("rates", None))
    t_gains = top.sub("gains", None)
    gains = _gains(t_gains, rates)
    workspace = _workspace(top.sub("workspace", None))
    guard = _guard(top.sub("guard", None), gains)
    t_path = top.sub("path", None, required=True)
    path = _path(t_path)
    _check_reach(t_path, t_gains, path, workspace, gains)
    start = _start(top.sub("start", ("base", "arm_deg", "base_reference", "s_A")), path)
    disturbances = tuple(_disturbance(t) for t in top.array("disturbances"))
    obstacles = _obstacles(top.array("obstacles"))
    return Scenario(name=name, source=source, path=path, duration=duration, seed=seed,
                    description=description, start=start, gains=gains, workspace=workspace,
                    rates=rates, guard=guard, disturbances=disturbances, obstacles=obstacles,
                    completion_tolerance=tolerance, sweep=_sweep(top.sub("sweep", None)))


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario file; every problem raises ScenarioError naming file and field."""
    source = os.fspath(path)
    try:
        raw = FilePath(source).read_bytes()
    except FileNotFoundError:
        raise ScenarioError(source, "", "file not found") from None
    except IsADirectoryError:
        raise ScenarioError(source, "", "is a directory, not a scenario file") from None
    except OSError as e:
        raise ScenarioError(source, "", f"cannot read the file: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(source, "", f"not UTF-8 text (byte {e.start})") from None
    return parse_scenario(text, source)


def with_overrides(scenario: Scenario, duration: float | None = None, seed: int | None = None) -> Scenario:
    """The scenario with the command line's --duration [s] and --seed, where given."""
    changes: dict[str, object] = {}
    if duration is not None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ScenarioError(scenario.source, "duration", f"override must be > 0, got {duration}")
        changes["duration"] = float(duration)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError(scenario.source, "seed", f"override must be an integer >= 0, got {seed!r}")
        changes["seed"] = seed
    return dataclasses.replace(scenario, **changes)
