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
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from mmsim.control.ik import IKSolution, IKStrategy
from mmsim.model import kinematics as kin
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
        # One target, rewritten in place every tick (its wxyz_xyz is a plain (7,) array).
        self._target = mink.SE3.identity()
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


class MinkIK(IKStrategy):
    """`--ik mink`: eq. (4) solved by mink every tick (`MinkArmIK`), on its own copy of the model."""

    name = "mink"

    def __init__(self, model: mujoco.MjModel, robot: Robot, ctrl_dt: float):
        self.solver, self.dt = MinkArmIK(model, robot), ctrl_dt
        self._out = np.zeros(3)

    def solve(self, observation, r_A_dot, v_B, omega_B) -> IKSolution:
        out = self.solver.solve(observation.base_pose, observation.arm_q, r_A_dot, v_B, omega_B, self.dt, self._out)
        return IKSolution((float(out[0]), float(out[1]), float(out[2])), False)
