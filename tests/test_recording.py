"""The rerun recording: read back with rerun's own reader, it holds the geometry, the paths and the
series, its scalars are the Result's numbers at the same times, and an interrupted, failed or killed run
leaves a file that loads and holds the frames logged before."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from mmsim.control.paper import PaperController
from mmsim.errors import MmsimError
from mmsim.paths import Line
from mmsim.output.recording.blueprint import TIMELINE, TRAILS, panels_for
from mmsim.output.recording.columns import Columns
from mmsim.output.recording.recorder import RerunRecorder, make_recorder
from mmsim.output.recording.scene import PATH_SAMPLES, VISUAL_GROUP
from mmsim.output.recording.shapes import geom_archetype, geom_rgba, quat_wxyz_to_xyzw
from mmsim.sim.runner import Runner
from mmsim.scenario.types import WINDOW_KINDS, BaseHold, Obstacle, Scenario, Start

VALUE_TOL = 1e-6  # scalars are float64, the Result's telemetry float32: equal up to its rounding (relative)
POSE_TOL = 1e-6  # transforms are stored as float32 [m]
STEP_MOTION_M = 1e-3  # how far the wrist moves in one physics step, at most [m]
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scenario(duration: float = 4.0, **kw) -> Scenario:
    return Scenario(name="rec_line", source="", path=Line((0.55, -0.15, 0.95), (6.0, 1.0, 0.95)), duration=duration,
                    **kw)


@dataclass
class Recording:
    """An .rrd file read with rerun's chunk reader: static components, and temporal rows by entity."""

    static: dict[str, dict[str, list]] = field(default_factory=dict)
    rows: dict[str, list[pa.RecordBatch]] = field(default_factory=dict)
    blueprints: int = 0
    timelines: set = field(default_factory=set)

    def times_ns(self, entity: str) -> np.ndarray:
        return np.concatenate([b.column(TIMELINE).cast(pa.int64()).to_numpy() for b in self.rows[entity]])

    def column(self, entity: str, component: str) -> list:
        return [v for b in self.rows[entity] for v in b.column(component).to_pylist()]

    def scalars(self, entity: str) -> tuple[np.ndarray, np.ndarray]:
        """(times [ns], (n, k) values) sorted by time."""
        t = self.times_ns(entity)
        v = np.array(self.column(entity, "Scalars:scalars"), dtype=float)
        order = np.argsort(t, kind="stable")
        return t[order], v[order]


def read(path: str) -> Recording:
    reader = RrdReader(path)
    out = Recording(blueprints=len(reader.blueprints()))
    for chunk in reader.stream().collect().stream():  # works on files without a footer too
        batch = chunk.to_record_batch()
        out.timelines.update(chunk.timeline_names)
        if chunk.is_static:
            cols = out.static.setdefault(chunk.entity_path, {})
            for name in batch.schema.names:
                cols[name] = batch.column(name).to_pylist()[-1]
        else:
            out.rows.setdefault(chunk.entity_path, []).append(batch)
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 4 s run with an obstacle, a base hold from 1 s to 2 s and a yawed start, recorded to a file."""
    path = str(tmp_path_factory.mktemp("rec") / "run.rrd")
    sc = scenario(start=Start(base_pose=(0.05, -0.02, 0.3)), disturbances=(BaseHold(1.0, 2.0),),
                  obstacles=(Obstacle("crate", (3.0, 3.0, 0.3), (0.2, 0.3, 0.3), 0.5),))
    rec = make_recorder(path, spawn=False, connect=None)
    runner = Runner(sc, controller="guarded", recorder=rec)
    result = runner.run()
    assert result.fault is None and not result.interrupted
    return runner, result, read(path), path


def rerun_verify(path: str) -> None:
    """rerun's own check that the file loads and is interpreted correctly (`rerun rrd verify`)."""
    proc = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", path], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def tick_of(result, t_ns: np.ndarray) -> np.ndarray:
    """Indices into result.t of the logged times (each must match a control tick exactly)."""
    ticks_ns = np.round(result.t * 1e9).astype(np.int64)
    idx = np.searchsorted(ticks_ns, t_ns)
    assert np.all(idx < ticks_ns.size) and np.array_equal(ticks_ns[idx], t_ns), "a frame is not at a control tick"
    return idx


