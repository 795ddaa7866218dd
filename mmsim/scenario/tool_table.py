"""The scenario's `[tool]` table: the tool's whole pose along the path (scenarios/README.md, docs/orientation.md).

    [tool]
    offset = [0.0, 0.0, 0.15]      # the tool point in the tool frame [m] (default: the gripper site)
    k_O = 4.0                      # orientation gain [1/s]

    [tool.orientation]
    type = "normal"                # fixed (rpy_deg) | tangent (roll_deg) | normal (normal, roll_deg) | keyframes
    normal = [0.0, 0.0, 1.0]
    roll_deg = 0.0

With it, [path] is the tool point's path, and the scenario's path becomes the wrist centre's (`ToolPath`).
Schema checks only, like the rest of the loader; the robot's checks (the wrist's reach and its joints'
limits) are `mmsim.scenario.tool_feasibility`.
"""

from __future__ import annotations

import math

from mmsim.errors import PathError, ScenarioError
from mmsim.model.rotations import rpy_matrix
from mmsim.paths import Path
from mmsim.paths.orientation import (FixedOrientation, KeyframeOrientation, NormalOrientation, Orientation,
                                     TangentOrientation)
from mmsim.paths.tool import ToolPath
from mmsim.scenario.toml_table import Table
from mmsim.scenario.types import GRIPPER_OFFSET_M, Rates, ToolTask

MAX_OFFSET_M = 1.0  # [m] a tool point farther from the wrist centre is not a tool the Puma carries
# The path's tangent must stay at least this far from a `normal` orientation's normal [deg]: the tool's
# x axis is the tangent projected on the surface.
MIN_TANGENT_TO_NORMAL_DEG = 10.0
CHECK_SAMPLES = 501  # path samples at which a profile's conditions are checked
MIN_HORIZONTAL_SPEED = 1e-6  # the wrist path's horizontal speed, as the loader asks of [path]


def _rpy(t: Table, key: str):
    roll, pitch, yaw = t.vec(key, 3)
    return rpy_matrix(math.radians(roll), math.radians(pitch), math.radians(yaw))


def _keyframes(t: Table, tool_path: Path) -> KeyframeOrientation:
    tables = t.array("keyframes")
    if len(tables) < 2:
        t.fail("keyframes", f"needs at least 2 keyframes ([[tool.orientation.keyframes]]), got {len(tables)}")
    s, rotations = [], []
    for k in tables:
        k.allow(("s", "rpy_deg"))
        s.append(k.num("s", ge=0.0, le=tool_path.s_end))
        rotations.append(_rpy(k, "rpy_deg"))
    try:
        return KeyframeOrientation(s, rotations)
    except PathError as e:
        field = "keyframes" if e.index is None else f"keyframes[{e.index}]"
        if "must be greater" in e.message:
            field += ".s"
        t.fail(field, e.message)


def _normal(t: Table, tool_path: Path) -> NormalOrientation:
    normal = t.vec("normal", 3)
    if not any(normal):  # a direction: any length but zero (normalised after scaling, so 1e-300 or 1e300 too)
        t.fail("normal", "must not be the zero vector")
    orientation = NormalOrientation(normal, math.radians(t.num("roll_deg", 0.0)))
    s_all = [tool_path.s_end * i / (CHECK_SAMPLES - 1) for i in range(CHECK_SAMPLES)]
    share = [orientation.in_plane_share(tool_path.first_derivative(s).tolist()) for s in s_all]
    worst = min(range(len(share)), key=share.__getitem__)
    if share[worst] < math.sin(math.radians(MIN_TANGENT_TO_NORMAL_DEG)):
        angle = math.degrees(math.asin(min(1.0, share[worst])))
        t.fail("normal", f"the path's tangent comes within {angle:.1f} deg of the normal at s = {s_all[worst]:.3g}; "
                         f"it must stay at least {MIN_TANGENT_TO_NORMAL_DEG:g} deg from it (the tool's x axis is "
                         "the tangent projected on the surface)")
    return orientation


_ORIENTATIONS = {
    "fixed": (("rpy_deg",), lambda t, p: FixedOrientation(_rpy(t, "rpy_deg"))),
    "tangent": (("roll_deg",), lambda t, p: TangentOrientation(math.radians(t.num("roll_deg", 0.0)))),
    "normal": (("normal", "roll_deg"), _normal),
    "keyframes": (("keyframes",), _keyframes),
}


def _orientation(t: Table, tool_path: Path) -> Orientation:
    kind = t.choice("type", _ORIENTATIONS)
    keys, build = _ORIENTATIONS[kind]
    t.allow(("type",) + keys)
    return build(t, tool_path)


def parse_tool(t: Table, tool_path: Path, rates: Rates) -> ToolTask:
    """The ToolTask of a `[tool]` table whose [path] is `tool_path` (the tool point's)."""
    t.allow(("offset", "k_O", "orientation"))
    offset = t.vec("offset", 3, GRIPPER_OFFSET_M)
    if math.hypot(*offset) > MAX_OFFSET_M:
        t.fail("offset", f"puts the tool point {math.hypot(*offset):.3g} m from the wrist centre; at most "
                         f"{MAX_OFFSET_M:g} m")
    k_O = t.num("k_O", ToolTask.k_O, gt=0.0)
    if k_O * rates.ctrl_dt >= 1.0:
        t.fail("k_O", f"k_O * rates.ctrl_dt must be < 1 for a stable sampled loop, got {k_O} * {rates.ctrl_dt} = "
                      f"{k_O * rates.ctrl_dt:.3g}")
    orientation = _orientation(t.sub("orientation", None, required=True), tool_path)
    path = ToolPath(tool_path, orientation, offset)
    if path.min_horizontal_speed() <= MIN_HORIZONTAL_SPEED:
        raise ScenarioError(t.source, t.prefix, "the wrist centre's path (the tool path less the turned offset) "
                            "stops moving horizontally somewhere; the virtual vehicle needs its speed > 0")
    return ToolTask(path=path, k_O=k_O)
