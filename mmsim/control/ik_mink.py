"""The arm's joint velocities from mink's differential IK: the cross-check of (and alternative to) eq. 4
(`--ik mink`, and the check of `--ik both`). The one control module that uses MuJoCo: mink poses its own
copy of the model, never the simulation's state.

Every control tick `MinkArmIK.solve` poses a mink `Configuration` at the measured state and asks mink for
the joint velocities that move the wrist centre by (r_A_dot - F) dt in one tick, where F is the wrist's
velocity due to the base's commanded unicycle motion (`mmsim.model.kinematics.base_motion_term`). The base's motion
is given, not solved for: its three dofs are frozen (as are the wrist joints j4..j6, which the controller
holds), so the arm alone makes up the difference, which is eq. 4, q_dot = J^-1 (r_A_dot - F).

The quadratic program mink builds is, with J the wrist's (3, 3) position Jacobian in j1..j3 and
b = (r_A_dot - F) dt [m],

    min_dq  |J dq - b|^2 + DAMPING_LM |dq|^2   s.t.  joint position limits, |dq| <= v_max dt,
                                                    dq[base, wrist] = 0,

and q_dot = dq / dt. Away from singularities, with no limit active, its solution is J^-1 b / dt = eq. 4; near
a limit or a singularity mink stays inside the limits where the analytic inverse does not (tests/test_mink_ik.py).

Three choices make the agreement exact (measured: < 2e-9 relative over random regular states):
- The position-only `FrameTask` has gain 1 and no Levenberg-Marquardt damping, and its target's rotation is
  the site's current one. The task error is then log(T_bt) of a pure translation, which is that
  translation, and mink 1.3 takes the log's Jacobian as the identity at zero rotation, so the task is exactly
  linear in dq: no second-order difference from the SE(3) log, whatever the displacement (checked down to
  1e-6 of it: the same agreement, only round-off grows).
- The global damping is tiny (`DAMPING_LM`), so it does not bias the answer.
- The frozen dofs carry a unit `DampingTask` cost. Without it the QP's Hessian has six eigenvalues equal to
  the tiny global damping (the frozen directions) and daqp loses accuracy (1e-2 relative was measured).
  The cost changes nothing else: those dofs are held at zero by the equality constraints.

A measured angle past its limit (MuJoCo's joint limits are soft) is clipped to the limit for the solve, so
that dq = 0 is always feasible and the QP always has a solution.

With a tool task (`MinkPoseIK`, docs/orientation.md) the tool site (`gripper`) has a FrameTask over all six
arm joints (only the base is frozen), its position and its orientation costs in two tasks on the same site:
one whose target is the site moved by the arm's share of its velocity for one tick (the site's rotation
kept), one whose target is the site turned by the arm's share of the tool's angular velocity (its position
kept). Each is then exactly linear in dq, as the position-only task above is: the first has no rotation, and
for the second mink's Jacobian of the SO(3) log, evaluated at the turn phi, leaves phi itself unchanged.
Together they ask J_b dq = (R^T v, R^T w) dt, which is the analytic answer. (One task with both costs is
the same in exact arithmetic, but mink 1.3 evaluates SE(3)'s log Jacobian, and builds SE3.exp, with a loss
of digits for turns of 1e-5 to 1e-3 rad per tick, where the translation's coupling to the turn is computed
from 1 - cos; measured: 8e-8 rad/s of difference at the end of a path, where the tool barely turns.)
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from mmsim.control.ik import IKSolution, IKStrategy
from mmsim.model import kinematics as kin
from mmsim.model import rotations as rot
from mmsim.model.robot import Robot
from mmsim.model.spec import ARM_JOINTS

# Levenberg-Marquardt damping of the solve, on every dof [unitless]: small enough not to bias J^-1.
DAMPING_LM = 1e-12
# ConfigurationLimit gain in (0, 1]: the share of the remaining range a joint may cover in one tick.
CONFIGURATION_LIMIT_GAIN = 0.95
# Cost on the frozen dofs' velocity, for the QP's conditioning only (they are held at zero exactly).
FROZEN_DOF_COST = 1.0
QP_SOLVER = "daqp"


class MinkArmIK:
    """Joints j1..j3 from mink for a desired wrist-centre velocity, given the base's motion.

    Tasks, limits and ids are built once here; `solve` only writes the state and the target.
    """

    def __init__(self, model: mujoco.MjModel, robot: Robot):
        self.model, self.robot = model, robot
        self.configuration = mink.Configuration(model)
        self._qpos = self.configuration.data.qpos.copy()  # (nq,) the state handed to mink
        self._qadr_base = robot.qpos_adr[:3].copy()
        self._qadr_arm = robot.qpos_adr[3:].copy()
        self._dof_arm = robot.dof_adr[3:6].copy()  # j1..j3, the solved dofs
        frozen = [int(i) for i in np.concatenate([robot.dof_adr[:3], robot.dof_adr[6:9]])]
        self._q_lo = np.array(robot.geometry.q_min)  # (6,) arm joint limits [rad]
        self._q_hi = np.array(robot.geometry.q_max)

        self.wrist_task = mink.FrameTask(
            frame_name=robot.site_wrist,
            frame_type="site",
            position_cost=1.0,
            orientation_cost=0.0,
            gain=1.0,
            lm_damping=0.0,
        )
        # One target, rewritten in place every tick (its wxyz_xyz is a plain (7,) array). Its own array: mink 1.3's
        # SE3.identity() hands out one shared module-level array, which writing in place would corrupt.
        self._target = mink.SE3(wxyz_xyz=np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        self.wrist_task.transform_target_to_world = self._target
        cost = np.zeros(model.nv)
        cost[frozen] = FROZEN_DOF_COST
        self.tasks = [self.wrist_task, mink.DampingTask(model, cost)]
        self.constraints = [mink.DofFreezingTask(model, frozen)]

        v_max = np.minimum(-robot.ctrl_min, robot.ctrl_max)  # (9,) symmetric actuator range [m/s, rad/s]
        self.limits = [
            mink.ConfigurationLimit(model, gain=CONFIGURATION_LIMIT_GAIN),
            mink.VelocityLimit(model, {name: float(v_max[3 + i]) for i, name in enumerate(ARM_JOINTS)}),
        ]

    def solve(
        self,
        base_pose: np.ndarray,
        arm_q: np.ndarray,
        r_A_dot: np.ndarray,
        v_B: float,
        omega_B: float,
        dt: float,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """q_dot of j1..j3 [rad/s], shape (3,), written into out if given.

        base_pose: measured (x_B [m], y_B [m], theta_B [rad]); arm_q: the six arm angles [rad];
        r_A_dot: desired world velocity of the wrist centre [m/s], (3,); v_B [m/s], omega_B [rad/s]: the
        base's unicycle command for this tick; dt: the control period [s].
        Raises mink.NoSolutionFound if daqp fails (dq = 0 is always feasible, so it should not).
        """
        q = self._qpos
        q[self._qadr_base] = base_pose
        q[self._qadr_arm] = np.clip(arm_q, self._q_lo, self._q_hi)
        cfg = self.configuration
        cfg.update(q)

        # Target: the site's current pose, moved by (r_A_dot - F) dt.
        target = self._target.wxyz_xyz
        mujoco.mju_mat2Quat(target[:4], cfg.data.site_xmat[self.robot.site_wrist])
        F = kin.base_motion_term(self.robot.geometry, float(base_pose[2]), q[self._qadr_arm], v_B, omega_B)
        target[4:] = cfg.data.site_xpos[self.robot.site_wrist] + (np.asarray(r_A_dot) - F) * dt

        v = mink.solve_ik(
            cfg,
            self.tasks,
            dt,
            solver=QP_SOLVER,
            damping=DAMPING_LM,
            limits=self.limits,
            constraints=self.constraints,
        )  # (nv,)
        if out is None:
            out = np.empty(3)
        out[:] = v[self._dof_arm]
        return out


class MinkPoseIK:
    """Joints j1..j6 from mink for a desired wrist-centre velocity and tool angular velocity, given the base's
    motion: the tool site's FrameTask, its position and its orientation costs in two tasks (the module
    docstring)."""

    def __init__(self, model: mujoco.MjModel, robot: Robot):
        self.model, self.robot = model, robot
        self.configuration = mink.Configuration(model)
        self._qpos = self.configuration.data.qpos.copy()
        self._qadr_base, self._qadr_arm = robot.qpos_adr[:3].copy(), robot.qpos_adr[3:].copy()
        self._dof_arm = robot.dof_adr[3:].copy()
        frozen = [int(i) for i in robot.dof_adr[:3]]
        self._q_lo, self._q_hi = np.array(robot.geometry.q_min), np.array(robot.geometry.q_max)
        site = dict(frame_name=robot.site_gripper, frame_type="site", gain=1.0, lm_damping=0.0)
        self.position_task = mink.FrameTask(position_cost=1.0, orientation_cost=0.0, **site)
        self.orientation_task = mink.FrameTask(position_cost=0.0, orientation_cost=1.0, **site)
        for task in (self.position_task, self.orientation_task):  # each its own target, rewritten every tick
            task.transform_target_to_world = mink.SE3(wxyz_xyz=np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        cost = np.zeros(model.nv)
        cost[frozen] = FROZEN_DOF_COST
        self.tasks = [self.position_task, self.orientation_task, mink.DampingTask(model, cost)]
        self.constraints = [mink.DofFreezingTask(model, frozen)]
        v_max = np.minimum(-robot.ctrl_min, robot.ctrl_max)
        self.limits = [
            mink.ConfigurationLimit(model, gain=CONFIGURATION_LIMIT_GAIN),
            mink.VelocityLimit(model, {name: float(v_max[3 + i]) for i, name in enumerate(ARM_JOINTS)}),
        ]

    def solve(self, base_pose, arm_q, r_A_dot, omega_T, v_B: float, omega_B: float, dt: float) -> np.ndarray:
        """q_dot of j1..j6 [rad/s], (6,). r_A_dot: the wrist centre's desired world velocity [m/s]; omega_T:
        the tool's desired world angular velocity [rad/s]; (v_B, omega_B): the base's command; dt [s]."""
        q = self._qpos
        q[self._qadr_base] = base_pose
        q[self._qadr_arm] = np.clip(arm_q, self._q_lo, self._q_hi)
        cfg = self.configuration
        cfg.update(q)
        d = cfg.data
        p_site, p_wrist = d.site_xpos[self.robot.site_gripper], d.site_xpos[self.robot.site_wrist]
        R = d.site_xmat[self.robot.site_gripper].reshape(3, 3)
        # The arm's share of the site's motion: the wrist centre's velocity less the base's (F), plus the arm's
        # share of the turn (omega_T less the base's yaw) about the wrist centre.
        F = kin.base_motion_term(self.robot.geometry, float(base_pose[2]), q[self._qadr_arm], v_B, omega_B)
        w_arm = np.array((omega_T[0], omega_T[1], omega_T[2] - omega_B))
        v_arm = np.asarray(r_A_dot) - F + np.array(rot.cross(w_arm, p_site - p_wrist))
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self.robot.site_gripper])
        position = self.position_task.transform_target_to_world.wxyz_xyz  # the site moved, not turned
        position[:4], position[4:] = quat, p_site + v_arm * dt
        turn = self.orientation_task.transform_target_to_world.wxyz_xyz  # the site turned, not moved
        mujoco.mju_mat2Quat(turn[:4], (R @ rot.exp_so3(R.T @ w_arm * dt)).ravel())
        turn[4:] = p_site
        v = mink.solve_ik(cfg, self.tasks, dt, solver=QP_SOLVER, damping=DAMPING_LM, limits=self.limits,
                          constraints=self.constraints)
        return v[self._dof_arm]


class MinkIK(IKStrategy):
    """`--ik mink`: eq. (4) solved by mink every tick (`MinkArmIK`), on its own copy of the model; with a tool
    task the whole pose (`MinkPoseIK`, built at its first use)."""

    name = "mink"

    def __init__(self, model: mujoco.MjModel, robot: Robot, ctrl_dt: float):
        self.solver, self.dt = MinkArmIK(model, robot), ctrl_dt
        self.model, self.robot, self.pose_solver = model, robot, None
        self._out = np.zeros(3)

    def solve(self, observation, r_A_dot, v_B, omega_B) -> IKSolution:
        out = self.solver.solve(observation.base_pose, observation.arm_q, r_A_dot, v_B, omega_B, self.dt, self._out)
        return IKSolution((float(out[0]), float(out[1]), float(out[2])), False)

    def solve_pose(self, observation, r_A_dot, omega_T, v_B, omega_B) -> IKSolution:
        if self.pose_solver is None:
            self.pose_solver = MinkPoseIK(self.model, self.robot)
        out = self.pose_solver.solve(np.array(observation.base_pose), np.array(observation.arm_q), r_A_dot, omega_T,
                                     v_B, omega_B, self.dt)
        return IKSolution(tuple(float(v) for v in out), False)
