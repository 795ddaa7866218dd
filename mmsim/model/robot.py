"""The XR4000 + Puma560 MuJoCo model: file locations, names resolved to ids once, and the geometry
constants and limits read from the compiled model.

`Robot` is the physics wrapper of the three layers (robot, controller, runner): it exposes named
quantities of an `MjData` (base pose, arm joints, site positions), puts the robot at a start state and
writes actuator commands, and it never steps the simulation.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from importlib import resources
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from mmsim.errors import ModelError
from mmsim.model import meshes as puma_meshes
from mmsim.model.kinematics import unicycle_to_planar
from mmsim.model.spec import ARM_BODIES, ARM_JOINTS, BASE_JOINTS, JOINTS, ArmGeometry, RobotLimits, ServoModel

HOME_KEYFRAME = "home"
DH_ALPHA_RAD = (math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2)
# The base's acceleration limits (models/xr4000_puma560/README.md): the per-axis force limits of the planar
# joints would bend a step in the command, so commands are ramped at these rates [m/s^2], [rad/s^2].
BASE_ACCEL_MAX = 1.0
BASE_ALPHA_MAX = 3.0


def model_dir() -> Path:
    """The folder holding xr4000_puma560.xml and scene.xml (installed package data or the repository)."""
    try:  # joinpath: mmsim.data.models is a namespace package, whose files() is not itself a path
        folder = Path(str(resources.files("mmsim.data.models").joinpath("xr4000_puma560")))
        if (folder / "scene.xml").is_file():
            return folder
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parents[2] / "models" / "xr4000_puma560"


def scene_path() -> Path:
    return model_dir() / "scene.xml"


def load_scene(edit: Callable[[mujoco.MjSpec], None] | None = None, meshes: bool | None = None) -> mujoco.MjModel:
    """Compile scene.xml, after `edit` (for example adding a scenario's obstacles) has changed its spec.

    meshes: give the arm rtb-data's Puma560 link meshes as its visual geoms (`mmsim.model.meshes`; the physics
    is the same); None (the default) when rtb-data is installed, False for the primitives.
    """
    folder = None if meshes is False else puma_meshes.mesh_folder()
    if meshes and folder is None:
        raise ModelError(f"the Puma560 meshes come from rtb-data, which is not installed: {puma_meshes.HINT}")
    try:
        spec = mujoco.MjSpec.from_file(str(scene_path()))
        if folder is not None:
            puma_meshes.add_puma_meshes(spec, folder)
        if edit is not None:
            edit(spec)
        return spec.compile()
    except ValueError as err:  # MuJoCo's parse and compile errors
        raise ModelError(f"{scene_path()}: {' '.join(str(err).split())}") from None


# Sensors whose history (MuJoCo's `nsample`, delay 0) holds their value at every physics step of a control
# period, so the period is one call, mj_step(m, d, n): the workspace sensor, the wrist centre in the world, and
# (with a tool task) the tool frame's axes. A sensor's value is the state each step started from.
WRIST_WORLD_SENSOR = "wrist_world"
TOOL_AXIS_SENSORS = ("tool_xaxis", "tool_yaxis", "tool_zaxis")


def sample_every_step(spec: mujoco.MjSpec, steps: int, tool_frame: bool) -> None:
    """Give the workspace sensor a history of `steps` samples and add the wrist's (and the tool frame's) in the
    world, for a control period of `steps` physics steps. Sensors do not change the dynamics."""
    spec.sensor("wrist_from_shoulder").nsample = steps
    wrist = spec.add_sensor(name=WRIST_WORLD_SENSOR, type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname="wrist_center")
    wrist.nsample = steps
    if tool_frame:
        kinds = (mujoco.mjtSensor.mjSENS_FRAMEXAXIS, mujoco.mjtSensor.mjSENS_FRAMEYAXIS, mujoco.mjtSensor.mjSENS_FRAMEZAXIS)
        for name, kind in zip(TOOL_AXIS_SENSORS, kinds):
            axis = spec.add_sensor(name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="gripper")
            axis.nsample = steps


def history_values(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray | None:
    """(nsample, dim) view of a sensor's history in data, oldest first after every whole control period (the
    ring's cursor is then at its end), or None for a sensor without one (or not in the model)."""
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    if sid < 0 or model.sensor_history[sid, 0] <= 0:
        return None
    n, dim, adr = int(model.sensor_history[sid, 0]), int(model.sensor_dim[sid]), int(model.sensor_historyadr[sid])
    return data.history[adr + 2 + n:adr + 2 + n + n * dim].reshape(n, dim)  # after the user word and cursor, the times


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str, kind: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        count = {
            mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
            mujoco.mjtObj.mjOBJ_SITE: model.nsite,
            mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
            mujoco.mjtObj.mjOBJ_BODY: model.nbody,
            mujoco.mjtObj.mjOBJ_KEY: model.nkey,
            mujoco.mjtObj.mjOBJ_SENSOR: model.nsensor,
        }[obj]
        names = [mujoco.mj_id2name(model, obj, k) for k in range(count)]
        raise ModelError(f"the model has no {kind} {name!r}; it has {names}")
    return i


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """Ids and constants of the model, resolved once. Index arrays are in JOINTS order."""

    model: mujoco.MjModel
    geometry: ArmGeometry
    limits: RobotLimits
    qpos_adr: np.ndarray  # (9,) qpos addresses of base_x, base_y, base_yaw, j1..j6
    dof_adr: np.ndarray  # (9,) dof addresses, same order
    actuator_id: np.ndarray  # (9,) actuator ids, same order
    ctrl_min: np.ndarray  # (9,) actuator control range [m/s or rad/s]
    ctrl_max: np.ndarray  # (9,)
    site_shoulder: int
    site_wrist: int
    site_gripper: int
    sensor_wrist_adr: int  # sensordata address of wrist_from_shoulder: the wrist from the shoulder, base axes
    base_body: int
    home_key: int
    geom_names: frozenset[str]  # every named geom of the model (an obstacle a scenario adds may not take one)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> "Robot":
        J = mujoco.mjtObj.mjOBJ_JOINT
        joints = [_id(model, J, n, "joint") for n in JOINTS]
        actuators = [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n, "actuator") for n in JOINTS]
        for name, jid, aid in zip(JOINTS, joints, actuators):
            if model.actuator_trnid[aid, 0] != jid:
                raise ModelError(f"actuator {name!r} does not drive joint {name!r}")
        sensor = _id(model, mujoco.mjtObj.mjOBJ_SENSOR, "wrist_from_shoulder", "sensor")
        geometry = _arm_geometry(model, joints)
        base = _id(model, mujoco.mjtObj.mjOBJ_BODY, "base", "body")
        ref = _id(model, mujoco.mjtObj.mjOBJ_SITE, "shoulder_base", "site")
        if model.site_bodyid[ref] != base or not np.allclose(
            model.site_pos[ref], (0.0, 0.0, geometry.shoulder_height_m), atol=1e-12
        ):
            raise ModelError("site 'shoulder_base' must be on the base at the shoulder point (0, 0, deck + d1)")
        ctrl_max = model.actuator_ctrlrange[actuators, 1]
        limits = RobotLimits(v_max=float(min(ctrl_max[0], ctrl_max[1])), omega_max=float(ctrl_max[2]),
                             accel_max=BASE_ACCEL_MAX, alpha_max=BASE_ALPHA_MAX,
                             q_dot_max=tuple(float(v) for v in ctrl_max[3:]),
                             **_servo_data(model, joints, actuators, geometry))
        return cls(
            model=model,
            geometry=geometry,
            limits=limits,
            qpos_adr=np.array([model.jnt_qposadr[j] for j in joints]),
            dof_adr=np.array([model.jnt_dofadr[j] for j in joints]),
            actuator_id=np.array(actuators),
            ctrl_min=model.actuator_ctrlrange[actuators, 0].copy(),
            ctrl_max=model.actuator_ctrlrange[actuators, 1].copy(),
            site_shoulder=_id(model, mujoco.mjtObj.mjOBJ_SITE, "shoulder", "site"),
            site_wrist=_id(model, mujoco.mjtObj.mjOBJ_SITE, "wrist_center", "site"),
            site_gripper=_id(model, mujoco.mjtObj.mjOBJ_SITE, "gripper", "site"),
            sensor_wrist_adr=int(model.sensor_adr[sensor]),
            base_body=base,
            home_key=_id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEYFRAME, "keyframe"),
            geom_names=frozenset(n for n in (model.geom(g).name for g in range(model.ngeom)) if n),
        )

    # Named views of an MjData. These return copies (small arrays) or write in place.
    def base_pose(self, data: mujoco.MjData) -> np.ndarray:
        """(x_B [m], y_B [m], theta_B [rad]) of the simulated base."""
        return data.qpos[self.qpos_adr[:3]]

    def arm_q(self, data: mujoco.MjData) -> np.ndarray:
        """The six arm joint angles [rad]."""
        return data.qpos[self.qpos_adr[3:]]

    def home_arm_q(self) -> tuple[float, ...]:
        """The six arm angles of the `home` keyframe [rad]."""
        return tuple(float(v) for v in self.model.key_qpos[self.home_key][self.qpos_adr[3:]])

    def set_state(self, data: mujoco.MjData, base_pose, arm_q) -> None:
        """Put the robot at a base pose and arm angles, at rest, and update kinematics."""
        data.qpos[self.qpos_adr[:3]] = base_pose
        data.qpos[self.qpos_adr[3:]] = arm_q
        data.qvel[:] = 0.0
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_comPos(self.model, data)

    def reset(self, data: mujoco.MjData, base_pose, arm_q=None) -> None:
        """The start of a run: the `home` keyframe, then the base pose (x [m], y [m], yaw [rad]) and the arm
        angles (None: home's) at rest, zero commands, and every derived quantity (sites, sensors) computed."""
        mujoco.mj_resetDataKeyframe(self.model, data, self.home_key)
        self.set_state(data, base_pose, self.home_arm_q() if arm_q is None else arm_q)
        data.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, data)

    @staticmethod
    def actuator_commands(theta_B: float, v_B: float, omega_B: float, q_dot) -> list[float]:
        """The nine velocity commands (JOINTS order) of a unicycle base command and six joint rates.

        theta_B: the heading the base's wheels turn with [rad]; v_B [m/s], omega_B [rad/s] (paper eq. 3);
        q_dot: j1..j6 [rad/s].
        """
        return [*unicycle_to_planar(theta_B, v_B, omega_B), *q_dot]

    def shoulder_wrist_distance(self, data: mujoco.MjData) -> float:
        """|wrist_center - shoulder| [m] from the sites of the last kinematics pass."""
        d = data.site_xpos[self.site_wrist] - data.site_xpos[self.site_shoulder]
        return float(math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))