# ------------------------------------------------------------------------------------------------
def test_geometry_is_static_and_complete(recorded):
    runner, _, rec, _ = recorded
    m = runner.parts.model
    for g in range(m.ngeom):
        if m.geom_group[g] != VISUAL_GROUP:
            continue
        path = f"/world/robot/{m.body(m.geom_bodyid[g]).name}/{m.geom(g).name}"
        assert path in rec.static, f"visual geom {path} not logged as static"
        assert path not in rec.rows
    crate = rec.static["/world/obstacles"]
    np.testing.assert_allclose(crate["Boxes3D:half_sizes"][0], (0.2, 0.3, 0.3), atol=POSE_TOL)
    np.testing.assert_allclose(crate["Boxes3D:quaternions"][0], (0, 0, math.sin(0.25), math.cos(0.25)), atol=POSE_TOL)
    assert len(rec.static["/world/path/desired"]["LineStrips3D:strips"][0]) == PATH_SAMPLES
    shoulder = f"/world/robot/{m.body(m.site_bodyid[runner.parts.robot.site_shoulder]).name}/shoulder"
    assert rec.static[f"{shoulder}/workspace"]["Ellipsoids3D:half_sizes"][1][0] == pytest.approx(
        runner.scenario.workspace.P_max, abs=POSE_TOL)
    assert "LineStrips3D:strips" in rec.static["/world/robot/base/annulus"]
    assert rec.blueprints == 1, "the blueprint travels with the recording"
    assert rec.timelines == {TIMELINE}
    assert rr.get_global_data_recording() is None, "the recorder uses its own stream, not rerun's global one"


def test_file_verifies_with_rerun(recorded):
    rerun_verify(recorded[3])


def test_blueprint_has_the_scene_and_every_panel(recorded):
    reader = RrdReader(recorded[3])
    views = []
    for chunk in reader.stream(store=reader.blueprints()[0]).collect().stream():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kind = batch.column("ViewBlueprint:class_identifier").to_pylist()[-1][0]
            origin = batch.column("ViewBlueprint:space_origin").to_pylist()[-1][0]
            views.append((kind, origin.strip("/")))
    panels = panels_for(recorded[0].parts.controller.telemetry_fields)
    assert "plots/guard" in panels and len(panels) == 11
    assert sorted(views) == sorted([("3D", "world"), ("TextLog", "events")] + [("TimeSeries", e) for e in panels])


def test_every_body_reference_trail_and_panel_is_logged_at_every_frame(recorded):
    runner, result, rec, _ = recorded
    frames = int(math.ceil(result.t.size * runner.scenario.rates.ctrl_dt / runner.scenario.rates.log_dt))
    temporal = [f"/world/robot/{runner.parts.model.body(b).name}" for b in range(1, runner.parts.model.nbody)]
    temporal += ["/world/reference/gripper", "/world/reference/base"] + [f"/world/trails/{n}" for n in TRAILS]
    temporal += [f"/{e}" for e in panels_for(runner.parts.controller.telemetry_fields)]
    for entity in temporal:
        t = rec.times_ns(entity)
        assert t.size == frames and np.unique(t).size == frames, entity
        tick_of(result, t)
    for b in range(1, runner.parts.model.nbody):
        batch = rec.rows[f"/world/robot/{runner.parts.model.body(b).name}"][0]
        assert {"Transform3D:translation", "Transform3D:quaternion"} <= set(batch.schema.names)


@pytest.mark.parametrize("entity", ["plots/tracking", "plots/separation", "plots/coordination", "plots/path_rates",
                                    "plots/base_command", "plots/arm_rates", "plots/jacobian", "plots/guard"])
def test_telemetry_series_equal_the_result(recorded, entity):
    runner, result, rec, _ = recorded
    t, values = rec.scalars(f"/{entity}")
    idx = tick_of(result, t)
    for j, name in enumerate(panels_for(runner.parts.controller.telemetry_fields)[entity]):
        np.testing.assert_allclose(values[:, j], result.telemetry[name][idx], rtol=VALUE_TOL, atol=1e-12, err_msg=name)


