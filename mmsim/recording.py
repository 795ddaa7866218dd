"""Recording a run to rerun: an `.rrd` file, a spawned viewer, or a running viewer at a URL.

What is logged, on the timeline `sim_time` (duration, seconds of simulated time):

- static, once: every visual geom (group 2) under `world/robot/<body>/<geom>` in its body's frame; the
  desired gripper path `world/path/desired`; obstacles `world/obstacles`; the checked workspace and the arm's
  shell around the shoulder and the annulus [R_min, R_max] around the base (both ride on their body's frame);
- per frame (every `Rates.log_dt`): each body's pose `world/robot/<body>` (Transform3D, world frame), the two
  reference points `world/reference/{gripper,base}`, trail segments `world/trails/*` (the view shows them
  from the start to the time cursor, so they draw the base path as it is planned and the actual paths), and
  the time series `plots/<panel>` laid out like the paper's Figure 4 (`PANELS`);
- disturbance windows as `events/disturbances` text entries and 0/1 series.

Positions are read from MjData (bodies, sites, the workspace sensor) at the log call, which the runner makes
after the first physics step of the tick, when the kinematics describe the state at t (as `Result.wrist`). Frames are buffered and sent with `send_columns` (about
20x cheaper than `rr.log` per frame) every `SEND_PERIOD_S` of wall time or `batch_frames` frames, each batch
waited for until written; `end()` sends the rest and writes the file's footer. A run that is interrupted or
fails (the runner calls `end()`; at interpreter exit it is called if nobody did) leaves a valid file holding
every logged frame; a killed process loses at most the frames since the last batch.
"""

from __future__ import annotations

import atexit
import dataclasses
import logging
import math
import time
import uuid

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from mmsim import kinematics as kin
from mmsim.controller import T
from mmsim.errors import MmsimError

TIMELINE = "sim_time"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"  # where a spawned viewer listens (rerun's default)
VIEWER_FLUSH_TIMEOUT_S = 2.0  # end() waits at most this long for a viewer (gRPC) to take the data [s]
VISUAL_GROUP = 2  # Menagerie convention: visual geoms in group 2, collision geoms in group 3
# Batches: each has a fixed cost of a few ms (24 send_columns calls, a wait for the file; see
# benchmarks/bench_recording.py), so frames are sent once SEND_PERIOD_S of wall time has passed since the last
# batch (bounding the viewer's lag and what a killed process loses), or when the buffer of BATCH_FRAMES frames
# (20 s of simulated time at 50 Hz) is full.
BATCH_FRAMES = 1000
SEND_PERIOD_S = 0.25
PATH_SAMPLES = 500
# The names DisturbanceSchedule.active() reports (an obstacle only while its window lasts).
DISTURBANCE_KINDS = ("base_hold", "odometry_noise", "push", "actuator_weakness", "obstacle")
TRAILS = ("wrist", "base", "gripper_reference", "base_reference")
# Time-series panels: entity -> series. The first three (with "separation") are the paper's Figure 4.
PANELS = {
    "plots/tracking": ("rho_B", "rho_A"),
    "plots/shoulder_wrist": ("P", "P_min", "P_max"),
    "plots/projected": ("R", "R_min(z)", "R_max(z)"),
    "plots/separation": ("rho_r", "R_min", "R_max"),
    "plots/coordination": ("S_BA", "S_AB"),
    "plots/path_rates": ("s_A_dot", "s_B_dot"),
    "plots/base_command": ("v_B", "omega_B"),
    "plots/arm_rates": ("qd1", "qd2", "qd3", "qd4", "qd5", "qd6"),
    "plots/jacobian": ("det_J",),
    "plots/guard": ("guard_active", "governor_active", "guard_radial_mps"),
    "plots/disturbances": DISTURBANCE_KINDS,
}
BOUND_SERIES = {"P_min", "P_max", "R_min(z)", "R_max(z)", "R_min", "R_max"}
BOUND_RGBA, SERIES_RGBA = (150, 150, 150, 255), ((31, 119, 180, 255), (214, 39, 40, 255), (44, 160, 44, 255))
_DEFAULT_GEOM_RGBA = (0.5, 0.5, 0.5, 1.0)  # MuJoCo's default: a material's colour then applies


def quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """(..., 4) MuJoCo quaternions (w, x, y, z) to rerun's (x, y, z, w). The project's only conversion."""
    return np.asarray(q)[..., [1, 2, 3, 0]]


def _rgba_u8(rgba) -> np.ndarray:
    return np.round(np.clip(np.asarray(rgba, dtype=float), 0.0, 1.0) * 255).astype(np.uint8)


def geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    """The colour MuJoCo draws geom g with (its material's unless the geom sets its own), as RGBA bytes."""
    mat = model.geom_matid[g]
    if mat >= 0 and np.allclose(model.geom_rgba[g], _DEFAULT_GEOM_RGBA):
        return _rgba_u8(model.mat_rgba[mat])
    return _rgba_u8(model.geom_rgba[g])


def geom_archetype(model: mujoco.MjModel, g: int):
    """Geom g as a rerun archetype placed in its body's frame [m], or None for planes and height fields."""
    t, size, rgba = model.geom_type[g], model.geom_size[g], geom_rgba(model, g)
    pos, quat = model.geom_pos[g], model.geom_quat[g]  # in the body frame; quat wxyz
    pose = dict(centers=[pos], quaternions=[quat_wxyz_to_xyzw(quat)], colors=[rgba], fill_mode=rr.components.FillMode.Solid)
    G = mujoco.mjtGeom
    if t == G.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], **pose)
    if t == G.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], **pose)
    if t == G.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], **pose)
    if t == G.mjGEOM_CYLINDER:  # MuJoCo: radius, half length, centred on the geom frame's z axis; rerun too
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], **pose)
    if t == G.mjGEOM_CAPSULE:  # rerun's capsule starts at its origin and runs along its +z: shift by -half length
        start = np.zeros(3)
        mujoco.mju_rotVecQuat(start, np.array([0.0, 0.0, -size[1]]), quat)
        pose["translations"] = [pos + start]
        del pose["centers"]
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], **pose)
    if t == G.mjGEOM_MESH:
        m = model.geom_dataid[g]
        v0, nv, f0, nf = model.mesh_vertadr[m], model.mesh_vertnum[m], model.mesh_faceadr[m], model.mesh_facenum[m]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat)
        verts = model.mesh_vert[v0 : v0 + nv] @ R.reshape(3, 3).T + pos  # mesh frame -> body frame
        return rr.Mesh3D(vertex_positions=verts, triangle_indices=model.mesh_face[f0 : f0 + nf], albedo_factor=rgba)
    return None


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int, prefix: str) -> str:
    return rr.escape_entity_path_part(mujoco.mj_id2name(model, obj, i) or f"{prefix}_{i}")


def _circle(radius: float, z: float, n: int = 73) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, n)
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(n, z)])


@dataclasses.dataclass(frozen=True)
class _Arrow:
    """A ready arrow array as a component batch (what `rr.ComponentColumn` wraps)."""

    array: pa.Array

    def as_arrow_array(self) -> pa.Array:
        return self.array


def _template(columns) -> dict[str, tuple]:
    """Component name -> (descriptor, arrow type of one instance), from columns rerun built itself."""
    return {str(c.component_descriptor()).split(":")[-1]: (c.component_descriptor(), c.as_arrow_array().type.value_type)
            for c in columns}


