"""`VideoRecorder`: a run as a video, through the recorder seam (`mmsim.output.frames`).

Frames are taken in simulated time, decoupled from the physics and the control rate: frame k shows the
first control tick at or after k * speed / fps [s] (speed: simulated seconds per second of video), so a
video of a run of T simulated seconds has about T * fps / speed frames. When the ticks are further apart
than the frames, a tick's picture is repeated, so the video keeps time. The recorder poses its own MjData
from `Frame.qpos`, renders with MuJoCo offscreen (`gl`), draws the gripper path, the base path as the
planner builds it and both reference points into the scene (`scene`), writes the time and the workspace
margin on the frame (`overlay`) and encodes (`writers`). On end() (also after a failure or an interrupt)
the file gets every frame recorded until then.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco

from mmsim.errors import OutputError
from mmsim.output.frames import Frame, RunContext
from mmsim.output.video import scene as marks
from mmsim.output.video.gl import OffscreenRenderer
from mmsim.output.video.overlay import COLOURS, Overlay
from mmsim.output.video.writers import open_writer
from mmsim.scenario.types import WINDOW_KINDS

GRIPPER_REF = ("x_Ad", "y_Ad", "z_Ad")
BASE_REF = ("x_Bd", "y_Bd")


class VideoSettings(NamedTuple):
    path: str  # .mp4 or .gif
    fps: int = 30  # video frames per second
    width: int = 640  # [px]
    height: int = 360
    speed: float = 1.0  # simulated seconds per second of video


class VideoRecorder:
    """Records a run to settings.path (see the module docstring). `frames` counts the frames written."""

    def __init__(self, settings: VideoSettings, backend: str | None = None):
        self.settings, self.backend = settings, backend
        self.frames = 0
        self.error: str | None = None  # why the video could not be written (the run goes on)
        self._writer = self._renderer = None

    def begin(self, context: RunContext) -> None:
        s = self.settings
        sc = context.scenario
        self._P = (sc.workspace.P_min, sc.workspace.P_max)
        self._source_model = context.model  # timed obstacles show and hide through its geom colours
        self._renderer = r = OffscreenRenderer(context.model, s.width, s.height, self.backend)
        self._data = mujoco.MjData(r.model)
        marks.video_floor(r.model)
        path = sc.path.sample(marks.PATH_SEGMENTS + 1)
        marks.frame_task(path, r.model.vis.global_.fovy, s.width / s.height).apply(r.camera)
        self._path = marks.simplified(path)
        fields = {name: i for i, name in enumerate(context.telemetry_fields)}
        self._gripper_ref = [fields[n] for n in GRIPPER_REF] if all(n in fields for n in GRIPPER_REF) else None
        self._base_ref = [fields[n] for n in BASE_REF] if all(n in fields for n in BASE_REF) else None
        self._trail = marks.Trail()
        legend = [("gripper path", marks.PATH_RGBA)]
        if self._gripper_ref:
            legend.append(("gripper reference", marks.GRIPPER_REF_RGBA))
        if self._base_ref:
            legend += [("base path (planned)", marks.BASE_PATH_RGBA), ("base reference", marks.BASE_REF_RGBA)]
        legend = tuple((name, tuple(round(255 * c) for c in rgba[:3])) for name, rgba in legend)
        speed = "" if s.speed == 1 else f", played at {s.speed:g}x"
        self._overlay = Overlay(s.width, s.height, f"{sc.name} [{context.controller}]{speed}", legend)
        self._dt = s.speed / s.fps  # simulated time between frames [s]
        self._next_t = 0.0
        self._min_margin = math.inf
        try:
            self._writer = open_writer(s.path, s.fps, s.width, s.height, marks.COLOURS + COLOURS)
        except BaseException:  # no context left behind
            r.close()
            self._renderer = None
            raise

    def frame(self, frame: Frame) -> None:
        tm = frame.telemetry
        if self._base_ref is not None:
            bx, by = tm[self._base_ref[0]], tm[self._base_ref[1]]
            if math.isfinite(bx) and math.isfinite(by):
                self._trail.add(bx, by, marks.FLOOR_LIFT_M)
        w = frame.wrist_from_shoulder
        distance = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        margin = min(distance - self._P[0], self._P[1] - distance)
        self._min_margin = min(self._min_margin, margin)
        if frame.t + 1e-9 < self._next_t or self._writer is None:
            return
        image = None
        while frame.t + 1e-9 >= self._next_t:  # this tick is the picture of every frame due by now
            if image is None:
                image = self._picture(frame, margin)
            try:
                self._writer.write(image)
            except OSError as err:  # a full disk: say why at the end, and stop writing
                self._give_up(f"the video {self.settings.path} could not be written at t = {frame.t:.1f} s "
                              f"({err.strerror or err})")
                return
            self.frames += 1
            self._next_t = self.frames * self._dt

    def _give_up(self, why: str) -> None:
        self.error = why
        writer, self._writer = self._writer, None
        try:
            writer.discard()
        except OSError:
            pass

    def _picture(self, frame: Frame, margin: float):
        r, d = self._renderer, self._data
        d.qpos[:] = frame.qpos
        mujoco.mj_kinematics(r.model, d)
        mujoco.mj_camlight(r.model, d)
        r.model.geom_rgba[:] = self._source_model.geom_rgba
        r.update(d)
        sc = r.scene
        marks.add_polyline(sc, self._path, marks.PATH_WIDTH_PX, marks.PATH_RGBA)
        tm = frame.telemetry
        if self._gripper_ref is not None:
            ref = [tm[i] for i in self._gripper_ref]
            if all(math.isfinite(v) for v in ref):
                marks.add_sphere(sc, ref, marks.GRIPPER_REF_RADIUS_M, marks.GRIPPER_REF_RGBA)
        if self._base_ref is not None:
            marks.add_polyline(sc, self._trail.points, marks.BASE_PATH_WIDTH_PX, marks.BASE_PATH_RGBA)
            bx, by = tm[self._base_ref[0]], tm[self._base_ref[1]]
            if math.isfinite(bx) and math.isfinite(by):
                marks.add_disc(sc, bx, by, marks.BASE_REF_RADIUS_M, marks.BASE_REF_RGBA)
        active = tuple(name for name, on in zip(WINDOW_KINDS, frame.windows) if on)
        return self._overlay.draw(r.render(), frame.t, margin, self._min_margin, active)

    def end(self) -> None:
        """Close the file whole (OutputError if it could not be written; the frames up to a failure are kept
        only by a file that could be closed)."""
        writer, renderer = self._writer, self._renderer
        self._writer = self._renderer = None
        try:
            if writer is not None:
                try:
                    writer.close()
                except OSError as err:
                    self.error = f"the video {self.settings.path} could not be written ({err.strerror or err})"
                    try:
                        writer.discard()
                    except OSError:
                        pass
        finally:
            if renderer is not None:
                renderer.close()
        if self.error is not None:
            raise OutputError(self.error)