def test_workspace_series_equal_the_physics_steps(recorded):
    """P and R are the workspace sensor as MjData holds it at the frame: Result.P_step of the physics step just
    before the frame (or at it, should the runner refresh kinematics at each tick), the same one for all."""
    runner, result, rec, _ = recorded
    n_sub = runner.scenario.rates.steps_per_tick
    t, P = rec.scalars("/plots/shoulder_wrist")
    _, R = rec.scalars("/plots/projected")
    idx = tick_of(result, t)
    steps = [np.maximum(idx * n_sub - 1, 0), idx * n_sub]
    errors = [np.max(np.abs(P[:, 0] - result.P_step[j])) + np.max(np.abs(R[:, 0] - result.horizontal_step[j]))
              for j in steps]
    assert min(errors) < 1e-7, errors  # P_step is float32
    assert np.all(P[:, 1] == result.P_min) and np.all(P[:, 2] == result.P_max)
    lo, hi = result.projected_bounds()  # at Result.wrist's height: within a physics step's motion of the sensor's
    np.testing.assert_allclose(R[:, 1], lo[idx], rtol=0, atol=STEP_MOTION_M)
    np.testing.assert_allclose(R[:, 2], hi[idx], rtol=0, atol=STEP_MOTION_M)


def test_disturbance_windows_are_events_and_flags(recorded):
    runner, result, rec, _ = recorded
    t, flags = rec.scalars("/plots/disturbances")
    idx = tick_of(result, t)
    k = WINDOW_KINDS.index("base_hold")
    hold = flags[:, k]
    want = np.array([runner.parts.disturbances.active(result.t[i])[k] for i in idx])  # at the runner's float time
    assert np.array_equal(hold == 1.0, want) and 40 < want.sum() < 60
    edges = t[1:][np.diff(want.astype(int)) != 0]
    assert [row[0] for row in rec.column("/events/disturbances", "TextLog:text")] == ["base_hold starts", "base_hold ends"]
    assert np.array_equal(np.sort(rec.times_ns("/events/disturbances")), edges)


def test_first_frame_poses_are_the_start_state_in_xyzw(recorded):
    """At t = 0 MjData holds the start state exactly: the logged poses are its xpos and xquat (wxyz -> xyzw)."""
    runner, _, rec, _ = recorded
    m, rb, sc = runner.parts.model, runner.parts.robot, runner.scenario
    d = mujoco.MjData(m)
    rb.reset(d, sc.start.base_pose)
    for b in range(1, m.nbody):
        entity = f"/world/robot/{m.body(b).name}"
        first = int(np.argmin(rec.times_ns(entity)))
        np.testing.assert_allclose(rec.column(entity, "Transform3D:translation")[first][0], d.xpos[b], atol=POSE_TOL)
        np.testing.assert_allclose(rec.column(entity, "Transform3D:quaternion")[first][0], d.xquat[b][[1, 2, 3, 0]],
                                   atol=POSE_TOL)
    yaw = sc.start.base_pose[2]
    base_q = rec.column("/world/robot/base", "Transform3D:quaternion")[int(np.argmin(rec.times_ns("/world/robot/base")))]
    np.testing.assert_allclose(base_q[0], [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)], atol=POSE_TOL)


def test_trails_are_continuous_segments(recorded):
    _, result, rec, _ = recorded
    t = rec.times_ns("/world/trails/base_reference")
    segs = np.array(rec.column("/world/trails/base_reference", "LineStrips3D:strips"))[np.argsort(t)][:, 0]  # (n, 2, 3)
    assert np.allclose(segs[1:, 0], segs[:-1, 1], atol=POSE_TOL), "each segment starts where the previous ended"
    idx = tick_of(result, np.sort(t))
    np.testing.assert_allclose(segs[:, 1, 0], result.telemetry["x_Bd"][idx], atol=POSE_TOL)


# ------------------------------------------------------------------------------------------------
def test_interrupted_run_leaves_a_complete_file(tmp_path):
    """KeyboardInterrupt at 2 s (the CLI turns SIGTERM into the same path): end() writes every frame logged."""
    path = str(tmp_path / "interrupted.rrd")

    def interrupt(t, duration):
        if t >= 2.0:
            raise KeyboardInterrupt

    result = Runner(scenario(10.0), controller="paper", recorder=make_recorder(path, False, None),
                    progress=interrupt).run()
    assert result.interrupted
    RrdReader(path).store()  # has its footer: the file was closed properly
    rerun_verify(path)
    rec = read(path)
    t, _ = rec.scalars("/plots/tracking")
    assert t.max() / 1e9 == pytest.approx(2.0, abs=0.02) and t.max() / 1e9 >= result.t[-1] - 1e-9
    assert np.array_equal(np.sort(rec.times_ns("/world/robot/base")), t)


