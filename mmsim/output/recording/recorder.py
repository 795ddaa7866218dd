"""The rerun recorder: one run to an `.rrd` file, a spawned viewer, a running viewer at a URL, and rerun's web
viewer served from this process (`viewers` checks each before the run), in any combination.

What is logged, on the timeline `sim_time` (duration, seconds of simulated time):

- static, once: every visual geom (group 2) under `world/robot/<body>/<geom>` in its body's frame; the
  desired gripper path `world/path/desired`; obstacles `world/obstacles`; the checked workspace and the arm's
  shell around the shoulder and the annulus [R_min, R_max] around the base (both ride on their body's frame);
- per frame (every `Rates.log_dt`): each body's pose `world/robot/<body>` (Transform3D, world frame), the two
  reference points `world/reference/{gripper,base}`, trail segments `world/trails/*` (the view shows them
  from the start to the time cursor, so they draw the base path as it is planned and the actual paths), and
  the time series `plots/<panel>` laid out like the paper's Figure 4 (`blueprint.PANELS`, those the
  controller's telemetry has);
- disturbance windows as `events/disturbances` text entries and 0/1 series; a tool task's frames (`tool`).

Frames are buffered and sent with `send_columns` (about 20x cheaper than `rr.log` per frame) every
`SEND_PERIOD_S` of wall time or `batch_frames` frames, each batch waited for until written; `end()` sends the
rest and writes the file's footer. A run that is interrupted or fails (the runner calls `end()`; at
interpreter exit it is called if nobody did) leaves a valid file holding every logged frame; a killed
process loses at most the frames since the last batch.
"""

from __future__ import annotations

import atexit
import logging
import os
import shutil
import time
import urllib.parse
import uuid
from collections.abc import Callable

import mujoco
import numpy as np
import rerun as rr

from mmsim.errors import MmsimError, OutputError
from mmsim.model import workspace as wsp
from mmsim.output.frames import Frame, RunContext
from mmsim.output.recording.blueprint import TIMELINE, blueprint, panels_for, scene_eye
from mmsim.output.recording.columns import Columns
from mmsim.output.recording.scene import PATH_SAMPLES, log_static_scene
from mmsim.output.recording.shapes import entity_name, quat_wxyz_to_xyzw
from mmsim.output.recording.tool import SERIES as TOOL_SERIES, ToolLayer
from mmsim.output.recording.viewers import (DEFAULT_GRPC_PORT, Viewer, Watch, connect_viewer, serve_ports,
                                            spawn_viewer)
from mmsim.scenario.types import WINDOW_KINDS

VIEWER_FLUSH_TIMEOUT_S = 2.0  # end() waits at most this long for a viewer (gRPC) to take the data [s]
# The file: waited for FILE_WAIT_S at a time, given up when it is on a full disk or has not grown for FILE_STALL_S.
FILE_WAIT_S = 0.5
FILE_STALL_S = 30.0
# Batches: each has a fixed cost of a few ms (about 25 send_columns calls, a wait for the file; see
# benchmarks/bench_recording.py), so frames are sent once SEND_PERIOD_S of wall time has passed since the last
# batch (bounding the viewer's lag and what a killed process loses), or when the buffer of BATCH_FRAMES frames
# (20 s of simulated time at 50 Hz) is full.
BATCH_FRAMES = 1000
SEND_PERIOD_S = 0.25
_REFERENCES = ("x_Ad", "y_Ad", "z_Ad", "x_Bd", "y_Bd")