class Columns:
    """The columns `Transform3D/Scalars/LineStrips3D.columns()` build, made straight from numpy arrays.

    The archetypes convert their input in Python on every call (about 10x the cost of this); descriptors and
    arrow types come from the archetypes once, so the bytes are the same (tests/test_recording.py checks).
    """

    def __init__(self):
        self.tf = _template(rr.Transform3D.columns(translation=[[0.0] * 3], quaternion=[[0.0, 0.0, 0.0, 1.0]]))
        self.scalars = _template(rr.Scalars.columns(scalars=[0.0]))["scalars"]
        self.strips = _template(rr.LineStrips3D.columns(strips=np.zeros((1, 2, 3))))["strips"]

    @staticmethod
    def _vectors(a: np.ndarray, typ: pa.DataType) -> pa.Array:  # (n, k) -> n fixed-size float32 lists
        return pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(a, dtype=np.float32).ravel()), type=typ)

    def transforms(self, translation: np.ndarray, quaternion_xyzw: np.ndarray | None = None) -> list:
        """One transform a row: (n, 3) [m] and optionally (n, 4) quaternions (x, y, z, w)."""
        rows = np.arange(len(translation) + 1, dtype=np.int32)
        parts = [("translation", translation)] + ([("quaternion", quaternion_xyzw)] if quaternion_xyzw is not None else [])
        return [rr.ComponentColumn(self.tf[k][0], _Arrow(self._vectors(v, self.tf[k][1])), offsets=rows) for k, v in parts]

    def scalar_rows(self, values: np.ndarray) -> list:
        """(n, k): k scalars a row."""
        n, k = values.shape
        desc, typ = self.scalars
        batch = pa.array(np.ascontiguousarray(values, dtype=np.float64).ravel(), type=typ)
        return [rr.ComponentColumn(desc, _Arrow(batch), offsets=np.arange(0, n * k + 1, k, dtype=np.int32))]

    def strip_rows(self, points: np.ndarray) -> list:
        """(n, m, 3): one strip of m points a row [m]."""
        n, m, _ = points.shape
        desc, typ = self.strips
        strips = pa.ListArray.from_arrays(pa.array(np.arange(0, n * m + 1, m, dtype=np.int32)),
                                          self._vectors(points.reshape(-1, 3), typ.value_type), type=typ)
        return [rr.ComponentColumn(desc, _Arrow(strips), offsets=np.arange(n + 1, dtype=np.int32))]


def blueprint() -> rrb.Blueprint:
    """The layout: the 3D scene with trails, Figure 4's three panels beside it, then the other panels."""
    trails = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    views = {e: rrb.TimeSeriesView(origin=e, name=e.split("/")[1]) for e in PANELS}
    figure4 = ("plots/tracking", "plots/shoulder_wrist", "plots/projected", "plots/separation")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="world", name="scene", time_ranges=trails,
                                           line_grid=rrb.LineGrid3D(visible=True, spacing=0.5)),
                         rrb.TextLogView(origin="events", name="events"), row_shares=[4, 1]),
            rrb.Vertical(*(views[e] for e in figure4), name="Figure 4"),
            rrb.Grid(*(v for e, v in views.items() if e not in figure4), grid_columns=1),
            column_shares=[3, 2, 1.5],
        ),
        rrb.TimePanel(timeline=TIMELINE),
    )


