"""MuJoCo geoms as rerun archetypes, and the project's one quaternion conversion (MuJoCo's w, x, y, z to
rerun's x, y, z, w)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import rerun as rr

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


def entity_name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int, prefix: str) -> str:
    return rr.escape_entity_path_part(mujoco.mj_id2name(model, obj, i) or f"{prefix}_{i}")


def circle(radius: float, z: float, n: int = 73) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, n)
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(n, z)])
