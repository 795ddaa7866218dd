"""The tool task as a user sees it: the [tool] table into the dataclasses and every rejection naming its field
(exit 2, one line), nothing changed without the table, the summary's and the recording's tool errors measured
from the simulated tool, and the plot's panel."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from mmsim.cli import main
from mmsim.errors import ScenarioError
from mmsim.model.rotations import rotation_angle, rpy_matrix
from mmsim.model import wrist
from mmsim.paths import Line, Polyline
from mmsim.paths.orientation import FixedOrientation, KeyframeOrientation, NormalOrientation, TangentOrientation
from mmsim.paths.tool import ToolPath
from mmsim.scenario.loader import load_scenario, parse_scenario, with_overrides
from mmsim.scenario.types import GRIPPER_OFFSET_M
from mmsim.sim.runner import Runner

from test_recording import read, tick_of
from test_scenarios import SCENARIO_DIR, _run

LINE = '[path]\ntype = "line"\nstart = [0.55, -0.15, 1.0]\nend = [3.55, -0.15, 1.0]\n'
START = "[start]\narm_deg = [0.0, 30.86, -183.66, 0.0, -27.2, 0.0]\n"  # the wrist 0.15 m above the line, tool down
DOWN = '[tool.orientation]\ntype = "fixed"\nrpy_deg = [180, 0, 180]\n'
TOOL_KEYS = {"max_orientation_error_deg", "rms_orientation_error_deg", "max_tool_path_error_m", "rms_tool_path_error_m"}


def _keyframes(*rows: tuple[float, float]) -> str:
    """Keyframes pointing down, (s, yaw_deg) each."""
    return '[tool.orientation]\ntype = "keyframes"\n' + "".join(
        f"[[tool.orientation.keyframes]]\ns = {s}\nrpy_deg = [180, 0, {yaw}]\n" for s, yaw in rows)


def test_every_tool_key_into_the_dataclasses():
    sc = parse_scenario(LINE + START + "[tool]\noffset = [0.01, 0.0, 0.2]\nk_O = 3.0\n" + DOWN, "t.toml")
    task = sc.tool
    assert task.k_O == 3.0 and task.path.offset == (0.01, 0.0, 0.2)
    assert sc.path is task.path and isinstance(task.path, ToolPath) and isinstance(task.path.tool, Line)
    assert isinstance(task.path.orientation, FixedOrientation)
    np.testing.assert_allclose(task.path.orientation.R, rpy_matrix(math.pi, 0.0, math.pi), atol=1e-15)
    # The wrist centre's path is the tool's less the turned offset: 0.2 m above (the tool points down), 1 cm along -x.
    np.testing.assert_allclose(sc.path.position(0.0), (0.55 + 0.01, -0.15, 1.2), atol=1e-12)
    kinds = {"tangent": ('type = "tangent"\nroll_deg = 30\n', TangentOrientation),
             "normal": ('type = "normal"\nnormal = [0, 0, 2]\nroll_deg = 180\n', NormalOrientation),
             "keyframes": (_keyframes((0.5, 180), (2.0, 240))[len("[tool.orientation]\n"):], KeyframeOrientation)}
    for text, cls in kinds.values():
        sc = parse_scenario(LINE + START + "[tool.orientation]\n" + text, "t.toml")
        assert isinstance(sc.tool.path.orientation, cls) and sc.tool.path.offset == GRIPPER_OFFSET_M
        assert sc.tool.k_O == 4.0
    assert sc.tool.path.orientation.s == (0.5, 2.0)
    assert math.radians(30) == parse_scenario(LINE + START + "[tool.orientation]\n" + kinds["tangent"][0],
                                              "t.toml").tool.path.orientation.roll_rad


def test_the_default_offset_is_the_models_gripper_site(model, robot):
    np.testing.assert_array_equal(model.site_pos[robot.site_gripper], GRIPPER_OFFSET_M)
    np.testing.assert_array_equal(model.site_quat[robot.site_gripper], (1, 0, 0, 0))  # its frame is link6's
    assert model.body(model.site_bodyid[robot.site_gripper]).name == "link6"


REJECTIONS = {
    "unknown_tool_key": ("[tool]\nofset = [0, 0, 0.1]\n" + DOWN, "tool.ofset", "did you mean 'offset'"),
    "no_orientation": ("[tool]\nk_O = 2.0\n", "tool.orientation", "missing (required)"),
    "unknown_type": ('[tool.orientation]\ntype = "spin"\n', "tool.orientation.type", "one of: fixed, tangent"),
    "key_of_another_type": ('[tool.orientation]\ntype = "tangent"\nnormal = [0, 0, 1]\n', "tool.orientation.normal",
                            "unknown key"),
    "rpy_length": ('[tool.orientation]\ntype = "fixed"\nrpy_deg = [180, 0]\n', "tool.orientation.rpy_deg",
                   "array of 3 numbers"),
    "k_O_negative": ("[tool]\nk_O = -1\n" + DOWN, "tool.k_O", "must be > 0"),
    "k_O_too_fast": ("[tool]\nk_O = 150\n" + DOWN, "tool.k_O", "k_O * rates.ctrl_dt must be < 1"),
    "offset_too_long": ("[tool]\noffset = [0, 0, 1.5]\n" + DOWN, "tool.offset", "at most 1 m"),
    "normal_zero": ('[tool.orientation]\ntype = "normal"\nnormal = [0, 0, 0]\n', "tool.orientation.normal",
                    "zero vector"),
    "normal_along_the_path": ('[tool.orientation]\ntype = "normal"\nnormal = [1, 0, 0.05]\n',
                              "tool.orientation.normal", "within 2.9 deg of the normal"),
    "one_keyframe": (_keyframes((0.5, 180)), "tool.orientation.keyframes", "at least 2 keyframes"),
    "keyframes_out_of_order": (_keyframes((0.5, 180), (0.5, 200)), "tool.orientation.keyframes[1].s",
                               "must be greater"),
    "keyframe_beyond_the_path": (_keyframes((0.5, 180), (3.5, 200)), "tool.orientation.keyframes[1].s", "<= 3"),
    "keyframe_turn_too_large": (_keyframes((0.5, 180), (1.0, 355)), "tool.orientation.keyframes[1]",
                                "keep consecutive keyframes within 170 deg"),
    "keyframe_missing_rpy": ('[tool.orientation]\ntype = "keyframes"\n[[tool.orientation.keyframes]]\ns = 0\n'
                             '[[tool.orientation.keyframes]]\ns = 1\nrpy_deg = [180, 0, 0]\n',
                             "tool.orientation.keyframes[0].rpy_deg", "missing (required)"),
    # The wrist's limits on the arm's nominal pose (mmsim.scenario.tool_feasibility):
    "j6_rolled_past_its_stop": (_keyframes((0.2, 180), (0.9, 270), (1.6, 360), (2.3, 450), (3.0, 490)),
                                "start.arm_deg[5]", "start j6 at about"),
    "j6_rolled_beyond_its_range": (_keyframes(*((0.1 + 0.45 * i, 180 + 100 * i) for i in range(7))),
                                   "tool.orientation", "more than its range"),
    "tool_axis_away_from_the_forearm": ('[tool.orientation]\ntype = "fixed"\nrpy_deg = [0, 0, 0]\n',
                                        "tool.orientation", "needs j5"),
}


@pytest.mark.parametrize("text, field, fragment", REJECTIONS.values(), ids=REJECTIONS.keys())
def test_rejections_name_the_field(tmp_path, text, field, fragment):
    file = tmp_path / "case.toml"
    file.write_text(LINE + START + text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(file)
    message = str(info.value)
    assert info.value.field == field, message
    assert "\n" not in message and message.startswith(f"{file}: {field}: ")
    assert fragment in message, message


def test_a_bad_tool_table_is_exit_2_with_one_line_before_anything_runs(tmp_path, capsys):
    file = tmp_path / "bad.toml"
    file.write_text(LINE + START + REJECTIONS["k_O_too_fast"][0])
    assert main(["run", str(file), "--quiet", "--summary", str(tmp_path / "s.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tool.k_O" in err[0]
    assert not (tmp_path / "s.json").exists()


def test_without_a_tool_table_the_run_is_todays(tmp_path):
    """No [tool]: the path is the file's own, the wrist joints hold (the telemetry has no orientation field),
    `--ik both` compares three joints, the summary has no tool key and the result no tool array."""
    sc = with_overrides(load_scenario(SCENARIO_DIR / "line.toml"), duration=0.5)
    assert sc.tool is None and type(sc.path) is Line
    for controller, ik in (("guarded", "both"), ("paper", "analytic"),
                           ("mmsim.control.resolved_rate:ResolvedRateController", "analytic")):
        r = Runner(sc, controller=controller, ik=ik).run()
        names = set(r.telemetry)
        assert not names & {"s_O", "e_O_deg", "wrist_singular", "wrist_limited", "ik_diff_qd4"}, controller
        assert r.tool_rotation is r.orientation_error_deg is r.tool_path_error is r.tool_s is None
        assert not TOOL_KEYS & set(r.summary()["tracking"]) and "wrist_singular_ticks" not in r.summary()["commands"]
        assert np.all(np.abs(r.ctrl[:, 6:9]) < 1e-3), controller  # j4..j6 held: only the hold's small corrections
        if ik == "both":
            assert r.ik_difference.shape == (r.t.size, 3)


def test_the_summary_reports_the_tool_errors_of_the_result(tmp_path):
    sc, _, r = _run("wall_seam")
    s = r.summary()
    tr = s["tracking"]
    assert TOOL_KEYS <= set(tr)
    e, d = r.orientation_error_deg.astype(float), r.tool_path_error.astype(float)
    assert tr["max_orientation_error_deg"] == pytest.approx(np.max(e))
    assert tr["rms_orientation_error_deg"] == pytest.approx(np.sqrt(np.mean(e * e)))
    assert tr["max_tool_path_error_m"] == pytest.approx(np.max(d))
    assert tr["rms_tool_path_error_m"] == pytest.approx(np.sqrt(np.mean(d * d)))
    assert s["commands"]["wrist_singular_ticks"] == int(np.count_nonzero(r.telemetry["wrist_singular"])) == 0
    assert json.loads(json.dumps(s, allow_nan=False)) == json.loads(json.dumps(s))
    assert r.tool_rotation.shape == (r.t.size, 3, 3) and r.tool_s.shape == e.shape == d.shape == (r.t.size,)


def test_the_errors_are_measured_from_the_simulated_tool_at_the_point_of_the_path_where_it_is():
    """The recorded tool frame is the gripper site's of the simulated state (link6's body frame, from a recorder
    that copies it every tick); the orientation error at a tick is the angle between that frame and the task's
    at the wrist path's point nearest the actual wrist (found here by brute force), and the tool point error
    the distance of the site's point to the tool path."""
    sc = with_overrides(load_scenario(SCENARIO_DIR / "table_wipe.toml"), duration=7.8)  # into the first U-turn
    frames = []

    class Copy:
        def begin(self, context):
            self.link6 = context.model.body("link6").id - 1

        def frame(self, f):
            frames.append((f.t, f.body_xquat[self.link6].copy(), f.wrist.copy()))

        def end(self):
            pass

    r = Runner(sc, recorder=Copy()).run()
    assert len(frames) == r.t.size
    dense = np.linspace(0.0, sc.path.s_end, 20001)
    wrist_path = np.array([sc.path.position(s) for s in dense[::40]])
    tool_path = sc.tool.path.tool.sample(20001)  # every 0.2 mm
    for k in range(0, r.t.size, 151):
        t, quat, w = frames[k]
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, quat)
        np.testing.assert_allclose(r.tool_rotation[k], R.reshape(3, 3), atol=1e-12)
        np.testing.assert_allclose(r.wrist[k], w, atol=0)
        i = int(np.argmin(np.linalg.norm(wrist_path - w, axis=1))) * 40
        lo, hi = dense[max(0, i - 40)], dense[min(dense.size - 1, i + 40)]
        for _ in range(60):  # the nearest point by ternary search on the path itself
            a, b = lo + (hi - lo) / 3, hi - (hi - lo) / 3
            closer = np.linalg.norm(sc.path.position(a) - w) < np.linalg.norm(sc.path.position(b) - w)
            lo, hi = (lo, b) if closer else (a, hi)
        expected = math.degrees(rotation_angle(sc.tool.path.rotation(lo).T @ R.reshape(3, 3)))
        assert r.orientation_error_deg[k] == pytest.approx(expected, abs=1e-4), t
        tip = w + R.reshape(3, 3) @ np.array(sc.tool.path.offset)
        gap = np.min(np.linalg.norm(tool_path - tip, axis=1))
        assert r.tool_path_error[k] == pytest.approx(gap, abs=1e-4), t  # the dense samples 0.2 mm apart