class RerunRecorder:
    """Logs one run to a dedicated `rr.RecordingStream` (runner protocol: begin, log every log_dt, end)."""

    def __init__(self, rrd: str | None = None, spawn: bool = False, connect: str | None = None,
                 application_id: str = "mmsim", batch_frames: int = BATCH_FRAMES):
        self.rrd, self.batch_frames = rrd, int(batch_frames)
        self._viewer = bool(spawn or connect is not None)  # a gRPC sink: never wait on it without a timeout
        self.stream = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
        self.stream.set_log_time_enabled(False)  # sim_time is the only timeline
        self.stream.set_log_tick_enabled(False)
        urls = ([DEFAULT_URL] if spawn else []) + ([connect or DEFAULT_URL] if connect is not None else [])
        sinks = ([rr.FileSink(rrd)] if rrd is not None else []) + [rr.GrpcSink(u) for u in dict.fromkeys(urls)]
        try:
            if spawn:
                rr.spawn(connect=False)  # the viewer listens at DEFAULT_URL
            self.stream.set_sinks(*sinks, default_blueprint=blueprint())
        except (RuntimeError, ValueError) as err:  # e.g. a folder that does not exist, no viewer executable
            raise MmsimError(f"cannot record to {', '.join([rrd] * (rrd is not None) + urls)}: {err}") from err
        self._columns = Columns()
        self._n = 0  # frames in the buffer
        self._last_send = time.perf_counter()
        self._closed = False
        atexit.register(self.end)  # a run that raised past the runner still gets its buffer and footer written

    # ------------------------------------------------------------------------------------------
    def begin(self, runner) -> None:
        m, d, rb, sc = runner.model, runner.data, runner.robot, runner.scenario
        rec = self.stream
        rec.send_recording_name(sc.name)
        rec.send_property("mmsim", rr.AnyValues(scenario=sc.name, source=sc.source, controller=runner.controller_kind,
                                                ik=runner.ik, seed=runner.seed))
        self._log_static(runner)
        # Buffers for one batch; views into MjData resolved once (its arrays never move).
        B, nb = self.batch_frames, m.nbody - 1
        self._body_paths = [f"world/robot/{_name(m, mujoco.mjtObj.mjOBJ_BODY, b, 'body')}" for b in range(1, m.nbody)]
        self._xpos, self._xquat = d.xpos[1:], d.xquat[1:]
        self._site_w = d.site_xpos[rb.site_wrist]
        self._base_xpos = d.xpos[rb.base_body]
        self._sensor = d.sensordata[rb.sensor_wrist_adr : rb.sensor_wrist_adr + 3]  # wrist from shoulder, base axes
        self._t_ns = np.zeros(B, dtype=np.int64)
        self._b_pos, self._b_quat = np.zeros((B, nb, 3)), np.zeros((B, nb, 4))
        self._telem = np.zeros((B, runner.controller.telemetry.size))
        self._wrist, self._base, self._rel = np.zeros((B, 3)), np.zeros((B, 3)), np.zeros((B, 3))
        self._dist = np.zeros((B, len(DISTURBANCE_KINDS)))
        self._active = (False,) * len(DISTURBANCE_KINDS)
        # Else the flags stay 0 and active() need not be asked.
        self._disturbed = bool(sc.disturbances) or any(ob.start > 0.0 or math.isfinite(ob.end) for ob in sc.obstacles)
        self._trail_end: dict[str, np.ndarray] = {}  # last point of each trail, where its next segment starts
        self._P_bounds = (sc.workspace.P_min, sc.workspace.P_max)
        self._r_singular = kin.shoulder_singularity_radius(rb.geometry)
        self._last_send = time.perf_counter()

    def log(self, runner, t: float) -> None:
        k = self._n
        self._t_ns[k] = round(t * 1e9)
        self._b_pos[k], self._b_quat[k] = self._xpos, self._xquat
        self._telem[k] = runner.controller.telemetry
        self._wrist[k], self._base[k] = self._site_w, self._base_xpos
        self._rel[k] = self._sensor
        if self._disturbed:
            active = runner.disturbances.active(t)
            flags = tuple(kind in active for kind in DISTURBANCE_KINDS)
            self._dist[k] = flags
            if flags != self._active:
                self._log_events(int(self._t_ns[k]), flags)
        self._n = k + 1
        if self._n == self.batch_frames or time.perf_counter() - self._last_send > SEND_PERIOD_S:
            self._send()

    def end(self, runner=None) -> None:
        """Send what is buffered, wait until it is written, and close the sinks (the file gets its footer)."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.end)
        try:
            if self._n:
                self._send()
            if not self._viewer:
                self.stream.flush()
                return
            try:
                self.stream.flush(timeout_sec=VIEWER_FLUSH_TIMEOUT_S)
            except Exception as err:  # rerun's timeout error: an absent or slow viewer must not fail the run
                logging.getLogger(__name__).warning("the rerun viewer did not take all data: %s", err)
        finally:
            self.stream.disconnect()  # closes the file with its footer

    # ------------------------------------------------------------------------------------------
    def _log_static(self, runner) -> None:
        m, d, rb, sc, rec = runner.model, runner.data, runner.robot, runner.scenario, self.stream
        B = mujoco.mjtObj
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for g in range(m.ngeom):
            shape = geom_archetype(m, g) if m.geom_group[g] == VISUAL_GROUP else None
            if shape is None:
                continue
            path = f"world/robot/{_name(m, B.mjOBJ_BODY, m.geom_bodyid[g], 'body')}/{_name(m, B.mjOBJ_GEOM, g, 'geom')}"
            rec.log(path, shape, static=True)
        # Workspace bounds and the arm's shell, centred on the shoulder site, in its body's frame.
        s = rb.site_shoulder
        shoulder = f"world/robot/{_name(m, B.mjOBJ_BODY, m.site_bodyid[s], 'body')}/shoulder"
        rec.log(shoulder, rr.Transform3D(translation=m.site_pos[s]), static=True)
        wire = rr.components.FillMode.MajorWireframe
        rec.log(f"{shoulder}/workspace", rr.Ellipsoids3D(
            radii=[sc.workspace.P_min, sc.workspace.P_max], colors=[(255, 160, 0, 90), (0, 170, 255, 90)],
            fill_mode=wire, labels=["P_min", "P_max"]), static=True)
        rec.log(f"{shoulder}/shell", rr.Ellipsoids3D(
            radii=[runner.shell.P_min, runner.shell.P_max], colors=[(200, 200, 200, 40)] * 2, fill_mode=wire),
            static=True)
        # The projected annulus [R_min, R_max] on the floor around the base (the base only yaws).
        z_floor = 0.002 - float(d.xpos[rb.base_body][2])
        rec.log(f"world/robot/{_name(m, B.mjOBJ_BODY, rb.base_body, 'body')}/annulus", rr.LineStrips3D(
            [_circle(sc.gains.R_min, z_floor), _circle(sc.gains.R_max, z_floor)],
            colors=[(255, 160, 0), (0, 170, 255)], labels=["R_min", "R_max"]), static=True)
        rec.log("world/path/desired", rr.LineStrips3D([sc.path.sample(PATH_SAMPLES)], colors=[(120, 120, 120)]),
                static=True)
        if sc.obstacles:
            quats = np.zeros((len(sc.obstacles), 4))  # wxyz, about z by each yaw
            for q, ob in zip(quats, sc.obstacles):
                mujoco.mju_axisAngle2Quat(q, np.array([0.0, 0.0, 1.0]), ob.yaw)
            rec.log("world/obstacles", rr.Boxes3D(
                centers=[ob.pos for ob in sc.obstacles], half_sizes=[ob.size for ob in sc.obstacles], quaternions=quat_wxyz_to_xyzw(quats),
                colors=[(190, 90, 50)], fill_mode=rr.components.FillMode.Solid,
                labels=[ob.name for ob in sc.obstacles]), static=True)
        for name, rgba, label in (("gripper", (214, 39, 40), "r_Ad"), ("base", (31, 119, 180), "r_Bd")):
            rec.log(f"world/reference/{name}", rr.Points3D([[0, 0, 0]], radii=0.025, colors=[rgba], labels=[label]),
                    static=True)
        for name, rgba in zip(TRAILS, ((44, 160, 44), (23, 190, 207), (214, 39, 40), (31, 119, 180))):
            rec.log(f"world/trails/{name}", rr.LineStrips3D.from_fields(colors=[rgba], radii=[0.004]), static=True)
        for entity, series in PANELS.items():
            colors = [BOUND_RGBA if s in BOUND_SERIES else SERIES_RGBA[i % 3] for i, s in enumerate(series)]
            rec.log(entity, rr.SeriesLines(names=list(series), colors=colors), static=True)

    def _log_events(self, t_ns: int, flags: tuple[bool, ...]) -> None:
        self.stream.set_time(TIMELINE, duration=np.timedelta64(t_ns, "ns"))
        for kind, was, now in zip(DISTURBANCE_KINDS, self._active, flags):
            if was != now:
                self.stream.log("events/disturbances", rr.TextLog(f"{kind} {'starts' if now else 'ends'}",
                                                                  level="WARN" if now else "INFO"))
        self._active = flags

    def _series(self, n: int) -> dict[str, np.ndarray]:
        """(n,) arrays of every series in PANELS, from the buffered frames."""
        tm = self._telem[:n]
        out = {name: tm[:, i] for name, i in T.items()}
        rel = self._rel[:n]  # the workspace sensor: wrist centre from the shoulder, base axes [m]
        out["P"] = np.linalg.norm(rel, axis=1)
        out["P_min"], out["P_max"] = np.full(n, self._P_bounds[0]), np.full(n, self._P_bounds[1])
        out["R"] = np.hypot(rel[:, 0], rel[:, 1])
        lo, hi = np.full(n, np.nan), np.full(n, np.nan)
        for i, dz in enumerate(rel[:, 2]):
            try:
                lo[i], hi[i] = kin.projected_bounds(*self._P_bounds, dz, self._r_singular)
            except ValueError:  # out of reach at this height: no bound
                pass
        out["R_min(z)"], out["R_max(z)"] = lo, hi
        out.update(zip(DISTURBANCE_KINDS, self._dist[:n].T))
        return out

    def _send(self) -> None:
        n, rec, cols = self._n, self.stream, self._columns
        times = [rr.TimeColumn(TIMELINE, duration=self._t_ns[:n].astype("timedelta64[ns]"))]
        for i, path in enumerate(self._body_paths):
            rec.send_columns(path, times, cols.transforms(self._b_pos[:n, i], quat_wxyz_to_xyzw(self._b_quat[:n, i])))
        tm = self._telem[:n]
        r_Ad = tm[:, [T["x_Ad"], T["y_Ad"], T["z_Ad"]]]
        r_Bd = np.column_stack([tm[:, T["x_Bd"]], tm[:, T["y_Bd"]], np.zeros(n)])
        rec.send_columns("world/reference/gripper", times, cols.transforms(r_Ad))
        rec.send_columns("world/reference/base", times, cols.transforms(r_Bd))
        base_floor = np.column_stack([self._base[:n, :2], np.full(n, 0.003)])
        for name, pts in zip(TRAILS, (self._wrist[:n], base_floor, r_Ad, r_Bd)):
            start = np.vstack([self._trail_end.get(name, pts[0])[None], pts[:-1]])
            self._trail_end[name] = pts[-1].copy()
            rec.send_columns(f"world/trails/{name}", times, cols.strip_rows(np.stack([start, pts], axis=1)))
        values = self._series(n)
        for entity, series in PANELS.items():
            rec.send_columns(entity, times, cols.scalar_rows(np.column_stack([values[s] for s in series])))
        self._n = 0
        # To a file alone, wait until the batch is written (the file then holds every frame sent so far);
        # with a viewer, do not wait: a slow or absent viewer must not stall the simulation.
        rec.flush(timeout_sec=0.0 if self._viewer else 1e38)
        self._last_send = time.perf_counter()


def make_recorder(rrd: str | None, spawn: bool, connect: str | None,
                  application_id: str = "mmsim") -> RerunRecorder | None:
    """A recorder for the sinks asked for, or None when none is (then nothing is logged at all).

    rrd: file to write; spawn: start a viewer and stream to it; connect: URL of a running viewer ("" for
    rerun's default, `DEFAULT_URL`). Any combination works. Raises MmsimError naming the sink that fails.
    """
    if rrd is None and not spawn and connect is None:
        return None
    return RerunRecorder(rrd=rrd, spawn=spawn, connect=connect, application_id=application_id)
