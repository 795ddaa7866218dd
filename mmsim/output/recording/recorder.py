"""The rerun recorder: one run to an `.rrd` file, a spawned viewer, or a running viewer at a URL.

What is logged, on the timeline `sim_time` (duration, seconds of simulated time):

- static, once: every visual geom (group 2) under `world/robot/<body>/<geom>` in its body's frame; the
  desired gripper path `world/path/desired`; obstacles `world/obstacles`; the checked workspace and the arm's
  shell around the shoulder and the annulus [R_min, R_max] around the base (both ride on their body's frame);
- per frame (every `Rates.log_dt`): each body's pose `world/robot/<body>` (Transform3D, world frame), the two
  reference points `world/reference/{gripper,base}`, trail segments `world/trails/*` (the view shows them
  from the start to the time cursor, so they draw the base path as it is planned and the actual paths), and
  the time series `plots/<panel>` laid out like the paper's Figure 4 (`blueprint.PANELS`, those the
  controller's telemetry has);
- disturbance windows as `events/disturbances` text entries and 0/1 series.

Frames are buffered and sent with `send_columns` (about 20x cheaper than `rr.log` per frame) every
`SEND_PERIOD_S` of wall time or `batch_frames` frames, each batch waited for until written; `end()` sends the
rest and writes the file's footer. A run that is interrupted or fails (the runner calls `end()`; at
interpreter exit it is called if nobody did) leaves a valid file holding every logged frame; a killed
process loses at most the frames since the last batch.
"""

from __future__ import annotations

import atexit
import logging
import time
import uuid

import mujoco
import numpy as np
import rerun as rr

from mmsim.errors import MmsimError
from mmsim.model import workspace as wsp
from mmsim.output.frames import Frame, RunContext
from mmsim.output.recording.blueprint import BOUND_SERIES, TIMELINE, TRAILS, blueprint, panels_for
from mmsim.output.recording.columns import Columns
from mmsim.output.recording.shapes import circle, entity_name, geom_archetype, quat_wxyz_to_xyzw
from mmsim.scenario.types import WINDOW_KINDS

DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"  # where a spawned viewer listens (rerun's default)
VIEWER_FLUSH_TIMEOUT_S = 2.0  # end() waits at most this long for a viewer (gRPC) to take the data [s]
VISUAL_GROUP = 2  # Menagerie convention: visual geoms in group 2, collision geoms in group 3
# Batches: each has a fixed cost of a few ms (about 25 send_columns calls, a wait for the file; see
# benchmarks/bench_recording.py), so frames are sent once SEND_PERIOD_S of wall time has passed since the last
# batch (bounding the viewer's lag and what a killed process loses), or when the buffer of BATCH_FRAMES frames
# (20 s of simulated time at 50 Hz) is full.
BATCH_FRAMES = 1000
SEND_PERIOD_S = 0.25
PATH_SAMPLES = 500
BOUND_RGBA, SERIES_RGBA = (150, 150, 150, 255), ((31, 119, 180, 255), (214, 39, 40, 255), (44, 160, 44, 255))
_REFERENCES = ("x_Ad", "y_Ad", "z_Ad", "x_Bd", "y_Bd")


