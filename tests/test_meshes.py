"""The Puma560 link meshes (extra `meshes`, rtb-data): each sits on its DH link, and nothing physical changes.

The DH frames here are computed from the Puma560's published constants (models/xr4000_puma560/README.md),
not from the model's body offsets, so a mesh placed in the wrong frame (or a frame moved) fails.
"""

from __future__ import annotations

import math
import struct

import mujoco
import numpy as np
import pytest

from mmsim.errors import ModelError
from mmsim.model import meshes
from mmsim.model.robot import Robot, load_scene

DECK_M = 0.65  # the flange (DH frame 0) above the floor
D = (0.6718, 0.0, 0.15005, 0.4318, 0.0, 0.0)  # d_i [m]
A = (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0)  # a_i [m]
ALPHA = (math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0)

needs_rtb_data = pytest.mark.skipif(meshes.mesh_folder() is None, reason="rtb-data is not installed (extra `meshes`)")


def _transform(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _rz(t: float) -> np.ndarray:
    return np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])


def _rx(t: float) -> np.ndarray:
    return np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])


def dh_frames(base_pose, q) -> list[np.ndarray]:
    """World transforms of the DH frames 0..6: the base's pose on the floor, the flange, then A_1..A_6."""
    x, y, yaw = base_pose
    T = _transform(_rz(yaw), (x, y, 0.0)) @ _transform(np.eye(3), (0.0, 0.0, DECK_M))
    frames = [T]
    for qi, d, a, alpha in zip(q, D, A, ALPHA):
        T = T @ _transform(_rz(qi), (0, 0, 0)) @ _transform(np.eye(3), (a, 0, d)) @ _transform(_rx(alpha), (0, 0, 0))
        frames.append(T)
    return frames


@pytest.fixture(scope="module")
def with_meshes() -> mujoco.MjModel:
    if meshes.mesh_folder() is None:
        pytest.skip("rtb-data is not installed (extra `meshes`)")
    return load_scene(meshes=True)


@pytest.fixture(scope="module")
def primitives() -> mujoco.MjModel:
    return load_scene(meshes=False)


def _mesh_in_frame(model, data, name: str, frame: np.ndarray) -> np.ndarray:
    """The vertices of geom puma_<name>_visual, as MuJoCo places them, in the given frame's coordinates."""
    g = model.geom(f"puma_{name}_visual").id
    m = model.geom_dataid[g]
    verts = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
    world = verts @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
    return (world - frame[:3, 3]) @ frame[:3, :3]


@needs_rtb_data
def test_each_mesh_sits_in_its_dh_frame(with_meshes, rng):
    """At random poses, every mesh J seen from DH frame J (computed from the constants) is the file's mesh."""
    robot = Robot.from_model(with_meshes)
    data = mujoco.MjData(with_meshes)
    folder = meshes.mesh_folder()
    for _ in range(3):
        base = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        q = rng.uniform(robot.geometry.q_min, robot.geometry.q_max)
        robot.set_state(data, base, q)
        frames = dh_frames(base, q)
        for j in range(7):
            seen = _mesh_in_frame(with_meshes, data, f"link{j}", frames[j])
            file_verts, _ = meshes.read_stl(str(folder / f"link{j}.stl"))
            np.testing.assert_allclose(seen.min(axis=0), file_verts.min(axis=0), atol=1e-6, err_msg=f"link{j}")
            np.testing.assert_allclose(seen.max(axis=0), file_verts.max(axis=0), atol=1e-6, err_msg=f"link{j}")
            # every vertex MuJoCo draws is a vertex of the file, where the file puts it
            gap = np.min(np.linalg.norm(seen[:, None, :] - file_verts[None, ::1, :], axis=2), axis=1)
            assert gap.max() < 1e-6, f"link{j}"


