"""The MJCF model: compiles, names resolve, the published robot data is in it (models/xr4000_puma560/README.md), the actuators work."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mmsim.model import kinematics as kin
from mmsim.model import workspace as wsp
from mmsim.errors import ModelError
from mmsim.model.robot import Robot, load_scene, model_dir
from mmsim.model.spec import ARM_BODIES, JOINTS, SITES

from conftest import random_arm_q

# Steady-state speed error of a velocity servo with joint damping b: 1 - kv / (kv + b) < 1 % here.
SPEED_TOL = 0.015


def test_scene_and_robot_files_compile():
    for name in ("xr4000_puma560.xml", "scene.xml"):
        m = mujoco.MjModel.from_xml_path(str(model_dir() / name))
        assert m.nq == 9 and m.nv == 9 and m.nu == 9


def test_every_name_resolves(model, robot):
    for name in JOINTS:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name) >= 0
    for name in SITES:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name) >= 0
    assert model.key("home").id == robot.home_key


def test_missing_name_lists_the_existing_ones():
    spec = mujoco.MjSpec.from_file(str(model_dir() / "scene.xml"))
    spec.site("gripper").name = "tool"
    with pytest.raises(ModelError, match=r"no site 'gripper'; it has \['shoulder_base', 'shoulder', 'wrist_center', 'tool'\]"):
        Robot.from_model(spec.compile())


def test_geometry_is_read_from_the_model(robot):
    g = robot.geometry
    # Corke's standard-DH Puma560 (docs/paper.md section 1), and the 0.65 m deck plus the 0.6718 m pedestal.
    assert (g.a2, g.a3, g.d3, g.d4) == (0.4318, 0.0203, 0.15005, 0.4318)
    assert g.shoulder_height_m == pytest.approx(0.65 + 0.6718, abs=1e-12)
    limits_deg = [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)]
    for lo, hi, (lo_deg, hi_deg) in zip(g.q_min, g.q_max, limits_deg):
        assert math.degrees(lo) == pytest.approx(lo_deg, abs=1e-4)
        assert math.degrees(hi) == pytest.approx(hi_deg, abs=1e-4)


def test_home_keyframe_is_inside_the_shell_and_the_limits(model, robot):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, robot.home_key)
    mujoco.mj_forward(model, data)
    q = robot.arm_q(data)
    assert np.all(q > robot.geometry.q_min) and np.all(q < robot.geometry.q_max)
    shell = wsp.dextrous_shell(robot.geometry)
    P = robot.shoulder_wrist_distance(data)
    assert shell.P_min + 0.1 < P < shell.P_max - 0.1
    assert q[2] < shell.q3_straight  # elbow up: the forearm bends down from the upper arm
    tool_axis = data.site_xmat[robot.site_gripper].reshape(3, 3)[:, 2]
    assert tool_axis @ np.array([0.0, 0.0, -1.0]) > 0.999  # gripper down
    assert np.all(data.ctrl == 0.0)


def _dh_frame_in_body(d: float, a: float, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and rotation of DH frame i in the body of link i (after its joint turns)."""
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([a, 0.0, d]), np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


# The model README's data, after Corke [C]: (mass [kg], centre of mass in DH frame i [m], diagonal inertia in frame i [kg m^2]).
# L3's Izz is 0.0200 in the model instead of 0.0125 to satisfy the triangle inequality (model README).
PUMA_LINKS = {
    2: (17.4, (-0.3638, 0.006, 0.2275), (0.13, 0.524, 0.539), (0.0, 0.4318, 0.0)),
    3: (4.8, (-0.0203, -0.0141, 0.070), (0.066, 0.086, 0.0200), (0.15005, 0.0203, -math.pi / 2)),
    4: (0.82, (0.0, 0.019, 0.0), (1.8e-3, 1.3e-3, 1.8e-3), (0.4318, 0.0, math.pi / 2)),
    5: (0.34, (0.0, 0.0, 0.0), (0.3e-3, 0.4e-3, 0.3e-3), (0.0, 0.0, -math.pi / 2)),
    6: (0.09, (0.0, 0.0, 0.032), (0.15e-3, 0.15e-3, 0.04e-3), (0.0, 0.0, 0.0)),
}