class RerunRecorder:
    """Logs one run to a dedicated `rr.RecordingStream` (the runner's Recorder: begin, frame, end)."""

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
            self.stream.set_sinks(*sinks)
        except (RuntimeError, ValueError) as err:  # e.g. a folder that does not exist, no viewer executable
            raise MmsimError(f"cannot record to {', '.join([rrd] * (rrd is not None) + urls)}: {err}") from err
        self._columns = Columns()
        self._n = 0  # frames in the buffer
        self._closed = False
        atexit.register(self.end)  # a run that raised past the runner still gets its buffer and footer written

    # ------------------------------------------------------------------------------------------
    def begin(self, context: RunContext) -> None:
        sc, m = context.scenario, context.model
        self._panels = panels_for(context.telemetry_fields)
        rec = self.stream
        rec.send_blueprint(blueprint(self._panels), make_active=True, make_default=True)
        rec.send_recording_name(sc.name)
        rec.send_property("mmsim", rr.AnyValues(scenario=sc.name, source=sc.source, controller=context.controller,
                                                ik=context.ik, seed=context.seed))
        self._log_static(context)
        B, nb = self.batch_frames, m.nbody - 1
        self._body_paths = [f"world/robot/{entity_name(m, mujoco.mjtObj.mjOBJ_BODY, b, 'body')}"
                            for b in range(1, m.nbody)]
        fields = context.telemetry_fields
        self._field = {name: i for i, name in enumerate(fields)}
        self._has_references = all(n in self._field for n in _REFERENCES)
        self._t_ns = np.zeros(B, dtype=np.int64)
        self._b_pos, self._b_quat = np.zeros((B, nb, 3)), np.zeros((B, nb, 4))
        self._telem = np.zeros((B, len(fields)))
        self._wrist, self._base, self._rel = np.zeros((B, 3)), np.zeros((B, 3)), np.zeros((B, 3))
        self._dist = np.zeros((B, len(WINDOW_KINDS)))
        self._active = (False,) * len(WINDOW_KINDS)
        self._trail_end: dict[str, np.ndarray] = {}  # last point of each trail, where its next segment starts
        self._P_bounds = (sc.workspace.P_min, sc.workspace.P_max)
        self._r_singular = context.shoulder_radius
        self._log_dt, self._next_log = context.rates.log_dt, 0.0
        self._last_send = time.perf_counter()

    def frame(self, f: Frame) -> None:
        if f.t < self._next_log - 1e-9:  # the runner calls every tick; log every log_dt of simulated time
            return
        self._next_log += self._log_dt
        k = self._n
        self._t_ns[k] = round(f.t * 1e9)
        self._b_pos[k], self._b_quat[k] = f.body_xpos, f.body_xquat
        self._telem[k] = f.telemetry
        self._wrist[k], self._base[k], self._rel[k] = f.wrist, f.base, f.wrist_from_shoulder
        self._dist[k] = f.windows
        if f.windows != self._active:
            self._log_events(int(self._t_ns[k]), f.windows)
        self._n = k + 1
        if self._n == self.batch_frames or time.perf_counter() - self._last_send > SEND_PERIOD_S:
            self._send()

    def end(self) -> None:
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
    def _log_static(self, cx: RunContext) -> None:
        m, sc, rec = cx.model, cx.scenario, self.stream
        B = mujoco.mjtObj
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for g in range(m.ngeom):
            shape = geom_archetype(m, g) if m.geom_group[g] == VISUAL_GROUP else None
            if shape is None:
                continue
            path = (f"world/robot/{entity_name(m, B.mjOBJ_BODY, m.geom_bodyid[g], 'body')}/"
                    f"{entity_name(m, B.mjOBJ_GEOM, g, 'geom')}")
            rec.log(path, shape, static=True)
        # Workspace bounds and the arm's shell, centred on the shoulder site, in its body's frame.
        s = cx.shoulder_site
        shoulder = f"world/robot/{entity_name(m, B.mjOBJ_BODY, m.site_bodyid[s], 'body')}/shoulder"
        rec.log(shoulder, rr.Transform3D(translation=m.site_pos[s]), static=True)
        wire = rr.components.FillMode.MajorWireframe
        rec.log(f"{shoulder}/workspace", rr.Ellipsoids3D(
            radii=[sc.workspace.P_min, sc.workspace.P_max], colors=[(255, 160, 0, 90), (0, 170, 255, 90)],
            fill_mode=wire, labels=["P_min", "P_max"]), static=True)
        rec.log(f"{shoulder}/shell", rr.Ellipsoids3D(
            radii=[cx.shell.P_min, cx.shell.P_max], colors=[(200, 200, 200, 40)] * 2, fill_mode=wire), static=True)
        # The projected annulus [R_min, R_max] on the floor around the base (the base only yaws).
        z_floor = 0.002 - cx.base_height_m
        rec.log(f"world/robot/{entity_name(m, B.mjOBJ_BODY, cx.base_body, 'body')}/annulus", rr.LineStrips3D(
            [circle(sc.gains.R_min, z_floor), circle(sc.gains.R_max, z_floor)],
            colors=[(255, 160, 0), (0, 170, 255)], labels=["R_min", "R_max"]), static=True)
        rec.log("world/path/desired", rr.LineStrips3D([sc.path.sample(PATH_SAMPLES)], colors=[(120, 120, 120)]),
                static=True)
        if sc.obstacles:
            rec.log("world/obstacles", rr.Boxes3D(
                centers=[ob.pos for ob in sc.obstacles], half_sizes=[ob.size for ob in sc.obstacles],
                quaternions=quat_wxyz_to_xyzw(np.array([ob.quat_wxyz for ob in sc.obstacles])),
                colors=[(190, 90, 50)], fill_mode=rr.components.FillMode.Solid,
                labels=[ob.name for ob in sc.obstacles]), static=True)
        for name, rgba, label in (("gripper", (214, 39, 40), "r_Ad"), ("base", (31, 119, 180), "r_Bd")):
            rec.log(f"world/reference/{name}", rr.Points3D([[0, 0, 0]], radii=0.025, colors=[rgba], labels=[label]),
                    static=True)
        for name, rgba in zip(TRAILS, ((44, 160, 44), (23, 190, 207), (214, 39, 40), (31, 119, 180))):
            rec.log(f"world/trails/{name}", rr.LineStrips3D.from_fields(colors=[rgba], radii=[0.004]), static=True)
        for entity, series in self._panels.items():
            colors = [BOUND_RGBA if s in BOUND_SERIES else SERIES_RGBA[i % 3] for i, s in enumerate(series)]
            rec.log(entity, rr.SeriesLines(names=list(series), colors=colors), static=True)

    def _log_events(self, t_ns: int, flags: tuple[bool, ...]) -> None:
        self.stream.set_time(TIMELINE, duration=np.timedelta64(t_ns, "ns"))
        for kind, was, now in zip(WINDOW_KINDS, self._active, flags):
            if was != now:
                self.stream.log("events/disturbances", rr.TextLog(f"{kind} {'starts' if now else 'ends'}",
                                                                  level="WARN" if now else "INFO"))
        self._active = flags

    def _series(self, n: int) -> dict[str, np.ndarray]:
        """(n,) arrays of every series of the panels, from the buffered frames."""
        tm = self._telem[:n]
        out = {name: tm[:, i] for name, i in self._field.items()}
        rel = self._rel[:n]  # the workspace sensor: wrist centre from the shoulder, base axes [m]
        out["P"] = np.linalg.norm(rel, axis=1)
        out["P_min"], out["P_max"] = np.full(n, self._P_bounds[0]), np.full(n, self._P_bounds[1])
        out["R"] = np.hypot(rel[:, 0], rel[:, 1])
        out["R_min(z)"], out["R_max(z)"] = wsp.projected_bounds(*self._P_bounds, rel[:, 2], self._r_singular)
        out.update(zip(WINDOW_KINDS, self._dist[:n].T))
        return out

    def _send(self) -> None:
        n, rec, cols = self._n, self.stream, self._columns
        times = [rr.TimeColumn(TIMELINE, duration=self._t_ns[:n].astype("timedelta64[ns]"))]
        for i, path in enumerate(self._body_paths):
            rec.send_columns(path, times, cols.transforms(self._b_pos[:n, i], quat_wxyz_to_xyzw(self._b_quat[:n, i])))
        base_floor = np.column_stack([self._base[:n, :2], np.full(n, 0.003)])
        trails = {"wrist": self._wrist[:n], "base": base_floor}
        if self._has_references:
            tm, f = self._telem[:n], self._field
            r_Ad = tm[:, [f["x_Ad"], f["y_Ad"], f["z_Ad"]]]
            r_Bd = np.column_stack([tm[:, f["x_Bd"]], tm[:, f["y_Bd"]], np.zeros(n)])
            rec.send_columns("world/reference/gripper", times, cols.transforms(r_Ad))
            rec.send_columns("world/reference/base", times, cols.transforms(r_Bd))
            trails.update(gripper_reference=r_Ad, base_reference=r_Bd)
        for name, pts in trails.items():
            start = np.vstack([self._trail_end.get(name, pts[0])[None], pts[:-1]])
            self._trail_end[name] = pts[-1].copy()
            rec.send_columns(f"world/trails/{name}", times, cols.strip_rows(np.stack([start, pts], axis=1)))
        values = self._series(n)
        for entity, series in self._panels.items():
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
