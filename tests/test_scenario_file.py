"""Tests for mmsim.scenario_file: a full file into the dataclasses, every rejection names its field, the
shipped scenarios and the README's example load, and the README documents the dataclasses' defaults."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from mmsim.errors import ScenarioError
from mmsim.paths import Arc, FigureEight, Line, Polyline, Sine, Spline
from mmsim.scenario.types import (ActuatorWeakness, BaseHold, Gains, Guard, Obstacle, OdometryNoise, Printed,
                            Push, Rates, Scenario, Start, Workspace)
from mmsim.scenario.loader import load_scenario, parse_scenario, with_overrides

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "scenarios" / "README.md"

FULL = """
name = "full"
description = "every key"
duration = 25
seed = 3
completion_tolerance = 0.02

[rates]
sim_dt = 0.002
ctrl_dt = 0.01
log_dt = 0.05

[path]
type = "arc"
center = [1.0, 2.0]
radius = 1.5
start_angle_deg = 90
sweep_deg = -120.0
z = 1.1
z_end = 1.2

[start]
base = [0.5, -0.5, 30.0]
arm_deg = [10, 20, -150, 0, -20, 5]
base_reference = [0.2, -0.4]
s_A = 0.5

[gains]
v_A0 = 0.1
v_B0 = 0.2
alpha_A = 1.5
alpha_B = 2.5
gamma = 1.2
k_A = 5
k_B = 3.0
mu_A = 15.0
mu_B = 3.0
R_min = 0.44
R_max = 0.6
c_A = 1.1
c_B = 1.2
coordination_width = 0.0

[workspace]
P_min = 0.4
P_max = 0.83
shoulder_margin = 0.04

[guard]
kappa = 4.0
margin = 0.02
R_d = 0.5
phi_width = 0.2
phi_max = 1.0
joint_limit_margin = 0.05

[[disturbances]]
type = "base_hold"
start = 1
end = 2

[[disturbances]]
type = "push"
start = 3.0
end = 3.5
body = "link2"
force = [1, -2, 3]

[[disturbances]]
type = "odometry_noise"
start = 0
end = 10
sigma_xy = 0.01
sigma_yaw_deg = 1.0
bias = [0.1, 0.2, 2.0]

[[disturbances]]
type = "actuator_weakness"
start = 4
end = 6
joint = "base"
fraction = 0.25

[[obstacles]]
name = "box"
center = [3, 3, 0.5]
half_size = [0.2, 0.3, 0.5]
yaw_deg = 45

