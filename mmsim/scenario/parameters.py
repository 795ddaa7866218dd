"""The controller and task parameters a sweep can draw, and a scenario with drawn values put in.

`[sweep.gains]` draws the paper's gains and speeds by their names and the coordination band by its centre
and width; `[sweep]` draws the control period `ctrl_dt` and the path's scale `path_scale`; `[sweep.tool]`
draws a tool task's orientation gain `k_O`
(scenarios/README.md). `with_parameters` is pure: whether the result is a scenario the loader accepts is
`mmsim.scenario.loader.check_values` and `mmsim.scenario.feasibility.check_scenario`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from mmsim.paths import Scaled
from mmsim.paths.tool import ToolPath
from mmsim.scenario.toml_table import Table
from mmsim.scenario.types import Scenario

# Name -> unit. The band [R_min, R_max] is drawn as R_center = (R_min + R_max) / 2 and R_width = R_max - R_min:
# any positive width keeps it ordered, and the guard's default separation R_d (the centre) is a drawn value.
SWEPT_GAINS = {"gamma": "1/s", "k_B": "1/s", "k_A": "1/s", "alpha_A": "1/m", "alpha_B": "1/m", "mu_A": "1/m",
               "mu_B": "", "v_A0": "m/s", "v_B0": "m/s", "R_center": "m", "R_width": "m"}
# Every parameter in the order a Trial lists them. A parameter's position names its random stream
# (mmsim.scenario.trials.draw_trials): append new ones at the end, never reorder.
SWEPT = {**SWEPT_GAINS, "ctrl_dt": "s", "path_scale": "", "k_O": "1/s"}  # k_O: a tool task's ([sweep.tool])
STEPS_REL_TOL = 1e-9  # a range's end within this (relative) of a whole multiple of sim_dt counts as one
_MAX_STEPS = 1e300  # steps counted beyond this are counted as this (a float's range ends near 1.8e308)


def control_steps(lo: float, hi: float, sim_dt: float) -> tuple[int, int]:
    """(n_lo, n_hi): the physics steps per tick n >= 1 with n sim_dt in [lo, hi] [s]; empty when n_lo > n_hi."""
    n_lo = max(1, math.ceil(min(_MAX_STEPS, lo / sim_dt * (1.0 - STEPS_REL_TOL))))
    return n_lo, math.floor(min(_MAX_STEPS, hi / sim_dt * (1.0 + STEPS_REL_TOL)))


def _range(t: Table, key: str) -> tuple[float, float] | None:
    """An optional [lo, hi] with 0 < lo <= hi (each end > 0, as the loader takes every [gains] number)."""
    value = t.vec(key, 2, None, gt=0.0)
    if value is not None and value[0] > value[1]:
        t.fail(key, f"must be [lo, hi] with lo <= hi, got [{value[0]}, {value[1]}]")
    return value


def read_ranges(t: Table, sim_dt: float, has_tool: bool = False) -> tuple[tuple[str, float, float], ...]:
    """(name, lo, hi) of the [sweep.gains] ranges, [sweep]'s ctrl_dt and path_scale and [sweep.tool]'s k_O
    (t: the [sweep] table), in SWEPT's order. sim_dt [s]: the file's physics step, which ctrl_dt's range must
    hold a multiple of; has_tool: the file has a [tool] table (without one there is no k_O to draw)."""
    g = t.sub("gains", None)
    for key in sorted(set(g.data) & {"R_min", "R_max"}):
        g.fail(key, "the band is swept by its centre and width: R_center = [lo, hi] ((R_min + R_max) / 2, m) "
                    "and R_width = [lo, hi] (R_max - R_min, m)")
    g.allow(SWEPT_GAINS)
    ranges = {key: _range(g, key) for key in SWEPT_GAINS}
    ranges.update(ctrl_dt=_range(t, "ctrl_dt"), path_scale=_range(t, "path_scale"))
    tool = t.sub("tool", None)
    tool.allow(("k_O",))
    ranges["k_O"] = _range(tool, "k_O")
    if ranges["k_O"] is not None and not has_tool:
        tool.fail("k_O", "the scenario has no [tool] table: there is no orientation gain to draw")
    if ranges["ctrl_dt"] is not None:
        n_lo, n_hi = control_steps(*ranges["ctrl_dt"], sim_dt)
        if n_lo > n_hi:
            lo, hi = ranges["ctrl_dt"]
            t.fail("ctrl_dt", f"[{lo}, {hi}] s holds no whole multiple of rates.sim_dt = {sim_dt} s (the control "
                              "period is drawn among those)")
    return tuple((key, *ranges[key]) for key in SWEPT if ranges[key] is not None)


def with_parameters(scenario: Scenario, values: Mapping[str, float]) -> Scenario:
    """The scenario with the drawn values (names of SWEPT) in place of its own.

    R_center or R_width alone keeps the file's other one. ctrl_dt [s] is taken as given (a whole multiple of
    sim_dt when drawn), and log_dt rises to it where it would be shorter (a sweep records nothing).
    path_scale scales the path about its start, horizontally (`mmsim.paths.Scaled`); the start state, the
    obstacles and the heights stay as they are. With a tool task it is the tool point's path that is scaled
    (its orientation then follows the scaled path where it follows the path at all), and the wrist centre's
    path is the new task's, for the coordination and the orientation law alike. k_O [1/s] is the tool task's
    orientation gain (KeyError without a tool task).
    """
    unknown = set(values) - set(SWEPT)
    if unknown:
        raise KeyError(f"not a swept parameter: {', '.join(sorted(unknown))}; the parameters: {', '.join(SWEPT)}")
    g = scenario.gains
    gains = {k: v for k, v in values.items() if k in SWEPT_GAINS and not k.startswith("R_")}
    if "R_center" in values or "R_width" in values:
        centre = values.get("R_center", 0.5 * (g.R_min + g.R_max))
        half = 0.5 * values.get("R_width", g.R_max - g.R_min)
        gains.update(R_min=centre - half, R_max=centre + half)
    rates = scenario.rates
    if "ctrl_dt" in values:
        dt = values["ctrl_dt"]
        rates = dataclasses.replace(rates, ctrl_dt=dt, log_dt=max(rates.log_dt, dt))
    path, tool = scenario.path, scenario.tool
    if "path_scale" in values:
        if tool is None:
            path = Scaled(path, values["path_scale"])
        else:
            tp = tool.path
            path = ToolPath(Scaled(tp.tool, values["path_scale"]), tp.orientation, tp.offset)
            tool = dataclasses.replace(tool, path=path)
    if "k_O" in values:
        if tool is None:
            raise KeyError("k_O: the scenario has no tool task")
        tool = dataclasses.replace(tool, k_O=values["k_O"])
    return dataclasses.replace(scenario, gains=dataclasses.replace(g, **gains), rates=rates, path=path, tool=tool)