@needs_rtb_data
def test_meshes_have_the_shape_of_the_dh_links(with_meshes):
    """What the DH constants say the links are: facts of rtb-data's files in their frames [m]."""
    data = mujoco.MjData(with_meshes)
    robot = Robot.from_model(with_meshes)
    robot.set_state(data, (0.0, 0.0, 0.0), (0.0,) * 6)
    frames = dh_frames((0.0, 0.0, 0.0), (0.0,) * 6)
    box = {j: (v.min(axis=0), v.max(axis=0))
           for j, v in ((j, _mesh_in_frame(with_meshes, data, f"link{j}", frames[j])) for j in range(7))}
    a2, d1, d4 = A[1], D[0], D[3]
    # the pedestal stands on the flange and ends below the shoulder
    assert abs(box[0][0][2]) < 1e-3 and 0.8 * d1 < box[0][1][2] < d1
    # link 2 reaches from behind the shoulder (x = -a2 in frame 2) to the elbow (the origin): about a2 long
    assert box[2][0][0] < -a2 and box[2][1][0] > 0.0
    assert a2 < box[2][1][0] - box[2][0][0] < 2 * a2
    # the forearm runs along z3 from the elbow toward the wrist centre (z3 = d4)
    assert box[3][0][2] < 0.0 and d4 - 0.1 < box[3][1][2] < d4
    # the shoulder turret holds the shoulder; the wrist pieces hold the wrist centre
    for j in (1, 4, 5):
        assert np.all(box[j][0] < 0.0) and np.all(box[j][1] > 0.0), f"link{j}"
    # the gripper points out of the flange along z6
    assert box[6][0][2] > 0.0


@needs_rtb_data
def test_meshes_change_nothing_physical(with_meshes, primitives):
    a, b = with_meshes, primitives
    assert Robot.from_model(a).geometry == Robot.from_model(b).geometry
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "body_subtreemass",
                  "dof_armature", "dof_damping", "jnt_range"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)

    def collision(m):
        return [(m.geom(g).name, int(m.geom_type[g]), m.geom_size[g].tolist(), m.geom_pos[g].tolist(),
                 int(m.geom_contype[g]), int(m.geom_conaffinity[g])) for g in range(m.ngeom)
                if m.geom_contype[g] or m.geom_conaffinity[g]]

    assert collision(a) == collision(b)
    visual = [a.geom(g).name for g in range(a.ngeom) if a.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    assert sorted(visual) == [f"puma_link{j}_visual" for j in range(7)]
    assert all(a.geom_group[a.geom(n).id] == 2 and a.geom_contype[a.geom(n).id] == 0 for n in visual)
    # the same motion, step for step
    runs = []
    for m in (a, b):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.ctrl[:] = [0.3, -0.2, 0.4, 0.5, -0.5, 0.5, 1.0, -1.0, 1.0]
        for _ in range(300):
            mujoco.mj_step(m, d)
        runs.append(d.qpos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_primitives_without_rtb_data(monkeypatch):
    monkeypatch.setattr(meshes, "mesh_folder", lambda: None)
    m = load_scene()
    assert not any(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in range(m.ngeom))
    assert m.geom("link2_arm_visual").id >= 0
    with pytest.raises(ModelError, match=r"rtb-data.*mmsim-xr4000\[meshes\]"):
        load_scene(meshes=True)


def test_read_stl_ascii_and_binary_alike(tmp_path):
    tris = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0], [0, 1, 0]]], dtype=np.float32)
    ascii_text = "solid t\n" + "".join(
        "facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {x:e} {y:e} {z:e}\n" for x, y, z in tri)
        + "endloop\nendfacet\n" for tri in tris) + "endsolid t\n"
    (tmp_path / "a.stl").write_text(ascii_text)
    binary = b"solid but binary".ljust(80, b" ") + struct.pack("<I", len(tris))
    for tri in tris:
        binary += struct.pack("<3f", 0, 0, 1) + tri.tobytes() + b"\0\0"
    (tmp_path / "b.stl").write_bytes(binary)
    va, fa = meshes.read_stl(str(tmp_path / "a.stl"))
    vb, fb = meshes.read_stl(str(tmp_path / "b.stl"))
    assert va.shape == (4, 3) and fa.shape == (2, 3)  # shared corners merged
    np.testing.assert_array_equal(va, vb)
    np.testing.assert_array_equal(fa, fb)
    np.testing.assert_array_equal(va[fa], tris)
