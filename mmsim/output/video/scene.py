"""What a video shows besides the robot: a fixed camera that frames the whole task, and the paths and
reference points drawn into MuJoCo's scene as user geoms (mjv_initGeom, mjv_connector).

World frame, metres. The camera is MuJoCo's free camera (lookat, distance, azimuth, elevation in degrees).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np

ELEVATION_DEG = -30.0  # looking down on the floor at this angle
AZIMUTHS_DEG = tuple(range(0, 360, 15))  # the directions tried; the one that shows the task largest wins
PREFERRED_AZIMUTH_DEG = 150.0  # the scene's own default view, among equally good ones
REACH_M = 0.7  # the robot around the gripper path: the base centre is within P_max of the wrist, plus its radius
ROBOT_TOP_M = 1.55  # above the floor: the shoulder (1.32 m) and the upper arm around it
FIT_MARGIN = 1.03  # room around the framed box

PATH_RGBA = (1.0, 0.82, 0.2, 1.0)  # the desired gripper path
# The base path as the planner built it (the base reference's trail) and the base reference: magenta, which the
# floor's dark blue checks (the scene's groundplane) and the yellow and red marks do not have.
BASE_PATH_RGBA = (0.95, 0.35, 0.9, 0.95)
GRIPPER_REF_RGBA = (1.0, 0.25, 0.1, 1.0)
BASE_REF_RGBA = (0.95, 0.35, 0.9, 1.0)
# in 0-255, for a GIF's palette: the marks and a darker shade of each (lit from the side)
COLOURS = tuple(tuple(round(255 * f * c) for c in rgba[:3]) for rgba in (PATH_RGBA, BASE_PATH_RGBA, GRIPPER_REF_RGBA)
                for f in (1.0, 0.7))
GRIPPER_REF_RADIUS_M = 0.025  # a sphere
BASE_REF_RADIUS_M = 0.06  # a disc on the floor
FLOOR_LIFT_M = 0.01  # what is drawn on the floor floats this high, clear of it
PATH_WIDTH_PX = 3  # paths are lines (a tube of capsules costs ten times more to render in software)
BASE_PATH_WIDTH_PX = 4
FLOOR_CHECK_M = 0.5  # the floor's checks in a video: metres can be counted, and far away they do not shimmer
TRAIL_SPACING_M = 0.02  # a new trail point once the reference moved this far
TRAIL_TOLERANCE_M = 0.003  # a drawn line may cut a curve's corners by this much
PATH_SEGMENTS = 1000  # the gripper path's samples, before straight runs are merged


class FreeCamera(NamedTuple):
    lookat: tuple[float, float, float]
    distance: float
    azimuth: float  # [deg]
    elevation: float  # [deg]

    def apply(self, camera: mujoco.MjvCamera) -> None:
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.lookat
        camera.distance, camera.azimuth, camera.elevation = self.distance, self.azimuth, self.elevation


def camera_axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo's free camera: forward, right and up unit vectors."""
    a, e = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    right = np.array([math.sin(a), -math.cos(a), 0.0])
    return forward, right, np.cross(right, forward)


def fit_distance(corners: np.ndarray, lookat: np.ndarray, azimuth: float, elevation: float, fovy_deg: float,
                 aspect: float) -> float:
    """The smallest camera distance from `lookat` at which every corner (n, 3) is in the picture."""
    forward, right, up = camera_axes(azimuth, elevation)
    rel = corners - lookat
    tan_v = math.tan(math.radians(fovy_deg) / 2)
    tan_h = tan_v * aspect
    # a corner at depth D + rel.forward must have |rel.right| <= tan_h depth and |rel.up| <= tan_v depth
    need = np.maximum(np.abs(rel @ right) / tan_h, np.abs(rel @ up) / tan_v) - rel @ forward
    return float(need.max())


def _centred(corners: np.ndarray, lookat: np.ndarray, azimuth: float, elevation: float, fovy_deg: float,
              aspect: float) -> tuple[np.ndarray, float]:
    """Move lookat (across the view) until the corners' picture is centred, refitting the distance."""
    forward, right, up = camera_axes(azimuth, elevation)
    for _ in range(4):
        distance = fit_distance(corners, lookat, azimuth, elevation, fovy_deg, aspect)
        rel = corners - (lookat - distance * forward)
        depth = rel @ forward
        h, v = (rel @ right) / depth, (rel @ up) / depth  # the tangents of the corners' directions
        lookat = lookat + distance * ((h.max() + h.min()) / 2 * right + (v.max() + v.min()) / 2 * up)
    return lookat, fit_distance(corners, lookat, azimuth, elevation, fovy_deg, aspect)