def test_a_controller_that_raises_ends_the_run_with_a_complete_file(tmp_path):
    """The controller's exception is the run's verdict; the recording is closed whole with every frame."""
    path = str(tmp_path / "failed.rrd")
    failed_at = []

    class Failing(PaperController):  # a controller with a bug that shows at 1.5 s
        def step(self, observation):
            if observation.t >= 1.5:
                failed_at.append(observation.t)
                raise RuntimeError("controller bug")
            return super().step(observation)

    runner = Runner(scenario(10.0), controller=Failing, recorder=RerunRecorder(rrd=path))
    result = runner.run()
    assert result.verdict.status == "controller_error" and "controller bug" in result.verdict.reason
    rerun_verify(path)
    t, _ = read(path).scalars("/plots/tracking")
    log_dt = runner.scenario.rates.log_dt
    assert failed_at[0] - log_dt - 1e-6 < t.max() / 1e9 < failed_at[0], "the last frame before the failure is there"


def test_failed_run_then_end_leaves_a_complete_file(tmp_path):
    """An exception the runner does not catch (here from the progress callback): whoever catches it calls
    end() and has every frame."""
    path = str(tmp_path / "failed.rrd")
    rec = RerunRecorder(rrd=path)
    failed_at = []

    def progress(t, duration):  # a caller's callback with a bug that shows at 1.5 s
        if t >= 1.5:
            failed_at.append(t)
            raise RuntimeError("callback bug")

    runner = Runner(scenario(10.0), controller="paper", recorder=rec, progress=progress)
    with pytest.raises(RuntimeError):
        runner.run()
    rec.end()
    rec.end()  # idempotent
    t, _ = read(path).scalars("/plots/tracking")
    log_dt = runner.scenario.rates.log_dt
    assert failed_at[0] - 0.5 - 1e-6 < t.max() / 1e9 <= failed_at[0], "the last frames before the failure are there"


KILLED_RUN = """
import os, signal, sys
from mmsim.paths import Line
from mmsim.output.recording import RerunRecorder
from mmsim.sim.runner import Runner
from mmsim.scenario.types import Scenario
sc = Scenario(name="killed", source="", path=Line((0.55, -0.15, 0.95), (6.0, 1.0, 0.95)), duration=10.0)
def kill(t, duration):
    if t >= 2.5:
        os.kill(os.getpid(), signal.SIGKILL)
Runner(sc, controller="paper", recorder=RerunRecorder(rrd=sys.argv[1], batch_frames=50), progress=kill).run()
"""


CRASHED_RUN = """
import sys
from mmsim.paths import Line
from mmsim.output.recording import RerunRecorder
from mmsim.sim.runner import Runner
from mmsim.scenario.types import Scenario
sc = Scenario(name="crashed", source="", path=Line((0.55, -0.15, 0.95), (6.0, 1.0, 0.95)), duration=10.0)
def progress(t, duration):
    if t >= 1.5:
        raise RuntimeError("callback bug")
Runner(sc, controller="paper", recorder=RerunRecorder(rrd=sys.argv[1]), progress=progress).run()
"""


def test_uncaught_failure_still_closes_the_file_at_exit(tmp_path):
    """Nobody calls end(): the recorder's exit hook sends the buffer and writes the footer."""
    path = str(tmp_path / "crashed.rrd")
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(CRASHED_RUN), path], env=env, timeout=120,
                          capture_output=True, text=True)
    assert proc.returncode == 1 and "callback bug" in proc.stderr
    rerun_verify(path)
    t, _ = read(path).scalars("/plots/tracking")
    assert 1.0 < t.max() / 1e9 <= 1.5 + 1e-9


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_killed_process_keeps_the_batches_sent(tmp_path):
    """SIGKILL: no end(), so no footer (`rerun rrd verify` refuses it, `rerun rrd optimize` adds one), but the
    file loads, in the viewer too, with every batch sent before the kill (each batch is waited for)."""
    path = str(tmp_path / "killed.rrd")
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(KILLED_RUN), path], env=env, timeout=120)
    assert proc.returncode == -signal.SIGKILL
    t, values = read(path).scalars("/plots/tracking")
    assert 1.98 - 1e-9 <= t.max() / 1e9 < 2.5 and values.shape[1] == 2


# ------------------------------------------------------------------------------------------------
def test_no_recorder_unless_asked(tmp_path):
    assert make_recorder(None, spawn=False, connect=None) is None
    with pytest.raises(MmsimError, match="no_such_folder"):
        make_recorder(str(tmp_path / "no_such_folder" / "x.rrd"), spawn=False, connect=None)


