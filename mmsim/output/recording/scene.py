"""The static part of a recording, logged once: the robot's visual geoms in their bodies' frames, the
workspace bounds and the arm's shell around the shoulder, the projected annulus [R_min, R_max] around the
base, the desired gripper path, the obstacles, the reference points' and trails' styles, and the series'
names and colours."""

from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

from mmsim.output.frames import RunContext
from mmsim.output.recording.blueprint import TRAIL_RGB, TRAILS, series_colors
from mmsim.output.recording.shapes import circle, entity_name, geom_archetype, quat_wxyz_to_xyzw

VISUAL_GROUP = 2  # Menagerie convention: visual geoms in group 2, collision geoms in group 3
PATH_SAMPLES = 500  # points of the desired path's line strip
# The workspace's inner and outer bounds in the scene: greys, as the bounds in the plots; colours are for paths.
BOUND_MIN_RGBA, BOUND_MAX_RGBA = (80, 80, 80, 160), (150, 150, 150, 160)


def log_static_scene(rec, cx: RunContext, panels: dict[str, tuple[str, ...]], tool=None) -> None:
    """Log, once and static, what does not move (see `recorder`'s docstring) to rec (a stream or a tee);
    tool: a `tool.ToolLayer` whose static part goes too, or None."""
    m, sc = cx.model, cx.scenario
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
        radii=[sc.workspace.P_min, sc.workspace.P_max], colors=[BOUND_MIN_RGBA, BOUND_MAX_RGBA],
        fill_mode=wire, labels=["P_min", "P_max"]), static=True)
    rec.log(f"{shoulder}/shell", rr.Ellipsoids3D(
        radii=[cx.shell.P_min, cx.shell.P_max], colors=[(200, 200, 200, 40)] * 2, fill_mode=wire), static=True)
    # The projected annulus [R_min, R_max] on the floor around the base (the base only yaws).
    z_floor = 0.002 - cx.base_height_m
    rec.log(f"world/robot/{entity_name(m, B.mjOBJ_BODY, cx.base_body, 'body')}/annulus", rr.LineStrips3D(
        [circle(sc.gains.R_min, z_floor), circle(sc.gains.R_max, z_floor)],
        colors=[BOUND_MIN_RGBA, BOUND_MAX_RGBA], labels=["R_min", "R_max"]), static=True)
    rec.log("world/path/desired", rr.LineStrips3D([sc.path.sample(PATH_SAMPLES)], colors=[(120, 120, 120)]),
            static=True)
    if sc.obstacles:
        rec.log("world/obstacles", rr.Boxes3D(
            centers=[ob.pos for ob in sc.obstacles], half_sizes=[ob.size for ob in sc.obstacles],
            quaternions=quat_wxyz_to_xyzw(np.array([ob.quat_wxyz for ob in sc.obstacles])),
            colors=[(190, 90, 50)], fill_mode=rr.components.FillMode.Solid,
            labels=[ob.name for ob in sc.obstacles]), static=True)
    for name, label in (("gripper", "r_Ad"), ("base", "r_Bd")):
        rgba = TRAIL_RGB[f"{name}_reference"]
        rec.log(f"world/reference/{name}", rr.Points3D([[0, 0, 0]], radii=0.025, colors=[rgba], labels=[label]),
                static=True)
    for name in TRAILS:  # a reference's trail wider than its actual path's, so both show where they overlap
        radius = 0.014 if name.endswith("_reference") else 0.006
        rec.log(f"world/trails/{name}", rr.LineStrips3D.from_fields(colors=[TRAIL_RGB[name]], radii=[radius]),
                static=True)
    for entity, series in panels.items():
        rec.log(entity, rr.SeriesLines(names=list(series), colors=series_colors(series)), static=True)
    if tool is not None:
        tool.static(rec)