@pytest.mark.parametrize("link", sorted(PUMA_LINKS), ids=lambda i: f"link{i}")
def test_link_inertia_matches_the_published_data(model, link):
    mass, com, inertia, (d, a, alpha) = PUMA_LINKS[link]
    body = model.body(ARM_BODIES[link - 1])
    p, R = _dh_frame_in_body(d, a, alpha)
    assert body.mass[0] == pytest.approx(mass)
    np.testing.assert_allclose(body.ipos, p + R @ np.array(com), atol=1e-5)
    # The inertia tensor in the body frame, from MuJoCo's principal axes and from the published frame-i tensor.
    R_i = np.empty(9)
    mujoco.mju_quat2Mat(R_i, body.iquat)
    R_i = R_i.reshape(3, 3)
    I_model = R_i @ np.diag(body.inertia) @ R_i.T
    I_notes = R @ np.diag(inertia) @ R.T
    np.testing.assert_allclose(I_model, I_notes, atol=1e-9)


def test_armature_and_damping_are_the_reflected_motor_data(model):
    armature = [0.784, 2.325, 0.577, 0.191, 0.171, 0.194]
    damping = [5.80, 9.50, 3.98, 0.41, 0.43, 0.22]
    for i in range(6):
        jnt = model.joint(f"j{i + 1}")
        assert model.dof_armature[jnt.dofadr[0]] == pytest.approx(armature[i])
        assert model.dof_damping[jnt.dofadr[0]] == pytest.approx(damping[i])


def test_random_in_range_commands_raise_no_warning(model, robot, rng):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, robot.home_key)
    steps_per_command = 50
    for _ in range(int(2.0 / model.opt.timestep) // steps_per_command):
        data.ctrl[robot.actuator_id] = rng.uniform(robot.ctrl_min, robot.ctrl_max)
        mujoco.mj_step(model, data, nstep=steps_per_command)
    assert data.time == pytest.approx(2.0)
    assert not np.any(data.warning.number), {
        mujoco.mjtWarning(i).name: n for i, n in enumerate(data.warning.number) if n
    }
    assert np.all(np.isfinite(data.qpos))


def _settle_time(model, robot) -> float:
    """Five of the slowest servo's time constants, (inertia + armature) / (kv + damping), [s].

    The slowest counts because a moving joint's reaction drives the others (j1 turns the base's yaw).
    """
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, robot.home_key)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    dofs = robot.dof_adr
    kv = model.actuator_gainprm[robot.actuator_id, 0]
    return float(np.max(5.0 * M[dofs, dofs] / (kv + model.dof_damping[dofs])))


@pytest.mark.parametrize("index", range(9), ids=list(JOINTS))
def test_actuator_moves_its_joint_at_the_commanded_speed(model, robot, index):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, robot.home_key)
    speed = 0.3 * robot.ctrl_max[index]
    data.ctrl[robot.actuator_id[index]] = speed
    # The base's servos saturate at their force limit first; allow for the ramp at that force.
    ramp = 0.0
    if index < 3:
        ramp = 2.0 * speed / (model.actuator_forcerange[robot.actuator_id[index], 1] / 200.0)
    t_settle = _settle_time(model, robot) + ramp
    mujoco.mj_step(model, data, nstep=int(math.ceil(t_settle / model.opt.timestep)))
    speeds, others = [], []
    for _ in range(100):
        mujoco.mj_step(model, data)
        speeds.append(data.qvel[robot.dof_adr[index]])
        others.append(np.delete(data.qvel[robot.dof_adr], index))
    assert np.mean(speeds) == pytest.approx(speed, rel=SPEED_TOL)
    assert np.max(np.abs(others)) < 0.02 * abs(speed)


