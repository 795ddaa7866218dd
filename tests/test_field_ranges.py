"""Every number a scenario file accepts stays finite in the run; every one it does not accept is exit 2 with one
line naming the file and the field.

The accepted ranges are written here from scenarios/README.md (not read from the loader): a value drawn
across a field's whole accepted range either runs (no traceback, no fault at t = 0) or, where another field's
check depends on it (a calibration, the guard's margin), is refused with one line naming the file and a
field; a value beyond the range is refused naming that very field.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmsim.errors import ScenarioError
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.sim.runner import Runner

PATH = '[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [4.55, -0.15, 0.95]\n'
TICKS_S = 0.03  # three control periods: enough for anything derived at t = 0 to have been used
HUGE = 1e300
# (table, key, lowest accepted, highest accepted, whether the highest is the field's own bound: above it the
# loader names this field)
FIELDS = [
    ("", "duration", 1e-300, 1e8, True),
    ("", "completion_tolerance", 1e-300, 3.99, True),  # shorter than the path (4 m): longer, it is done at t = 0
    ("", "on_path_tolerance", 1e-300, HUGE, False),
    ("", "stall_timeout", 1e-300, 1e8, True),
    ("rates", "sim_dt", 1e-5, 0.005, True),
    ("rates", "log_dt", 0.01, 1e8, True),
    ("gains", "v_A0", 1e-300, 1.0, True),
    ("gains", "v_B0", 1e-300, 1.0, True),
    ("gains", "alpha_A", 1e-300, 18000.0, False),  # e^(alpha_A v_A0 / k_A) <= e^700 at the defaults
    ("gains", "alpha_B", 1e-300, 9000.0, False),
    ("gains", "gamma", 5e-4, HUGE, False),
    ("gains", "k_A", 5e-4, 99.99, True),  # k_A ctrl_dt < 1; below, c_A overflows
    ("gains", "k_B", 1e-300, 99.99, True),
    ("gains", "mu_A", 1e-300, 1555.0, True),  # mu_A R_min <= 700 at R_min = 0.45
    ("gains", "mu_B", 1e-300, 700.0, True),
    ("gains", "c_A", 1e-300, 1e6, True),
    ("gains", "c_B", 1e-300, 1e6, True),
    ("gains", "coordination_width", 0.0, HUGE, False),
    ("guard", "kappa", 1e-300, 99.99, True),
    ("guard", "margin", 0.0011, 0.2099, True),  # the loader's minimum with the robot's loads; half the band
    ("guard", "phi_width", 1e-300, HUGE, False),
    ("guard", "phi_max", 1e-300, 10.0, True),
    ("guard", "joint_limit_margin", 0.0, math.pi, True),
    ("workspace", "shoulder_margin", 0.0, 0.1, False),
    ("start", "s_A", 0.0, 4.0, True),
]
# Fields of the path and of the tables of arrays: (name, the file with the value as {v}, lowest, highest drawn,
# a value beyond the field's own range).
SHAPED = [
    ("path.radius", '[path]\ntype = "arc"\ncenter = [0.55, 0.5]\nradius = {v}\nstart_angle_deg = -90\nsweep_deg = 30\nz = 0.95\n',
     1e-6, 10.0, 2e5),
    ("path.wavelength", '[path]\ntype = "sine"\nstart = [0.55, -0.15]\nheading_deg = 0\nlength = 2\namplitude = 0.05\n'
                        'wavelength = {v}\nz = 0.95\n', 1e-6, 1e5, 2e5),
    ("path.amplitude", '[path]\ntype = "sine"\nstart = [0.55, -0.15]\nheading_deg = 0\nlength = 2\namplitude = {v}\n'
                       'wavelength = 1\nz = 0.95\n', 0.0, 1e5, 2e5),
    ("path.laps", '[path]\ntype = "figure_eight"\ncenter = [0.6, -0.15]\nhalf_width = 1.0\nhalf_height = 0.5\n'
                  'z = 0.95\nlaps = {v}\n', 1e-300, 100.0, 1000.0),
    ("path.corner_radius", '[path]\ntype = "polyline"\ncorner_radius = {v}\nwaypoints = [[0.55, -0.15, 0.95], '
                           '[2.55, -0.15, 0.95], [2.55, 1.85, 0.95]]\n', 1e-6, 1.9, 2e5),
    ("workspace.P_min", PATH + "[workspace]\nP_min = {v}\n", 0.347, 0.83, 0.9),
    ("disturbances[0].force", PATH + "[[disturbances]]\ntype = 'push'\nstart = 0.0\nend = 1.0\nbody = 'link6'\n"
                                     "force = [0.0, 0.0, {v}]\n", 0.0, 1e4, 2e4),
    ("disturbances[0].sigma_xy", PATH + "[[disturbances]]\ntype = 'odometry_noise'\nstart = 0.0\nend = 1.0\n"
                                        "sigma_xy = {v}\n", 0.0, 1e3, 2e3),
    ("sweep.base_offset_xy", PATH + "[sweep]\nbase_offset_xy = {v}\n", 0.0, 1e4, 2e4),
    ("sweep.disturbance_shift", PATH + "[sweep]\ndisturbance_shift = {v}\n", 0.0, 1e8, 2e8),
    ("disturbances[0].bias", PATH + "[[disturbances]]\ntype = 'odometry_noise'\nstart = 0.0\nend = 1.0\n"
                                    "bias = [{v}, 0.0, 0.0]\n", 0.0, 1e3, 2e3),
    ("rates.ctrl_dt", PATH + "[rates]\nsim_dt = 1e-5\nctrl_dt = {v}\n", 1e-5, 0.1, 0.2),  # up to 10 000 steps a period
]
# Angles are directions: any finite number of degrees is accepted and means its direction.
ANGLES = [("start", "base", "[0.0, 0.0, {v}]"), ("obstacle", "yaw_deg", "{v}"), ("noise", "bias", "[0.0, 0.0, {v}]")]


def _text(table: str, key: str, value) -> str:
    body = f"{key} = {value!r}\n" if not isinstance(value, str) else f"{key} = {value}\n"
    if table == "":
        return body + PATH
    if table == "obstacle":
        return PATH + f"[[obstacles]]\nname = 'crate'\ncenter = [3.0, 3.0, 0.3]\nhalf_size = [0.2, 0.2, 0.2]\n{body}"
    if table == "noise":
        return PATH + f"[[disturbances]]\ntype = 'odometry_noise'\nstart = 0.0\nend = 1.0\n{body}"
    return PATH + f"[{table}]\n{body}"


def _run_or_refuse(tmp_path, text: str) -> None:
    path = tmp_path / "drawn.toml"
    path.write_text(text)
    try:
        scenario = load_scenario(path)
    except ScenarioError as err:
        line = str(err)
        assert "\n" not in line and line.startswith(f"{path}: ") and line.split(": ")[1].count(".") <= 2, line
        return
    scenario = with_overrides(scenario, duration=max(min(scenario.duration, TICKS_S), scenario.rates.ctrl_dt))
    result = Runner(scenario).run()
    assert result.verdict.status != "fault", result.verdict  # nothing derived from the value is non-finite
    assert math.isfinite(result.min_distance)
    json.dumps(result.summary(), allow_nan=False)  # and nothing in the summary
    for name, values in result.telemetry.items():  # nor in the records
        assert np.all(np.isfinite(values)), name
    assert math.isnan(result.completed_at), result.verdict  # a 4 m path is not done in a few ticks


def _value(lo: float, hi: float, u: float) -> float:
    """u in [0, 1] across [lo, hi]: evenly in the logarithm for a positive range, else evenly."""
    if u in (0.0, 1.0):
        return hi if u else lo
    if lo > 0.0:
        return min(hi, math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
    return lo + (hi - lo) * u


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(field=st.sampled_from(FIELDS), u=st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)))
def test_a_value_across_the_accepted_range_runs_or_names_its_field(tmp_path, field, u):
    table, key, lo, hi, _ = field
    _run_or_refuse(tmp_path, _text(table, key, _value(lo, hi, u)))


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(field=st.sampled_from(SHAPED), u=st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)))
def test_a_shaped_value_across_its_accepted_range_runs_or_names_its_field(tmp_path, field, u):
    _, form, lo, hi, _ = field
    _run_or_refuse(tmp_path, form.format(v=repr(_value(lo, hi, u))))


@pytest.mark.parametrize("field", SHAPED, ids=[f[0] for f in SHAPED])
def test_a_shaped_value_beyond_its_range_is_refused_naming_it(tmp_path, field):
    name, form, _, _, beyond = field
    path = tmp_path / "out.toml"
    path.write_text(form.format(v=repr(beyond)))
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert f": {name}" in str(err.value), str(err.value)


@settings(max_examples=12, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(angle=st.sampled_from(ANGLES), deg=st.one_of(st.sampled_from([1e12, -1e300, 540.0]), st.floats(-1e15, 1e15)))
def test_any_angle_is_a_direction(tmp_path, angle, deg):
    table, key, form = angle
    _run_or_refuse(tmp_path, _text(table, key, form.format(v=repr(deg))))


@pytest.mark.parametrize("field", [f for f in FIELDS if f[4]], ids=lambda f: f"{f[0]}.{f[1]}".strip("."))
def test_a_value_beyond_the_accepted_range_is_refused_naming_the_field(tmp_path, field):
    table, key, lo, hi, _ = field
    beyond = [hi * 1.01 + 1e-9] + ([0.0] if lo == 1e-300 else [])
    for value in beyond:
        path = tmp_path / "out.toml"
        path.write_text(_text(table, key, value))
        with pytest.raises(ScenarioError) as err:
            load_scenario(path)
        dotted = f"{table}.{key}" if table else key
        assert f": {dotted}: " in str(err.value), (value, str(err.value))


TRACEBACKS_BEFORE = {  # the examples the issue found (each a traceback or a fault at t = 0 before)
    "mu_B above 709.8": ("gains.mu_B", PATH + "[gains]\nmu_B = 710.0\n"),
    "a sine of wavelength 1e-308": ("path.wavelength", '[path]\ntype = "sine"\nstart = [0.55, -0.15]\nheading_deg = 0\n'
                                                       'length = 3\namplitude = 0.1\nwavelength = 1e-308\nz = 0.95\n'),
    "an integer too large for a float": ("gains.k_B", PATH + "[gains]\nk_B = 1" + "0" * 400 + "\n"),
    "an integer of 5000 digits": ("", PATH + "[gains]\nk_B = 1" + "0" * 5000 + "\n"),
    "a path 170 km long": ("path.sweep_deg", '[path]\ntype = "arc"\ncenter = [0.55, 1.0]\nradius = 1.0\n'
                                             'start_angle_deg = 0\nsweep_deg = 1e7\nz = 0.95\n'),
    "a push of 1e13 N": ("disturbances[0].force", PATH + "[[disturbances]]\ntype = 'push'\nstart = 1\nend = 2\n"
                                                         "body = 'link6'\nforce = [1e13, 0, 0]\n"),
    "1000 physics steps a millisecond": ("rates.ctrl_dt", PATH + "[rates]\nsim_dt = 1e-5\nctrl_dt = 0.2\n"),
    "an obstacle named like the floor": ("obstacles[0].name", PATH + "[[obstacles]]\nname = 'floor'\n"
                                                                     "center = [3, 3, 0.3]\nhalf_size = [0.2, 0.2, 0.2]\n"),
    "an obstacle named like a link's collision geom": ("obstacles[0].name", PATH + "[[obstacles]]\nname = 'link5_collision'\n"
                                                       "center = [3, 3, 0.3]\nhalf_size = [0.2, 0.2, 0.2]\n"),
}


@pytest.mark.parametrize("case", TRACEBACKS_BEFORE)
def test_the_issues_cases_are_exit_2_naming_the_field(tmp_path, case, capsys):
    from mmsim.cli import main

    field, text = TRACEBACKS_BEFORE[case]
    path = tmp_path / "case.toml"
    path.write_text(text)
    assert main(["run", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mmsim: {path}: {field}") and "Traceback" not in err, err


def test_a_start_yaw_of_a_trillion_degrees_is_that_direction(tmp_path):
    path = tmp_path / "yaw.toml"
    path.write_text("[start]\nbase = [0.0, 0.0, 1e12]\n" + PATH)
    sc = load_scenario(path)
    assert sc.start.base_pose[2] == pytest.approx(math.radians(math.remainder(1e12, 360.0)), abs=1e-12)
    result = Runner(with_overrides(sc, duration=TICKS_S)).run()
    assert result.verdict.status != "fault"


@pytest.mark.parametrize("joint, deg", [(1, -45.0), (2, 45.0), (4, 100.0), (4, -100.0)])
def test_a_start_at_the_documented_joint_limits_is_accepted(tmp_path, joint, deg):
    arm = [0.0, 10.0, -170.0, 0.0, -20.0, 0.0]
    arm[joint] = deg
    if joint == 1:
        arm[2] = -150.0  # a start inside the workspace with j2 at its lower limit
    if joint == 2:
        arm[1] = 120.0
    path = tmp_path / "limits.toml"
    path.write_text(f"[start]\narm_deg = {arm}\n" + PATH)
    try:
        sc = load_scenario(path)
    except ScenarioError as err:  # the start's wrist may be outside the workspace there; never the joint limit
        assert "outside its limits" not in str(err), err
        return
    assert Runner(with_overrides(sc, duration=TICKS_S)).run().verdict.status != "fault"