@pytest.fixture(scope="module")
def recorded_tool(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("rec") / "tool.rrd")
    from mmsim.output.recording.recorder import make_recorder

    sc = with_overrides(load_scenario(SCENARIO_DIR / "roll_keyframes.toml"), duration=3.0)
    runner = Runner(sc, recorder=make_recorder(path, spawn=False, connect=None))
    return runner, runner.run(), read(path), path


def test_the_recording_shows_the_tool_the_tasks_frames_and_the_orientation_error(recorded_tool):
    runner, result, rec, _ = recorded_tool
    assert "/world/tool/path" in rec.static and "/world/tool/frames" in rec.static
    frames = rec.static["/world/tool/frames"]
    assert len(frames["Arrows3D:vectors"]) % 3 == 0 and len(frames["Arrows3D:vectors"]) >= 3 * 12
    for name in ("actual", "desired"):
        t = rec.times_ns(f"/world/tool/{name}")
        idx = tick_of(result, t)
        xyzw = np.array([row[0] for row in rec.column(f"/world/tool/{name}", "Transform3D:quaternion")])
        R = np.array([wrist_rotation_of(q) for q in xyzw])
        expected = result.tool_rotation[idx] if name == "actual" else np.array(
            [runner.scenario.tool.path.rotation(s) for s in result.tool_s[idx]])
        np.testing.assert_allclose(R, expected, atol=2e-6)  # float32 quaternions
    t, values = rec.scalars("/plots/orientation")
    idx = tick_of(result, t)
    np.testing.assert_allclose(values[:, 0], result.orientation_error_deg[idx], atol=1e-4)  # the measured error
    np.testing.assert_allclose(values[:, 1], result.telemetry["e_O_deg"][idx], rtol=1e-6, atol=1e-9)  # the belief
    t, values = rec.scalars("/plots/tool_path")
    np.testing.assert_allclose(values[:, 0], result.tool_path_error[tick_of(result, t)], atol=1e-6)


def wrist_rotation_of(xyzw) -> np.ndarray:
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]], dtype=float))
    return R.reshape(3, 3)


def test_plot_adds_the_tool_panel(recorded_tool, tmp_path):
    from mmsim.output.plotting import figure

    runner, result, _, _ = recorded_tool
    fig = figure(result, runner.scenario)
    titles = [a.get_title() for a in fig.axes]
    assert "the tool (simulated) against its task" in titles and len(fig.axes) == 7
    line = next(a for a in fig.axes if a.get_title().startswith("the tool")).get_lines()[0]
    np.testing.assert_array_equal(line.get_ydata(), result.orientation_error_deg)
    sc = with_overrides(load_scenario(SCENARIO_DIR / "line.toml"), duration=0.3)
    assert len(figure(Runner(sc).run(), sc).axes) == 6