def frame_task(points: np.ndarray, fovy_deg: float, aspect: float) -> FreeCamera:
    """A fixed camera that shows the gripper path (points (n, 3)) and the robot anywhere along it: the
    azimuth that shows the box around them largest, the box centred in the picture."""
    lo = points.min(axis=0)[:2] - REACH_M
    hi = points.max(axis=0)[:2] + REACH_M
    top = max(ROBOT_TOP_M, float(points[:, 2].max()) + 0.1)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (0.0, top)])
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, top / 2])

    def score(az: float) -> tuple[float, float]:
        off = abs((az - PREFERRED_AZIMUTH_DEG + 180.0) % 360.0 - 180.0)
        return round(fit_distance(corners, centre, az, ELEVATION_DEG, fovy_deg, aspect), 3), off

    azimuth = float(min(AZIMUTHS_DEG, key=score))
    lookat, distance = _centred(corners, centre, azimuth, ELEVATION_DEG, fovy_deg, aspect)
    return FreeCamera(tuple(lookat.tolist()), FIT_MARGIN * distance, azimuth, ELEVATION_DEG)


class Trail:
    """A polyline built point by point, kept short: a point closer than `spacing` to the last one is skipped,
    and the last segment is extended while every point since its start stays within `tolerance` of it [m].
    (Fewer segments render faster, and many short lines leave gaps at their joins.)"""

    def __init__(self, spacing: float = TRAIL_SPACING_M, tolerance: float = TRAIL_TOLERANCE_M):
        self.points: list[tuple[float, float, float]] = []
        self._since_corner: list[tuple[float, float, float]] = []
        self.spacing2, self.tolerance2 = spacing * spacing, tolerance * tolerance

    def add(self, x: float, y: float, z: float) -> None:
        p, pts = (x, y, z), self.points
        if pts and _dist2(p, pts[-1]) < self.spacing2:
            return
        if len(pts) >= 2 and all(_dist2_to_segment(q, pts[-2], p) <= self.tolerance2 for q in self._since_corner):
            pts[-1] = p  # still straight: the last segment grows
            self._since_corner.append(p)
        else:
            pts.append(p)  # the last point becomes a corner
            self._since_corner = [p]


def _dist2(a, b) -> float:
    return (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2


def _dist2_to_segment(q, a, b) -> float:
    ab = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    aq = (q[0] - a[0], q[1] - a[1], q[2] - a[2])
    n = ab[0] ** 2 + ab[1] ** 2 + ab[2] ** 2
    u = 0.0 if n == 0 else min(1.0, max(0.0, (aq[0] * ab[0] + aq[1] * ab[1] + aq[2] * ab[2]) / n))
    return (aq[0] - u * ab[0]) ** 2 + (aq[1] - u * ab[1]) ** 2 + (aq[2] - u * ab[2]) ** 2


def simplified(points: np.ndarray, tolerance: float = TRAIL_TOLERANCE_M) -> np.ndarray:
    """A polyline (n, 3) with its nearly straight runs merged (within tolerance [m])."""
    trail = Trail(0.0, tolerance)
    for x, y, z in np.asarray(points, dtype=float).tolist():
        trail.add(x, y, z)
    return np.array(trail.points)


def _room(scene: mujoco.MjvScene, n: int) -> int:
    return min(n, scene.maxgeom - scene.ngeom)


def add_polyline(scene: mujoco.MjvScene, points, width_px: float, rgba) -> None:
    """Lines between consecutive points (n, 3), as many as the scene has room for (evenly thinned out)."""
    pts = np.asarray(points, dtype=float)
    if len(pts) < 2:
        return
    n = _room(scene, len(pts) - 1)
    if n < len(pts) - 1:  # too many: keep the shape with fewer, longer segments
        pts = pts[np.linspace(0, len(pts) - 1, n + 1).round().astype(int)]
    rgba = np.asarray(rgba, dtype=np.float32)
    zero3, eye9 = np.zeros(3), np.eye(3).ravel()
    for a, b in zip(pts[:-1], pts[1:]):
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, zero3, zero3, eye9, rgba)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width_px, a, b)
        scene.ngeom += 1


def add_sphere(scene: mujoco.MjvScene, pos, radius: float, rgba) -> None:
    if _room(scene, 1) < 1:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, radius, radius]),
                        np.asarray(pos, dtype=float), np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def add_disc(scene: mujoco.MjvScene, x: float, y: float, radius: float, rgba) -> None:
    """A flat cylinder on the floor (a point on the base path)."""
    if _room(scene, 1) < 1:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CYLINDER, np.array([radius, radius, FLOOR_LIFT_M / 2]),
                        np.array([x, y, FLOOR_LIFT_M / 2]), np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def video_floor(model: mujoco.MjModel) -> None:
    """Larger checks on the floor (FLOOR_CHECK_M) in a renderer's own model; a checker texture has 2 x 2 checks."""
    for name in ("groundplane",):
        mat = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, name)
        if mat >= 0 and model.mat_texuniform[mat]:
            model.mat_texrepeat[mat] = 1.0 / (2 * FLOOR_CHECK_M)