def test_quaternion_order():
    np.testing.assert_array_equal(quat_wxyz_to_xyzw(np.array([1.0, 2.0, 3.0, 4.0])), [2.0, 3.0, 4.0, 1.0])
    np.testing.assert_array_equal(quat_wxyz_to_xyzw(np.array([[1.0, 2, 3, 4], [5, 6, 7, 8]])), [[2, 3, 4, 1], [6, 7, 8, 5]])


SHAPES = """
<mujoco>
  <asset>
    <material name="red" rgba="1 0 0 1"/>
    <mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="b" pos="0 0 1">
      <geom name="box" type="box" size="0.1 0.2 0.3" material="red"/>
      <geom name="ball" type="sphere" size="0.05" rgba="0 1 0 0.5"/>
      <geom name="egg" type="ellipsoid" size="0.1 0.2 0.3"/>
      <geom name="can" type="cylinder" size="0.1 0.4" pos="1 0 0"/>
      <geom name="pill" type="capsule" size="0.1 0.5" pos="0 1 0" euler="90 0 0"/>
      <geom name="tet" type="mesh" mesh="tet" pos="0 0 2"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_geom_archetypes_in_body_frame():
    m = mujoco.MjModel.from_xml_string(SHAPES)
    kind = {m.geom(g).name: type(geom_archetype(m, g)).__name__ for g in range(m.ngeom)}
    assert kind == {"floor": "NoneType", "box": "Boxes3D", "ball": "Ellipsoids3D", "egg": "Ellipsoids3D",
                    "can": "Cylinders3D", "pill": "Capsules3D", "tet": "Mesh3D"}
    assert list(geom_rgba(m, m.geom("box").id)) == [255, 0, 0, 255]  # the material's colour
    assert list(geom_rgba(m, m.geom("ball").id)) == [0, 255, 0, 128]  # the geom's own
    # The capsule lies along the body's -y..+y after the 90 deg turn about x; rerun's starts at one end.
    pill = geom_archetype(m, m.geom("pill").id)
    start = pill.translations.as_arrow_array().to_pylist()[0]
    np.testing.assert_allclose(start, [0.0, 1.5, 0.0], atol=1e-6)
    # MuJoCo stores mesh vertices in the mesh's inertial frame; placed in the body they are the file's again.
    tet = geom_archetype(m, m.geom("tet").id)
    verts = np.array(tet.vertex_positions.as_arrow_array().to_pylist())
    want = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]) + [0.0, 0.0, 2.0]
    verts = verts.round(5) + 0.0
    np.testing.assert_allclose(verts[np.lexsort(verts.T)], want[np.lexsort(want.T)], atol=1e-5)


def test_columns_equal_rerun_archetype_columns():
    rng = np.random.default_rng(0)
    n = 7
    t, q, s, seg = rng.random((n, 3)), rng.random((n, 4)), rng.random((n, 3)), rng.random((n, 2, 3))
    cols = Columns()
    pairs = [(cols.transforms(t, q), rr.Transform3D.columns(translation=t, quaternion=q)),
             (cols.transforms(t), rr.Transform3D.columns(translation=t)),
             (cols.scalar_rows(s), rr.Scalars.columns(scalars=s.ravel()).partition(np.full(n, 3))),
             (cols.strip_rows(seg), rr.LineStrips3D.columns(strips=seg))]
    for ours, theirs in pairs:
        ours, theirs = list(ours), list(theirs)
        assert len(ours) == len(theirs)
        for a, b in zip(ours, theirs):
            assert str(a.component_descriptor()) == str(b.component_descriptor())
            assert a.as_arrow_array().equals(b.as_arrow_array())


def test_streams_to_a_viewer_url_and_a_file(tmp_path):
    """A gRPC server stands in for a viewer: the run neither waits on it nor loses the file."""
    import socket
    import time
    import uuid

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    viewer = rr.RecordingStream("mmsim_test_viewer", recording_id=uuid.uuid4())
    url = viewer.serve_grpc(grpc_port=port)
    try:
        path = str(tmp_path / "tee.rrd")
        t0 = time.perf_counter()
        result = Runner(scenario(2.0), controller="paper", recorder=make_recorder(path, False, url)).run()
        assert time.perf_counter() - t0 < 10.0 and result.fault is None
    finally:
        viewer.disconnect()
    rerun_verify(path)
    assert read(path).times_ns("/plots/tracking").size == 100