[[obstacles]]
center = [-3, 0, 0.5]
half_size = [0.5, 0.5, 0.5]
"""


def test_full_file_into_dataclasses(tmp_path):
    file = tmp_path / "full.toml"
    file.write_text(FULL)
    sc = load_scenario(file)
    rad = math.radians
    assert sc == Scenario(
        name="full", source=str(file), description="every key", duration=25.0, seed=3,
        completion_tolerance=0.02,
        rates=Rates(sim_dt=0.002, ctrl_dt=0.01, log_dt=0.05),
        path=Arc((1.0, 2.0), 1.5, rad(90.0), rad(-120.0), 1.1, 1.2),
        start=Start(base_pose=(0.5, -0.5, rad(30.0)), arm_q=tuple(map(rad, (10, 20, -150, 0, -20, 5))),
                    base_reference=(0.2, -0.4), s_A=0.5),
        gains=Gains(v_A0=0.1, v_B0=0.2, alpha_A=1.5, alpha_B=2.5, gamma=1.2, k_A=5.0, k_B=3.0, mu_A=15.0,
                    mu_B=3.0, R_min=0.44, R_max=0.6, c_A=1.1, c_B=1.2, coordination_width=0.0),
        workspace=Workspace(P_min=0.4, P_max=0.83, shoulder_margin=0.04),
        guard=Guard(kappa=4.0, margin=0.02, R_d=0.5, phi_width=0.2, phi_max=1.0, joint_limit_margin=0.05),
        disturbances=(BaseHold(1.0, 2.0), Push(3.0, 3.5, "link2", (1.0, -2.0, 3.0)),
                      OdometryNoise(0.0, 10.0, 0.01, rad(1.0), (0.1, 0.2, rad(2.0))),
                      ActuatorWeakness(4.0, 6.0, "base", 0.25)),
        obstacles=(Obstacle("box", (3.0, 3.0, 0.5), (0.2, 0.3, 0.5), rad(45.0)),
                   Obstacle("obstacle_1", (-3.0, 0.0, 0.5), (0.5, 0.5, 0.5), 0.0)),
    )
    assert all(type(x) is float for x in (sc.duration, sc.gains.k_A, sc.path.radius))


def test_minimal_file_gets_every_default():
    sc = parse_scenario('[path]\ntype = "line"\nstart = [1, 0, 1.1]\nend = [3, 0, 1.1]\n', "dir/min.toml")
    fields = {f.name: f.default for f in dataclasses.fields(Scenario)
              if f.default is not dataclasses.MISSING}
    assert sc == Scenario(name="min", source="dir/min.toml", path=Line((1, 0, 1.1), (3, 0, 1.1)), **fields)


PATH_CASES = {
    "line": ('type = "line"\nstart = [0, 0, 1]\nend = [2, 1, 1.2]', Line((0, 0, 1), (2, 1, 1.2))),
    "arc_flat": ('type = "arc"\ncenter = [0, 0]\nradius = 1\nstart_angle_deg = 0\nsweep_deg = 90\nz = 1',
                 Arc((0, 0), 1, 0.0, math.pi / 2, 1.0)),
    "circle_default": ('type = "circle"\ncenter = [1, 1]\nradius = 0.5\nz = 1.2',
                       Arc((1, 1), 0.5, 0.0, 2 * math.pi, 1.2)),
    "circle_clockwise": ('type = "circle"\ncenter = [1, 1]\nradius = 0.5\nz = 1.2\nstart_angle_deg = 180\n'
                         'clockwise = true', Arc((1, 1), 0.5, math.pi, -2 * math.pi, 1.2)),
    "sine": ('type = "sine"\nstart = [0, 0]\nheading_deg = 90\nlength = 3\namplitude = 0.2\n'
             'wavelength = 1\nz = 1', Sine((0, 0), math.pi / 2, 3, 0.2, 1, 1)),
    "figure_eight_defaults": ('type = "figure_eight"\ncenter = [0, 0]\nhalf_width = 1.5\nhalf_height = 1\n'
                              'z = 1.1', FigureEight((0, 0), 1.5, 1, 1.1)),
    "figure_eight_all": ('type = "figure_eight"\ncenter = [0, 0]\nhalf_width = 1.5\nhalf_height = 1\n'
                         'z = 1.1\nheading_deg = 30\nstart_angle_deg = 45\nlaps = 2',
                         FigureEight((0, 0), 1.5, 1, 1.1, math.radians(30), math.radians(45), 2)),
    "spline": ('type = "spline"\nwaypoints = [[0, 0, 1], [1, 1, 1.1], [2, 0, 1]]',
               Spline(((0, 0, 1), (1, 1, 1.1), (2, 0, 1)))),
    "polyline": ('type = "polyline"\nwaypoints = [[0, 0, 1], [2, 0, 1], [2, 2, 1]]\ncorner_radius = 0.5',
                 Polyline(((0, 0, 1), (2, 0, 1), (2, 2, 1)), 0.5)),
}


@pytest.mark.parametrize("table, expected", PATH_CASES.values(), ids=PATH_CASES.keys())
def test_path_types(table, expected):
    assert parse_scenario(f"[path]\n{table}\n", "p.toml").path == expected


# A valid file in sections; each rejection case replaces or adds sections.
BASE = {
    "top": 'name = "case"\nduration = 20.0\n',
    "rates": "[rates]\nsim_dt = 0.001\nctrl_dt = 0.01\n",
    "path": '[path]\ntype = "line"\nstart = [1.0, 0.0, 1.1]\nend = [3.0, 0.0, 1.1]\n',
    "start": "[start]\nbase = [0, 0, 0]\n",
    "gains": "[gains]\nk_A = 4.0\n",
    "workspace": "[workspace]\nP_min = 0.42\nP_max = 0.84\n",
    "guard": "[guard]\nkappa = 5.0\n",
    "disturbances": '[[disturbances]]\ntype = "base_hold"\nstart = 1.0\nend = 2.0\n',
    "obstacles": '[[obstacles]]\nname = "a"\ncenter = [5, 5, 0.5]\nhalf_size = [0.2, 0.2, 0.5]\n',
}
LINE = '[path]\ntype = "line"\nstart = [1.0, 0.0, {}]\nend = [3.0, 0.0, {}]\n'
PUSH = '[[disturbances]]\ntype = "push"\nstart = 1.0\nend = 2.0\nbody = "{}"\nforce = [0, 1, 0]\n'

# id: (sections to replace, expected field, a fragment of the message)
REJECTIONS = {
    "toml_syntax": ({"top": 'name = "unterminated\n'}, "", "line 1"),
    "unknown_top_key": ({"top": "durration = 3\n"}, "durration", "allowed keys here: check, completion_tolerance"),
    "unknown_rates_key": ({"rates": "[rates]\nsim_step = 0.001\n"}, "rates.sim_step",
                          "ctrl_dt, log_dt, sim_dt"),
    "unknown_path_key": ({"path": BASE["path"] + "z = 1.0\n"}, "path.z", "end, start, type"),
    "unknown_start_key": ({"start": "[start]\nyaw = 1\n"}, "start.yaw", "arm_deg"),
    "unknown_gains_key": ({"gains": "[gains]\nk_a = 1\n"}, "gains.k_a", "k_A"),
    "unknown_table_did_you_mean": ({"gains": "[gain]\nk_A = 4.0\n"}, "gain",
                                   "unknown key; did you mean 'gains'? allowed keys here: check, completion_tolerance"),
    "unknown_key_did_you_mean": ({"rates": "[rates]\nsimdt = 0.001\n"}, "rates.simdt",
                                 "unknown key; did you mean 'sim_dt'? allowed keys here: ctrl_dt"),
    "unknown_key_nothing_close": ({"top": 'name = "case"\nduration = 20.0\nzzz = 1\n'}, "zzz",
                                  "unknown key; allowed keys here:"),
    "unknown_workspace_key": ({"workspace": "[workspace]\nPmax = 0.8\n"}, "workspace.Pmax", "P_max"),
    "unknown_guard_key": ({"guard": "[guard]\nkapa = 1\n"}, "guard.kapa", "kappa"),
    "unknown_disturbance_key": ({"disturbances": BASE["disturbances"] + PUSH.format("base") + "torque = 1\n"},
                                "disturbances[1].torque", "body, end, force, start, type"),
    "unknown_obstacle_key": ({"obstacles": BASE["obstacles"] + "colour = 'red'\n"}, "obstacles[0].colour",
                             "half_size"),
    "string_for_number": ({"gains": '[gains]\nk_A = "fast"\n'}, "gains.k_A",
                          "must be a number, got a string 'fast'"),
    "bool_for_number": ({"rates": "[rates]\nsim_dt = true\n"}, "rates.sim_dt", "got a boolean true"),
    "string_in_vector": ({"path": LINE.format('"1.1"', 1.1)}, "path.start[2]", "must be a number"),
    "list_too_short": ({"start": "[start]\nbase = [0, 0]\n"}, "start.base", "3 numbers, got 2"),
    "number_for_list": ({"start": "[start]\narm_deg = 5\n"}, "start.arm_deg", "array of 6 numbers"),
    "float_seed": ({"top": "seed = 1.5\n"}, "seed", "must be an integer"),
    "negative_seed": ({"top": "seed = -1\n"}, "seed", ">= 0"),
    "nan": ({"gains": "[gains]\nmu_A = nan\n"}, "gains.mu_A", "finite"),
    "inf": ({"top": "duration = inf\n"}, "duration", "finite"),
    "negative_gain": ({"gains": "[gains]\nk_A = -1.0\n"}, "gains.k_A", "must be > 0, got -1.0"),
    "zero_gain": ({"gains": "[gains]\nv_A0 = 0\n"}, "gains.v_A0", "must be > 0"),
    "zero_optional_gain": ({"gains": "[gains]\nc_B = 0\n"}, "gains.c_B", "must be > 0"),
    "zero_rate": ({"rates": "[rates]\nctrl_dt = 0\n"}, "rates.ctrl_dt", "must be > 0"),
    "sim_dt_too_large": ({"rates": "[rates]\nsim_dt = 0.01\nctrl_dt = 0.02\nlog_dt = 0.02\n"},
                         "rates.sim_dt", "<= 0.005"),
    "ctrl_dt_not_multiple": ({"rates": "[rates]\nsim_dt = 0.001\nctrl_dt = 0.0025\n"}, "rates.ctrl_dt",
                             "whole multiple of rates.sim_dt = 0.001 s, got 0.0025 s"),
    "ctrl_dt_below_sim_dt": ({"rates": "[rates]\nsim_dt = 0.002\nctrl_dt = 0.001\nlog_dt = 0.02\n"},
                             "rates.ctrl_dt", "whole multiple"),
    "log_dt_below_ctrl_dt": ({"rates": "[rates]\nlog_dt = 0.005\n"}, "rates.log_dt", ">= rates.ctrl_dt"),
    "R_min_above_R_max": ({"gains": "[gains]\nR_min = 0.6\nR_max = 0.5\n"}, "gains.R_min", "< gains.R_max"),
    "k_A_too_fast_for_ctrl_dt": ({"gains": "[gains]\nk_A = 150\n"}, "gains.k_A", "ctrl_dt must be < 1"),
    "workspace_P_max_outside_shell": ({"workspace": "[workspace]\nP_max = 0.9\n"}, "workspace.P_max",
                                      "outside the arm's shell [0.346, 0.877] m"),
    "workspace_P_min_outside_shell": ({"workspace": "[workspace]\nP_min = 0.3\n"}, "workspace.P_min",
                                      "outside the arm's shell"),
    "workspace_P_min_above_P_max": ({"workspace": "[workspace]\nP_min = 0.6\nP_max = 0.5\n"},
                                    "workspace.P_min", "< workspace.P_max"),
    "R_d_outside_band": ({"guard": "[guard]\nR_d = 0.7\n"}, "guard.R_d", "(gains.R_min, gains.R_max)"),
    "missing_path": ({"path": ""}, "path", "missing"),
    "path_not_a_table": ({"path": "", "top": 'path = "line"\n'}, "path", "must be a table"),
    "unknown_path_type": ({"path": '[path]\ntype = "zigzag"\n'}, "path.type", "line, arc, circle"),
    "missing_path_key": ({"path": '[path]\ntype = "line"\nstart = [0, 0, 1]\n'}, "path.end", "missing"),
    "path_constructor_sweep": ({"path": '[path]\ntype = "arc"\ncenter = [0, 0]\nradius = 1\n'
                                        'start_angle_deg = 0\nsweep_deg = 0\nz = 1.1\n'},
                               "path.sweep_deg", "must be nonzero"),
    "path_constructor_collinear": ({"path": '[path]\ntype = "polyline"\ncorner_radius = 0.2\n'
                                            'waypoints = [[0, 0, 1.1], [1, 0, 1.1], [2, 0, 1.1]]\n'},
                                   "path.waypoints[1]", "collinear"),
    "path_speed_vanishes": ({"path": '[path]\ntype = "spline"\n'
                                     'waypoints = [[0, 0, 1.1], [1, 0, 1.1], [0, 0, 1.1]]\n'},
                            "path", "horizontal speed"),
    "path_too_high": ({"path": LINE.format(1.1, 2.5)}, "path.end",
                      "height 2.500 m is out of the arm's reach"),
    "path_too_low": ({"path": '[path]\ntype = "circle"\ncenter = [2, 0]\nradius = 1\nz = 0.3\n'},
                     "path.z", "out of the arm's reach"),
    "band_too_wide_at_height": ({"path": LINE.format(0.72, 0.72)}, "gains.R_max",
                                "at path height 0.720 m"),
    "band_too_low_at_height": ({"gains": "[gains]\nR_min = 0.3\n", "path": LINE.format(1.32, 1.32)},
                               "gains.R_min", "below the smallest horizontal reach"),
    "start_outside_joint_limits": ({"start": "[start]\narm_deg = [0, 0, -230, 0, 0, 0]\n"},
                                   "start.arm_deg[2]", "j3 = -230.0 deg is outside its limits"),
    "s_A_beyond_s_end": ({"start": "[start]\ns_A = 5.0\n"}, "start.s_A", "s_end = 2"),
    "disturbance_end_before_start": ({"disturbances": '[[disturbances]]\ntype = "base_hold"\nstart = 2\n'
                                                      'end = 2\n'}, "disturbances[0].end", "must be > start"),
    "disturbance_negative_start": ({"disturbances": '[[disturbances]]\ntype = "base_hold"\nstart = -1\n'
                                                    'end = 2\n'}, "disturbances[0].start", ">= 0"),
    "unknown_disturbance_type": ({"disturbances": '[[disturbances]]\ntype = "earthquake"\n'},
                                 "disturbances[0].type", "base_hold, push"),
    "unknown_push_body": ({"disturbances": BASE["disturbances"] + PUSH.format("link7")},
                          "disturbances[1].body", "base, link1"),
    "unknown_weak_joint": ({"disturbances": '[[disturbances]]\ntype = "actuator_weakness"\nstart = 0\n'
                                            'end = 1\njoint = "j7"\nfraction = 0.5\n'},
                           "disturbances[0].joint", "j1"),
    "weakness_fraction_above_1": ({"disturbances": '[[disturbances]]\ntype = "actuator_weakness"\n'
                                                   'start = 0\nend = 1\njoint = "j1"\nfraction = 1.5\n'},
                                  "disturbances[0].fraction", "<= 1"),
    "disturbances_not_an_array": ({"disturbances": '[disturbances]\ntype = "base_hold"\n'}, "disturbances",
                                  "array of tables"),
    "obstacle_zero_size": ({"obstacles": '[[obstacles]]\ncenter = [5, 5, 0]\nhalf_size = [1, 1, 0]\n'},
                           "obstacles[0].half_size[2]", "must be > 0"),
    "duplicate_obstacle_names": ({"obstacles": BASE["obstacles"] * 2}, "obstacles[1].name",
                                 "duplicate obstacle name 'a' (also obstacles[0])"),
    # What the robot cannot do, or the guard's derivation excludes (mmsim.scenario.feasibility).
    "did_you_mean": ({"top": "gain = 1\n"}, "gain", "did you mean 'gains'?"),
    "speed_above_the_base": ({"gains": "[gains]\nv_A0 = 15\nv_B0 = 15\n"}, "gains.v_B0",
                             "15 m/s is above the base's speed limit 1 m/s"),
    "gripper_speed_above_the_base": ({"gains": "[gains]\nv_A0 = 1.5\n"}, "gains.v_A0", "above the base's speed limit"),
    "calibration_overflows": ({"gains": "[gains]\nalpha_A = 1e6\n"}, "gains.c_A", "overflows"),
    "duration_too_long": ({"top": "duration = 1e12\n"}, "duration", "<= 1e+08"),
    "guard_margin_zero": ({"guard": "[guard]\nmargin = 0\n"}, "guard.margin", "what sampling at rates.ctrl_dt"),
    "guard_margin_below_the_10_Hz_bound": ({"guard": "[guard]\nmargin = 0.002\n",
                                            "rates": "[rates]\nctrl_dt = 0.1\nlog_dt = 0.1\n"},
                                           "guard.margin", "is below"),
    "guard_margin_wider_than_the_band": ({"guard": "[guard]\nmargin = 0.3\n"}, "guard.margin",
                                         "leaves no workspace"),
    "guard_kappa_dt": ({"guard": "[guard]\nkappa = 20\n", "rates": "[rates]\nctrl_dt = 0.05\nlog_dt = 0.05\n"},
                       "guard.kappa", "kappa * rates.ctrl_dt must be < 1"),
    "guard_cannot_reach_the_height": ({"guard": "[guard]\nmargin = 0.2\n", "path": LINE.format(0.79, 0.79)},
                                      "guard.margin", "cannot reach the path's height"),
    "start_outside_the_workspace": ({"start": "[start]\narm_deg = [0, 10, -87, 0, 0, 0]\n"}, "start.arm_deg",
                                    "outside the workspace [0.42, 0.84] m"),
    "start_on_the_other_elbow_branch": ({"start": "[start]\narm_deg = [0, 0, 0, 0, 0, 0]\n"}, "start.arm_deg",
                                        "which no motion inside the workspace can leave"),
    "coordinates_too_far": ({"path": '[path]\ntype = "line"\nstart = [1e9, 0, 1.1]\nend = [1e9, 3, 1.1]\n',
                             "start": "[start]\nbase = [1e9, 0, 0]\n"}, "path", "from the world origin"),
    # The height-dependent band and the printed controller's options (docs/paper.md, sections 3 and 4).
    "height_band_margin_negative": ({"gains": "[gains]\nheight_band_margin = -0.1\n"}, "gains.height_band_margin",
                                    "must be >= 0"),
    "height_band_empty": ({"gains": "[gains]\nheight_band_margin = 0.25\n"}, "gains.height_band_margin",
                          "leaves no band at path height 1.100 m"),
    "printed_S_BA_jump_not_a_boolean": ({"top": "[printed]\nS_BA_jump = 1\n"}, "printed.S_BA_jump",
                                        "must be true or false"),
    "unknown_printed_key": ({"top": "[printed]\nS_BA_jmp = true\n"}, "printed.S_BA_jmp", "did you mean 'S_BA_jump'"),
    # Bounds where everything derived stays finite and meaningful (before: inf in the records, a traceback, or a
    # path done at t = 0).
    "odometry_bias_too_far": ({"disturbances": '[[disturbances]]\ntype = "odometry_noise"\nstart = 0\nend = 1\n'
                                               'bias = [1e300, 0, 0]\n'}, "disturbances[0].bias", "within +-1000 m"),
    "sweep_base_offset_too_far": ({"top": 'name = "case"\nduration = 20.0\n[sweep]\nbase_offset_xy = 1e308\n'},
                                  "sweep.base_offset_xy", "<= 10000"),
    "sweep_shift_too_long": ({"top": 'name = "case"\nduration = 20.0\n[sweep]\ndisturbance_shift = 1e308\n'},
                             "sweep.disturbance_shift", "<= 1e+08"),
    "name_with_a_control_character": ({"top": 'name = "case\\u001b[31m"\nduration = 20.0\n'}, "name",
                                      "must be printable text, got the control character '\\x1b'"),
    "obstacle_name_with_a_control_character": ({"obstacles": '[[obstacles]]\nname = "box\\u0007"\ncenter = [5, 5, 0.5]\n'
                                                             'half_size = [0.2, 0.2, 0.5]\n'}, "obstacles[0].name",
                                               "must be printable text"),
    "completion_tolerance_longer_than_the_path": ({"top": 'name = "case"\nduration = 20.0\ncompletion_tolerance = 6\n'},
                                                  "completion_tolerance", "shorter than the path (2 m)"),
}


def test_the_height_band_replaces_the_fixed_bands_check(tmp_path):
    """A path height where the fixed [R_min, R_max] does not fit the projected bounds loads with the
    height-dependent band (which fits by construction), and the options reach the Scenario."""
    file = tmp_path / "case.toml"
    file.write_text(_text({"path": LINE.format(0.72, 0.72),
                           "gains": "[gains]\nheight_band_margin = 0.02\n[printed]\nS_BA_jump = true\n",
                           "guard": "[guard]\nR_d = 0.46\n"}))  # a separation the guard reaches at that height
    sc = load_scenario(file)
    assert sc.gains.height_band_margin == 0.02 and sc.printed == Printed(S_BA_jump=True)


def _text(changes: dict[str, str]) -> str:
    return "".join({**BASE, **changes}.values())


def test_base_case_is_valid(tmp_path):
    (tmp_path / "base.toml").write_text(_text({}))
    assert load_scenario(tmp_path / "base.toml").name == "case"


def _assert_error(err: ScenarioError, file: str, field: str, fragment: str) -> None:
    message = str(err)
    assert err.field == field
    assert "\n" not in message
    assert message.startswith(f"{file}: {field}: " if field else f"{file}: ")
    assert fragment in message


@pytest.mark.parametrize("changes, field, fragment", REJECTIONS.values(), ids=REJECTIONS.keys())
def test_rejections_name_the_field(tmp_path, changes, field, fragment):
    file = tmp_path / "case.toml"
    file.write_text(_text(changes))
    with pytest.raises(ScenarioError) as info:
        load_scenario(file)
    _assert_error(info.value, str(file), field, fragment)


def _latin1(tmp_path: Path, monkeypatch) -> Path:
    file = tmp_path / "latin1.toml"
    file.write_bytes(b'name = "caf\xe9"\n')
    return file


def _unreadable(tmp_path: Path, monkeypatch) -> Path:
    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "open", refuse)  # chmod 0 does not stop root
    return tmp_path / "locked.toml"


FILE_ERRORS = {
    "missing_file": (lambda d, _: d / "nope.toml", "file not found"),
    "directory": (lambda d, _: d, "is a directory"),
    "not_utf8": (_latin1, "not UTF-8 text (byte 11)"),
    "unreadable": (_unreadable, "cannot read the file: Permission denied"),
    "endless": (lambda d, _: Path("/dev/zero"), "is larger than 16 MiB: not a scenario file"),  # was a MemoryError
}


@pytest.mark.parametrize("make, fragment", FILE_ERRORS.values(), ids=FILE_ERRORS.keys())
def test_file_errors(tmp_path, monkeypatch, make, fragment):
    file = make(tmp_path, monkeypatch)
    with pytest.raises(ScenarioError) as info:
        load_scenario(file)
    _assert_error(info.value, str(file), "", fragment)


def test_with_overrides():
    sc = parse_scenario(_text({}), "o.toml")
    assert with_overrides(sc) == sc
    changed = with_overrides(sc, duration=5, seed=9)
    assert (changed.duration, changed.seed) == (5.0, 9)
    assert dataclasses.replace(changed, duration=sc.duration, seed=sc.seed) == sc
    for kwargs, field in (({"duration": 0.0}, "duration"), ({"duration": math.nan}, "duration"),
                          ({"seed": -1}, "seed")):
        with pytest.raises(ScenarioError) as info:
            with_overrides(sc, **kwargs)
        assert info.value.field == field


# --- shipped scenarios and the README ------------------------------------------------------------


def _readme_blocks() -> list[str]:
    return re.findall(r"^```toml\n(.*?)^```", README.read_text(), flags=re.DOTALL | re.MULTILINE)


SHIPPED = sorted((ROOT / "scenarios").glob("*.toml"))
LOADERS = {f"README.md#toml{i}": (lambda text=text: parse_scenario(text, str(README)))
           for i, text in enumerate(_readme_blocks())}
LOADERS.update({p.name: (lambda p=p: load_scenario(p)) for p in SHIPPED})


def test_readme_has_an_example():
    assert _readme_blocks(), "scenarios/README.md must hold a complete example in a ```toml block"


@pytest.mark.parametrize("load", LOADERS.values(), ids=LOADERS.keys())
def test_shipped_scenarios_and_readme_examples_load(load):
    sc = load()
    assert sc.duration > 0 and sc.path.s_end > 0


DOCUMENTED = {"rates": Rates, "gains": Gains, "workspace": Workspace, "guard": Guard, "printed": Printed}


@pytest.mark.parametrize("table", DOCUMENTED, ids=DOCUMENTED)
def test_readme_documents_every_key_and_default(table):
    """The README's table for [table] lists exactly the dataclass's fields, with its defaults."""
    section = README.read_text().split(f"## `[{table}]`", 1)[1].split("\n## ", 1)[0]
    rows = dict(re.findall(r"^\| `(\w+)` \| [^|]* \| [^|]* \| ([^|]*) \|", section, flags=re.MULTILINE))
    defaults = {f.name: f.default for f in dataclasses.fields(DOCUMENTED[table])}
    assert rows.keys() == defaults.keys()
    for key, default in defaults.items():
        if default is None:
            shown = "none"
        else:
            shown = str(default).lower() if isinstance(default, bool) else repr(float(default))
        assert rows[key].strip() == shown, key
