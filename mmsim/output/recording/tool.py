"""A tool task in the recording (docs/orientation.md): what the recorder adds when the scenario has a [tool].

- static: the tool point's path `world/tool/path`, and the task's frames along it every FRAME_SPACING_M
  (`world/tool/frames`: the x, y, z axes as red, green and blue arrows);
- per frame: the simulated tool frame `world/tool/actual` (the gripper site's axes at the tool point) and the
  frame the task asks for where the tool is, `world/tool/desired` (at s*, the wrist path's point nearest the
  actual wrist centre), each drawn as its axes;
- the series `orientation_error_deg` (the angle of R(s*)^T R_actual) and `tool_path_error_m` (the tool point's
  distance to the tool path), measured as `mmsim.output.orientation` does for the summary.
"""

from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

from mmsim.model.rotations import rotation_angle
from mmsim.output.frames import Frame, RunContext
from mmsim.output.orientation import NearestTracker
from mmsim.output.recording.shapes import quat_wxyz_to_xyzw
from mmsim.paths.tracking import PathSamples

FRAME_SPACING_M = 0.25  # [m] of path between the task's frames drawn along it
AXIS_LENGTH_M = 0.08  # the drawn frames' axes [m]
AXIS_RGB = ((220, 40, 40), (40, 180, 40), (40, 80, 220))  # x, y, z
TOOL_PATH_RGB = (190, 120, 30)
SERIES = ("orientation_error_deg", "tool_path_error_m")


class ToolLayer:
    """The tool task's part of one recording (the module docstring); `of` gives None without a task."""

    @classmethod
    def of(cls, context: RunContext, batch: int) -> ToolLayer | None:
        return None if context.scenario.tool is None else cls(context, batch)

    def __init__(self, context: RunContext, batch: int):
        sc, m = context.scenario, context.model
        self.path = sc.tool.path
        self.offset = np.asarray(self.path.offset)
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "gripper")
        self._body = int(m.site_bodyid[site]) - 1  # index into Frame.body_xquat (the world is left out)
        self._site_quat = m.site_quat[site].copy()  # the site's frame in its body's
        self._wrist = NearestTracker(PathSamples(self.path), sc.start.s_A)
        self._tool = NearestTracker(PathSamples(self.path.tool), sc.start.s_A)
        self._pos = np.zeros((batch, 2, 3))  # actual, desired tool point [m]
        self._quat = np.zeros((batch, 2, 4))  # actual, desired (w, x, y, z)
        self._values = np.zeros((batch, len(SERIES)))

    def static(self, rec) -> None:
        tool = self.path.tool
        rec.log("world/tool/path", rr.LineStrips3D([tool.sample(500)], colors=[TOOL_PATH_RGB]), static=True)
        n = max(2, int(round(tool.horizontal_length() / FRAME_SPACING_M)) + 1)
        s = np.linspace(0.0, tool.s_end, n)
        origins = np.array([tool.position(v) for v in s])
        R = np.array([self.path.rotation(float(v)) for v in s])  # (n, 3, 3)
        rec.log("world/tool/frames", rr.Arrows3D(
            origins=np.repeat(origins, 3, axis=0), vectors=AXIS_LENGTH_M * R.transpose(0, 2, 1).reshape(-1, 3),
            colors=AXIS_RGB * n), static=True)
        for name in ("actual", "desired"):
            rec.log(f"world/tool/{name}", rr.TransformAxes3D(AXIS_LENGTH_M * (1.5 if name == "actual" else 1.0)),
                    static=True)

    def frame(self, k: int, f: Frame) -> None:
        q = np.empty(4)
        mujoco.mju_mulQuat(q, f.body_xquat[self._body], self._site_quat)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, q)
        R = R.reshape(3, 3)
        s = self._wrist.nearest(self.path, f.wrist)
        R_d = self.path.rotation(s)
        tool_point = f.wrist + R @ self.offset
        self._pos[k, 0], self._quat[k, 0] = tool_point, q
        self._pos[k, 1] = self.path.tool.position(s)
        mujoco.mju_mat2Quat(self._quat[k, 1], R_d.ravel())
        nearest = self.path.tool.position(self._tool.nearest(self.path.tool, tool_point))
        self._values[k] = np.degrees(rotation_angle(R_d.T @ R)), np.linalg.norm(tool_point - nearest)

    def send(self, rec, times: list, columns, n: int) -> None:
        for i, name in enumerate(("actual", "desired")):
            rec.send_columns(f"world/tool/{name}", times,
                             columns.transforms(self._pos[:n, i], quat_wxyz_to_xyzw(self._quat[:n, i])))

    def series(self, n: int) -> dict[str, np.ndarray]:
        return {name: self._values[:n, i] for i, name in enumerate(SERIES)}