SERVO_SAMPLES = 128  # arm configurations over which inertias, couplings and levers are taken at their largest


def _servo_data(model: mujoco.MjModel, joints: list[int], actuators: list[int], geometry: ArmGeometry) -> dict:
    """RobotLimits' servo_time_constant_s and servos, computed once per robot (the scene's obstacles do not
    change them)."""
    arrays = (model.body_mass, model.body_inertia, model.body_ipos, model.body_iquat, model.body_pos,
              model.body_quat, model.dof_armature, model.dof_damping, model.actuator_gainprm,
              model.actuator_forcerange, model.jnt_range, model.body_gravcomp)
    key = b"".join(np.ascontiguousarray(a).tobytes() for a in arrays) + bytes(joints) + bytes(actuators)
    if key not in _SERVO_DATA:
        _SERVO_DATA[key] = _servo_data_of(model, tuple(joints), tuple(actuators), geometry)
    return _SERVO_DATA[key]


_SERVO_DATA: dict[bytes, dict] = {}  # by the model's mass, inertia, joint and actuator arrays


def _servo_data_of(model: mujoco.MjModel, joints: tuple, actuators: tuple, geometry: ArmGeometry) -> dict:
    """Over SERVO_SAMPLES configurations within the joints' ranges: each arm joint's largest inertia (armature
    included) over (kv + damping), its servo's time constant [s]; the levers of every body's centre of mass
    about the axes of j1..j3 (|d(com)/dq_i|, the joint's Jacobian column at the com) [m]; j3's couplings to
    the base's translation and to j1, j2 in the joint-space inertia [kg m], [kg m^2]."""
    data = mujoco.MjData(model)
    arm = joints[3:]
    dofs = [int(model.jnt_dofadr[j]) for j in joints]
    arm_dofs, qadr = dofs[3:], [int(model.jnt_qposadr[j]) for j in arm]
    bodies = ("base", *ARM_BODIES)
    body_ids = [_id(model, mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in bodies]
    rng = np.random.default_rng(0)
    M = np.zeros((model.nv, model.nv))
    jacp = np.zeros((3, model.nv))
    inertia = np.zeros(len(arm))
    lever = np.zeros((len(bodies), 3))
    base_coupling = 0.0
    arm_coupling = np.zeros(2)
    j1, j2, j3 = arm_dofs[:3]
    for q in rng.uniform(geometry.q_min, geometry.q_max, size=(SERVO_SAMPLES, len(arm))):
        data.qpos[qadr] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, M)
        inertia = np.maximum(inertia, M[arm_dofs, arm_dofs])
        base_coupling = max(base_coupling, float(np.hypot(M[j3, dofs[0]], M[j3, dofs[1]])))
        arm_coupling = np.maximum(arm_coupling, np.abs(M[j3, [j1, j2]]))
        for k, b in enumerate(body_ids):
            mujoco.mj_jacBodyCom(model, data, jacp, None, b)
            lever[k] = np.maximum(lever[k], np.linalg.norm(jacp[:, [j1, j2, j3]], axis=0))
    kv = model.actuator_gainprm[list(actuators[3:]), 0]
    gain = kv + model.dof_damping[arm_dofs]
    servos = ServoModel(
        kv=tuple(float(v) for v in kv),
        torque_max=tuple(float(v) for v in model.actuator_forcerange[list(actuators[3:]), 1]),
        lever_m=tuple((name, tuple(float(v) for v in lever[k])) for k, name in enumerate(bodies)),
        base_coupling_kg_m=base_coupling, arm_coupling_kg_m2=(float(arm_coupling[0]), float(arm_coupling[1])),
        base_force_max_N=float(min(model.actuator_forcerange[actuators[0], 1], model.actuator_forcerange[actuators[1], 1])),
        total_mass_kg=float(model.body_subtreemass[body_ids[0]]))
    return {"servo_time_constant_s": tuple(float(v) for v in inertia / gain), "servos": servos}