def test_zero_command_holds_the_arm_still(model, robot):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, robot.home_key)
    q0 = robot.arm_q(data).copy()
    mujoco.mj_step(model, data, nstep=int(2.0 / model.opt.timestep))
    np.testing.assert_allclose(robot.arm_q(data), q0, atol=1e-6)  # gravity compensated


@pytest.mark.parametrize("yaw_deg", [-150, -90, -30, 0, 45, 120, 180])
def test_forward_command_moves_the_base_along_its_heading(model, robot, yaw_deg):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, robot.home_key)
    yaw = math.radians(yaw_deg)
    data.qpos[robot.qpos_adr[2]] = yaw
    # Ramped at the base's acceleration limit (1 m/s^2, model README), as the runner commands it: a step
    # would saturate the x and y servos unequally and bend the start of the path.
    for k in range(int(1.5 / model.opt.timestep)):
        v = min(0.5, 1.0 * k * model.opt.timestep)
        data.ctrl[robot.actuator_id[:3]] = kin.unicycle_to_planar(yaw, v, 0.0)
        mujoco.mj_step(model, data)
    pose = robot.base_pose(data)
    travel = pose[:2]
    assert np.linalg.norm(travel) > 0.5
    heading = math.atan2(travel[1], travel[0])
    # The arm's reaction while the base accelerates turns it slightly against the yaw servo's stiffness.
    assert abs(math.remainder(heading - yaw, 2 * math.pi)) < 2e-3
    assert abs(pose[2] - yaw) < 2e-3


def test_obstacle_stops_the_base(robot):
    def add_wall(spec: mujoco.MjSpec) -> None:
        spec.worldbody.add_geom(
            name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 1.0, 0.5], pos=[1.0, 0.0, 0.5],
            contype=1, conaffinity=3,
        )

    model = load_scene(add_wall)
    rb = Robot.from_model(model)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, rb.home_key)
    data.ctrl[rb.actuator_id[0]] = 0.8
    mujoco.mj_step(model, data, nstep=4000)
    # The base's edge (radius 0.35) rests against the wall's face at x = 0.9.
    assert robot.base_pose(data)[0] == pytest.approx(0.9 - 0.35, abs=0.01)
    assert abs(data.qvel[rb.dof_adr[0]]) < 1e-3


def test_workspace_sensor_is_the_wrist_from_the_shoulder_in_base_axes(model, robot, rng):
    data = mujoco.MjData(model)
    for _ in range(50):
        base = rng.uniform([-3, -3, -math.pi], [3, 3, math.pi])
        robot.set_state(data, base, random_arm_q(rng, robot, 1)[0])
        mujoco.mj_sensorPos(model, data)
        rel = data.sensordata[robot.sensor_wrist_adr : robot.sensor_wrist_adr + 3]
        world = data.site_xpos[robot.site_wrist] - data.site_xpos[robot.site_shoulder]
        c, s = math.cos(base[2]), math.sin(base[2])
        np.testing.assert_allclose(rel, [c * world[0] + s * world[1], -s * world[0] + c * world[1], world[2]], atol=1e-12)


def test_the_pure_constants_of_the_tests_are_the_models(robot):
    """tests/support.py's PUMA (what the MuJoCo-free tests use) is what the compiled model says."""
    from support import PUMA

    g, want = robot.geometry, PUMA.geometry
    for name in ("a2", "a3", "d3", "d4", "shoulder_height_m"):
        assert getattr(g, name) == pytest.approx(getattr(want, name), abs=1e-12), name
    assert g.q_min == want.q_min and g.q_max == want.q_max  # the documented limits in degrees, to the last bit
    assert robot.limits._replace(servo_time_constant_s=PUMA.limits.servo_time_constant_s, servos=None) == PUMA.limits
    # The servos' time constants: armature and link inertia over kv + damping, milliseconds.
    assert all(0.0005 < tau < 0.01 for tau in robot.limits.servo_time_constant_s)