class RerunRecorder:
    """Logs one run (the runner's Recorder: begin, frame, end) to one `rr.RecordingStream` per kind of sink,
    all with the same recording id: the file, the viewers (`viewers.Viewer`, checked before), and the web
    viewer this process serves. A viewer that goes away costs one warning; the file still gets everything."""

    def __init__(self, rrd: str | None = None, viewers: tuple[Viewer, ...] = (), serve: tuple[int, int] | None = None,
                 application_id: str = "mmsim", batch_frames: int = BATCH_FRAMES,
                 warn: Callable[[str], None] | None = None):
        """rrd: file to write; viewers: gRPC endpoints that answered; serve: (web page port, gRPC port) to serve
        the run on from this process (`serving_url` is the page to open; `close()` stops it); warn: gets one
        line when a viewer goes away (default: the `mmsim` logger)."""
        self.rrd, self.viewers, self.batch_frames = rrd, tuple(viewers), int(batch_frames)
        self.warn = warn or logging.getLogger("mmsim").warning
        self.serving_url: str | None = None
        recording_id = uuid.uuid4()

        def stream() -> rr.RecordingStream:
            s = rr.RecordingStream(application_id, recording_id=recording_id)
            s.set_log_time_enabled(False)  # sim_time is the only timeline
            s.set_log_tick_enabled(False)
            return s

        self._file = self._viewers = self._server = None
        try:
            if rrd is not None:
                self._file = stream()
                self._file.set_sinks(rr.FileSink(rrd))
            if viewers:
                self._viewers = stream()
                self._viewers.set_sinks(*(rr.GrpcSink(v.url) for v in viewers))
            if serve is not None:
                self._server = stream()
                grpc_url = self._server.serve_grpc(grpc_port=serve[1])
                rr.serve_web_viewer(web_port=serve[0], open_browser=False, connect_to=grpc_url)
                self.serving_url = f"http://127.0.0.1:{serve[0]}/?url={urllib.parse.quote(grpc_url, safe='')}"
        except (RuntimeError, ValueError) as err:  # e.g. a folder that does not exist, a port in use
            self._disconnect_all()
            where = ([rrd] if rrd else []) + [v.url for v in viewers] + ([f"port {serve[0]}"] if serve else [])
            raise MmsimError(f"cannot record to {', '.join(where)}: {err}") from err
        self._streams = [s for s in (self._file, self._viewers, self._server) if s is not None]
        self.stream = self._streams[0]
        self._tee = _Tee(self._streams)
        self._watches = [Watch(v) for v in viewers]
        self._columns = Columns()
        self._n = 0  # frames in the buffer
        self._t_last = 0.0  # simulated time of the last frame [s]
        self.file_error: str | None = None  # why the .rrd could not be written (the run and the viewers go on)
        self._closed = False
        atexit.register(self.close)  # a run that raised past the runner still gets its buffer and footer written

    # ------------------------------------------------------------------------------------------
    def begin(self, context: RunContext) -> None:
        sc, m = context.scenario, context.model
        self._tool = ToolLayer.of(context, self.batch_frames)  # a tool task's frames and errors, else None
        self._panels = panels_for(context.telemetry_fields + (TOOL_SERIES if self._tool else ()))
        start = np.array([[*sc.start.base_pose[:2], 0.0]])
        layout = blueprint(self._panels, eye=scene_eye(np.vstack([sc.path.sample(PATH_SAMPLES), start])))
        for rec in self._streams:
            rec.send_blueprint(layout, make_active=True, make_default=True)
            rec.send_recording_name(sc.name)
            rec.send_property("mmsim", rr.AnyValues(scenario=sc.name, source=sc.source, controller=context.controller,
                                                    ik=context.ik, seed=context.seed))
        log_static_scene(self._tee, context, self._panels, self._tool)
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
        self._t_last = f.t
        k = self._n
        self._t_ns[k] = round(f.t * 1e9)
        self._b_pos[k], self._b_quat[k] = f.body_xpos, f.body_xquat
        self._telem[k] = f.telemetry
        self._wrist[k], self._base[k], self._rel[k] = f.wrist, f.base, f.wrist_from_shoulder
        self._dist[k] = f.windows
        if self._tool:
            self._tool.frame(k, f)
        if f.windows != self._active:
            self._log_events(int(self._t_ns[k]), f.windows)
        self._n = k + 1
        if self._n == self.batch_frames or time.perf_counter() - self._last_send > SEND_PERIOD_S:
            self._send()

    def end(self) -> None:
        """Send what is buffered, close the file (with its footer) and the viewers' streams; keep serving."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._n:
                self._send()
            self._flush_file()  # blocks until written
            self._check_viewers()
            for rec in (self._viewers, self._server):
                if rec is not None:
                    try:
                        rec.flush(timeout_sec=VIEWER_FLUSH_TIMEOUT_S)
                    except Exception:  # rerun's timeout: a slow or absent viewer must not fail the run
                        if not any(w.warned for w in self._watches):  # said once already
                            self.warn(f"the rerun viewer did not take all data within {VIEWER_FLUSH_TIMEOUT_S:g} s")
        finally:
            for w in self._watches:
                w.stop()
            for rec in (self._file, self._viewers):
                if rec is not None:
                    rec.disconnect()  # closes the file with its footer
            if self._server is None:
                atexit.unregister(self.close)  # nothing left to close
        if self.file_error is not None:
            raise OutputError(self.file_error)

    def close(self) -> None:
        """end(), then stop serving (the web viewer's data goes with it)."""
        try:
            self.end()
        finally:
            atexit.unregister(self.close)
            if self._server is not None:
                self._server.disconnect()
                self._server = None

    def _disconnect_all(self) -> None:
        for rec in (self._file, self._viewers, self._server):
            if rec is not None:
                rec.disconnect()

    def _check_viewers(self) -> None:
        """One warning for each viewer that has gone away (the streams to it go on: rerun drops the data)."""
        for w in self._watches:
            if not w.warned and (w.gone or (self._closed and w.check())):
                w.warned = True
                keeps = f"; {self.rrd} keeps every frame" if self.rrd else ""
                self.warn(f"the rerun viewer at {w.viewer.url} went away at t = {self._t_last:.1f} s; "
                          f"the run goes on{keeps}")

    # ------------------------------------------------------------------------------------------
    def _log_events(self, t_ns: int, flags: tuple[bool, ...]) -> None:
        self._tee.set_time(TIMELINE, duration=np.timedelta64(t_ns, "ns"))
        for kind, was, now in zip(WINDOW_KINDS, self._active, flags):
            if was != now:
                self._tee.log("events/disturbances", rr.TextLog(f"{kind} {'starts' if now else 'ends'}",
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
        if self._tool:
            out.update(self._tool.series(n))
        return out

    def _send(self) -> None:
        n, rec, cols = self._n, self._tee, self._columns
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
        if self._tool:
            self._tool.send(rec, times, cols, n)
        values = self._series(n)
        for entity, series in self._panels.items():
            rec.send_columns(entity, times, cols.scalar_rows(np.column_stack([values[s] for s in series])))
        self._n = 0
        # Wait until the file has the batch (it then holds every frame sent so far); do not wait for a viewer:
        # a slow or absent viewer must not stall the simulation.
        for stream in self._streams:
            if stream is not self._file:
                stream.flush(timeout_sec=0.0)
        self._flush_file()
        self._check_viewers()
        self._last_send = time.perf_counter()

    def _flush_file(self) -> None:
        """Wait until the file has everything sent; if its writer has stopped (a full disk, a file-size limit),
        say why once and go on without the file (the viewers keep streaming)."""
        if self._file is None:
            return
        try:
            self._wait_for_file()
        except RuntimeError as err:
            self._give_up_file(err)
        except _FileStuck as stuck:
            self._give_up_file(stuck, stuck=True)

    def _wait_for_file(self) -> None:
        """Return once the file has everything sent. RuntimeError: its writer stopped and said so; _FileStuck: it
        stopped without saying so (rerun then waits forever), seen as no room left or no growth for FILE_STALL_S."""
        size, since = _size(self.rrd), time.monotonic()
        while True:
            t0 = time.monotonic()
            try:
                self._file.flush(timeout_sec=FILE_WAIT_S)
                return
            except RuntimeError:
                if time.monotonic() - t0 < 0.9 * FILE_WAIT_S:  # not a timeout: the writer stopped
                    raise
            now = _size(self.rrd)
            if now != size:
                size, since = now, time.monotonic()
            elif _disk_full(self.rrd):
                raise _FileStuck("the disk is full")
            elif time.monotonic() - since > FILE_STALL_S:
                raise _FileStuck(f"rerun: nothing written for {FILE_STALL_S:g} s")

    def _give_up_file(self, err: Exception, stuck: bool = False) -> None:
        """Go on without the file, with `file_error` saying why."""
        file, self._file = self._file, None
        self._streams.remove(file)
        self._tee.streams = self._streams
        if stuck:
            _abandon(file)
        else:
            try:
                file.disconnect()
            except Exception:  # it is gone already; the reason is what matters
                pass
        why = str(err) if stuck else ("the disk is full" if _disk_full(self.rrd)
                                      else f"rerun: {' '.join(str(err).split())}")
        self.file_error = (f"the recording {self.rrd} could not be written past t = {self._t_last:.1f} s ({why}); "
                           "it holds the frames written until then")


class _FileStuck(Exception):
    """The file's writer stopped with data still to write, and rerun's flush waits for it forever."""


def _size(path: str) -> int | None:
    try:
        return os.stat(path).st_size
    except OSError:
        return None


def _disk_full(path: str) -> bool:
    try:
        return shutil.disk_usage(os.path.dirname(os.path.abspath(path))).free == 0
    except OSError:
        return False


def _abandon(stream: rr.RecordingStream) -> None:
    """Leave a stream whose file writer is stuck: rerun waits for it forever in a flush that cannot end
    (its writer stopped with a flush queued), and so would disconnecting or dropping the stream and rerun's
    exit hook (it disconnects every stream). The stream is kept for the life of the process, never freed, and
    rerun's exit hook is taken off: mmsim closes its other streams itself (`end`, `close`)."""
    import ctypes

    ctypes.pythonapi.Py_IncRef(ctypes.py_object(stream))  # never freed: freeing it would wait for the writer
    rr.unregister_shutdown()


class _Tee:
    """The recorder's logging calls, made on every stream."""

    def __init__(self, streams: list[rr.RecordingStream]):
        self.streams = streams

    def log(self, *args, **kw) -> None:
        for s in self.streams:
            s.log(*args, **kw)

    def send_columns(self, *args, **kw) -> None:
        for s in self.streams:
            s.send_columns(*args, **kw)

    def set_time(self, *args, **kw) -> None:
        for s in self.streams:
            s.set_time(*args, **kw)


def make_recorder(rrd: str | None, spawn: bool, connect: str | None, serve: int | None = None,
                  application_id: str = "mmsim", warn: Callable[[str], None] | None = None,
                  spawn_port: int = DEFAULT_GRPC_PORT) -> RerunRecorder | None:
    """A recorder for the sinks asked for, or None when none is (then nothing is logged at all).

    rrd: file to write; spawn: start a native viewer on spawn_port (or use the one listening there) and
    stream to it; connect: a running viewer's URL or port ("" for rerun's default); serve: the web page's
    port (0: any free one) to serve rerun's web viewer on from this process. Any combination works. Every
    viewer is checked first: UsageError (bad input) when one cannot be had, MmsimError for a sink that fails.
    """
    if rrd is None and not spawn and connect is None and serve is None:
        return None
    viewers = [connect_viewer(connect)] if connect is not None else []
    viewers += [spawn_viewer(spawn_port)] if spawn else []
    viewers = list({v.url: v for v in viewers}.values())  # --spawn and --connect to the same viewer: once
    ports = serve_ports(serve) if serve is not None else None
    return RerunRecorder(rrd=rrd, viewers=tuple(viewers), serve=ports, application_id=application_id, warn=warn)