@functools.lru_cache(maxsize=1)
def shipped_robot() -> Robot:
    """The shipped scene's Robot, compiled once per process (about 50 ms): its geometry and limits are what
    the scenario loader checks a file against."""
    return Robot.from_model(load_scene())


def _arm_geometry(model: mujoco.MjModel, joint_ids: list[int]) -> ArmGeometry:
    """Read a2, a3, d3, d4 and the shoulder height from the body offsets; check the DH structure."""
    B = mujoco.mjtObj.mjOBJ_BODY
    bodies = [_id(model, B, n, "body") for n in ARM_BODIES]
    pos = [model.body_pos[b] for b in bodies]
    for i, (child, alpha) in enumerate(zip(bodies[1:], DH_ALPHA_RAD)):
        want = np.array([math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0])
        if not np.allclose(model.body_quat[child], want, atol=1e-7):
            raise ModelError(f"body {ARM_BODIES[i + 1]!r} is not rotated by the DH alpha {alpha:.4f} rad about x")
        if abs(pos[i + 1][1]) > 1e-12:
            raise ModelError(f"body {ARM_BODIES[i + 1]!r} has a y offset; standard DH allows none")
    for b in bodies:
        jnt = model.body_jntadr[b]
        if model.body_jntnum[b] != 1 or not np.allclose(model.jnt_axis[jnt], (0, 0, 1)):
            raise ModelError(f"body {mujoco.mj_id2name(model, B, b)!r} must have one hinge about its z axis")
    link1 = model.body_pos[bodies[0]]
    if abs(link1[0]) > 1e-12 or abs(link1[1]) > 1e-12:
        raise ModelError("the arm must be mounted at the base centre")
    if pos[1][0] != 0.0 or pos[2][2] != 0.0 or pos[4][0] != 0.0 or pos[5].any():
        raise ModelError("the arm's body offsets do not match the Puma560's DH structure (a1 = d2 = a4 = 0 ...)")
    arm = joint_ids[3:]
    return ArmGeometry(
        a2=float(pos[2][0]),
        a3=float(pos[3][0]),
        d3=float(pos[3][2]),
        d4=float(pos[4][2]),
        shoulder_height_m=float(link1[2] + pos[1][2]),
        q_min=tuple(float(model.jnt_range[j, 0]) for j in arm),
        q_max=tuple(float(model.jnt_range[j, 1]) for j in arm),
    )
