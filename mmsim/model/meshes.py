"""The Puma560's real shape: rtb-data's link meshes as the arm's visual geoms (the optional extra `meshes`).

rtb-data (Robotics Toolbox for Python's data package, MIT licence) ships `meshes/UNIMATE/puma560/linkJ.stl`,
in metres, each drawn in the standard DH frame J of the Puma560 (link0, the pedestal, in frame 0, the mounting
flange). Frame J is fixed to link J; in this model body `link J` has frame J-1 as its frame (turned by q_J),
and frame J sits in it at Tz(d_J) Tx(a_J) Rx(alpha_J): the offset of the child body `link J+1` (identity for
J = 6, whose d, a and alpha are 0). So mesh J goes on body `link J` at its child's offset, and link0 on the
base at `link1`'s offset (the flange, which does not turn with joint 1).

`add_puma_meshes(spec)` replaces the visual geoms (group 2) of `link1`..`link6` by the meshes. Only visual
geoms change: they have no mass (density 0) and no contacts, so masses, inertias, collision geometry, body
frames and therefore the physics are the same as with the primitives. Nothing is copied into the repository:
the files are read from the installed package at load time.
"""

from __future__ import annotations

import functools
import importlib.util
import re
from pathlib import Path

import mujoco
import numpy as np

from mmsim import DISTRIBUTION
from mmsim.errors import ModelError
from mmsim.model.spec import ARM_BODIES

VISUAL_GROUP = 2
PUMA_FOLDER = ("meshes", "UNIMATE", "puma560")
# mesh file -> material of the model (the arm cream, the pedestal and the wrist dark, the gripper metal)
MATERIALS = {"link0": "puma_dark", "link1": "puma_shell", "link2": "puma_shell", "link3": "puma_shell",
             "link4": "puma_shell", "link5": "puma_dark", "link6": "puma_tool"}
HINT = f"pip install '{DISTRIBUTION}[meshes]'"


@functools.lru_cache(maxsize=1)
def mesh_folder() -> Path | None:
    """rtb-data's Puma560 folder, or None when rtb-data is not installed (or lacks the meshes). Looked up once."""
    found = importlib.util.find_spec("rtbdata")
    if found is None or not found.submodule_search_locations:
        return None
    for root in found.submodule_search_locations:
        folder = Path(root).joinpath(*PUMA_FOLDER)
        if all((folder / f"{name}.stl").is_file() for name in MATERIALS):
            return folder
    return None


_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)")
_BINARY_TRIANGLE = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])


@functools.lru_cache(maxsize=None)
def read_stl(path: str) -> tuple[np.ndarray, np.ndarray]:
    """An STL file (ASCII or binary) as (vertices (n, 3) [file units], faces (m, 3) int32), shared vertices
    merged. Cached: the arrays are read-only."""
    raw = Path(path).read_bytes()
    n_binary = int.from_bytes(raw[80:84], "little") if len(raw) >= 84 else -1
    if len(raw) == 84 + 50 * n_binary:  # a binary STL's size is exact (an ASCII file starting "solid" is not)
        corners = np.frombuffer(raw, _BINARY_TRIANGLE, n_binary, offset=84)["v"].reshape(-1, 3)
    else:
        corners = np.array(_VERTEX.findall(raw), dtype=float)
    if corners.size == 0 or corners.shape[0] % 3:
        raise ModelError(f"{path}: not a triangle mesh")
    vertices, index = np.unique(corners.astype(float), axis=0, return_inverse=True)
    faces = index.reshape(-1, 3).astype(np.int32)
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    vertices.flags.writeable = False
    faces.flags.writeable = False
    return vertices, faces


def add_puma_meshes(spec: mujoco.MjSpec, folder: Path) -> None:
    """Replace the visual geoms of the arm bodies in `spec` by the meshes in `folder` (see the module doc)."""
    visual = spec.find_default("visual")
    placements = {"link0": (spec.body("base"), spec.body(ARM_BODIES[0]))}
    for j, name in enumerate(ARM_BODIES, start=1):
        child = spec.body(ARM_BODIES[j]) if j < len(ARM_BODIES) else None
        placements[f"link{j}"] = (spec.body(name), child)
    for name in ARM_BODIES:
        for geom in list(spec.body(name).geoms):
            if geom.group == VISUAL_GROUP:
                spec.delete(geom)
    for mesh_name, (body, frame_of) in placements.items():
        vertices, faces = read_stl(str(folder / f"{mesh_name}.stl"))
        spec.add_mesh(name=f"puma_{mesh_name}", uservert=vertices.ravel().tolist(),
                      userface=faces.ravel().tolist(), inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        pos, quat = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)) if frame_of is None else (frame_of.pos, frame_of.quat)
        body.add_geom(default=visual, name=f"puma_{mesh_name}_visual", type=mujoco.mjtGeom.mjGEOM_MESH,
                      meshname=f"puma_{mesh_name}", pos=list(pos), quat=list(quat), material=MATERIALS[mesh_name])
