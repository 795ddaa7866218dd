"""A modern baseline beside the paper: whole-body differential IK on mink, with the workspace as constraints
(docs/controllers.md). `--controller whole_body_mink`, or

    mmsim run scenarios/line.toml --controller mmsim.control.whole_body_mink:WholeBodyMinkController

Every control tick one QP in the nine velocities of the model, v = (x_B_dot, y_B_dot, theta_B_dot,
q1_dot..q6_dot), world frame, solved by mink (daqp) at the measured state, dq = v ctrl_dt:

    min  |J_wrist dq - x_dot dt|^2 + |W_post (dq + POSTURE_RATE dt (q - q_0))|^2 + |W_reg dq|^2
    s.t. -sin(theta_B) dx_B + cos(theta_B) dy_B = 0             the unicycle: no lateral motion (equality)
         dq4 = dq5 = dq6 = 0                                      the wrist joints hold (equality)
         d(P^2)/dq3 dq3 <= kappa dt h_out,  -d(P^2)/dq3 dq3 <= kappa dt h_in     the band, sampled barrier
         2 rho (z dq2 + w dq3) <= kappa dt h_cyl                  the shoulder's singular cylinder
         v_B = cos dx_B + sin dy_B and omega_B within the base's speed, and its acceleration from the last
         tick; q1..q3 within their speed limits and their position limits (mink's limits)

with h_out = P_out^2 - P^2, h_in = P^2 - P_in^2, h_cyl = rho^2 + d3^2 - r_c^2 the guard's bounds
(`WorkspaceBounds`, the checked band shrunk by guard.margin) and (rho, z, w, u) of
`mmsim.model.kinematics.planar_terms`: P^2 = rho^2 + z^2 + d3^2, so d(P^2)/dq3 = 2 (z u - rho w) and
d(P^2)/dq2 = 0. The wrist's task velocity is the paper's arm law with the path's feed-forward,
x_dot = r_Ad' s_A_dot + k_A (r_Ad - r_A), and the gripper reference advances by eq. (9) with S_AB = 1,
s_A_dot = c_A e^{-alpha_A rho_A} v_A0 / |r_A'|, so it waits while the wrist lags. The posture task on
j1..j3 toward the start angles q_0 resolves the redundancy: the base carries the arm instead of the arm
stretching to the band. There is no base reference, no planned base path and no coordination term.

Should the barrier rows have no solution within the joint limits (the state pushed outside the guard's
margins), they are relaxed to "no worse than now" (right-hand side max(., 0)), which dq = 0 meets.
The command is v_B = cos(theta_B) x_B_dot + sin(theta_B) y_B_dot, omega_B = theta_B_dot (clipped to the
tick's window, which the solver meets only to its tolerance) and the arm's rates; the solved lateral speed
is reported as `v_lat` (zero to the solver's precision).

Orientation: without a tool task the wrist joints hold their start angles (the equality above and the
hold of the other controllers). With one ([tool]), j4..j6 are released and a second FrameTask on the
`gripper` site asks the tool frame for the orientation law's angular velocity (`OrientationLaw.target`: the
task's R(sigma) where the wrist is, its rate fed forward, the error decaying at k_O), as the rotation
exp(omega_T dt) R of one tick, at ORIENTATION_COST per rad; its position is no task. The wrist's rates then
keep the orientation law's stops (`OrientationLaw.limit`). The workspace rows are unchanged: the wrist
centre does not move with j4..j6.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mink
import mujoco
import numpy as np

from mmsim.control.api import Command, Controller, ControllerSetup, Observation, Tick
from mmsim.control.guard import WorkspaceBounds
from mmsim.control.orientation import OrientationLaw
from mmsim.control.paper import PaperReferenceLaw
from mmsim.control.wrist_law import WRIST_HOLD_GAIN
from mmsim.model import kinematics as kin
from mmsim.model.robot import shipped_robot

POSTURE_COST = 0.2  # [m/s per rad/s]: a joint's posture error rate weighs as this much wrist velocity error
POSTURE_RATE = 1.0  # [1/s] the posture task asks q_dot = -POSTURE_RATE (q - q_0) of j1..j3
REGULARIZATION = 0.01  # [m/s per share of a dof's speed limit]: keeps every dof's rate small unless needed
FROZEN_DOF_COST = 1.0  # conditioning of the frozen wrist dofs (held at zero exactly by the equality)
ORIENTATION_COST = 1.0  # [m per rad]: a tick's tool rotation error weighs as this much wrist position error
CONFIGURATION_LIMIT_GAIN = 0.95  # share of the remaining range a joint may cover in one tick
MIN_PATH_SPEED = 1e-9  # |r_A'| floor in eq. (9) [m per path unit]
ACTIVE_TOL = 1e-9  # a row within this of its bound [m, rad] counts as active
QP_SOLVER = "daqp"
QP_DAMPING = 1e-12  # mink's global Levenberg-Marquardt damping [unitless]: conditioning only


class TickSolution(NamedTuple):
    """One tick's QP: the velocities and what they were solved for."""

    v: np.ndarray  # (nv,) solved velocities: world-frame base rates, then j1..j6 [m/s, rad/s]
    relaxed: bool  # the barrier rows had to be relaxed to "no worse than now"
    s_A_dot: float  # the gripper reference's rate, eq. (9) [path units/s]
    r_Ad: np.ndarray  # (3,) the gripper reference, world [m]
    r_A: np.ndarray  # (3,) the wrist centre at the measured state, world [m]
    rho_A: float  # their horizontal distance [m]


class NonholonomicConstraint(mink.Task):
    """The unicycle's equality: the base's lateral velocity -sin(theta) x_dot + cos(theta) y_dot is zero."""

    def __init__(self, model: mujoco.MjModel, qadr_yaw: int, dof_x: int, dof_y: int):
        super().__init__(cost=np.ones(1), gain=1.0)
        self.qadr_yaw, self.dof_x, self.dof_y = qadr_yaw, dof_x, dof_y
        self._jacobian = np.zeros((1, model.nv))  # (1, nv)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return np.zeros(1)  # a velocity constraint: nothing to correct in the position

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        theta = float(configuration.q[self.qadr_yaw])
        self._jacobian[0, self.dof_x], self._jacobian[0, self.dof_y] = -math.sin(theta), math.cos(theta)
        return self._jacobian


class UnicycleLimit(mink.Limit):
    """v_B = cos(theta) x_dot + sin(theta) y_dot and omega_B within the base's speed limits and reachable
    from the previous tick's command at its acceleration limits (`previous`, [m/s], [rad/s])."""

    def __init__(self, model: mujoco.MjModel, robot, limits):
        self.qadr_yaw, self.dofs, self.limits = int(robot.qpos_adr[2]), robot.dof_adr[:3], limits
        self.previous = (0.0, 0.0)
        self._G = np.zeros((4, model.nv))  # rows: v_B <=, -v_B <=, omega_B <=, -omega_B <=

    def window(self, dt: float) -> tuple[float, float, float, float]:
        """(v_lo, v_hi, omega_lo, omega_hi) [m/s, rad/s] allowed this tick."""
        lim, (v, w) = self.limits, self.previous
        v_lo, v_hi = max(-lim.v_max, v - lim.accel_max * dt), min(lim.v_max, v + lim.accel_max * dt)
        w_lo, w_hi = max(-lim.omega_max, w - lim.alpha_max * dt), min(lim.omega_max, w + lim.alpha_max * dt)
        return min(v_lo, v_hi), max(v_lo, v_hi), min(w_lo, w_hi), max(w_lo, w_hi)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        theta = float(configuration.q[self.qadr_yaw])
        c, s = math.cos(theta), math.sin(theta)
        G, (dx, dy, dyaw) = self._G, self.dofs
        G[0, dx], G[0, dy], G[1, dx], G[1, dy] = c, s, -c, -s
        G[2, dyaw], G[3, dyaw] = 1.0, -1.0
        v_lo, v_hi, w_lo, w_hi = self.window(dt)
        return mink.Constraint(G=G.copy(), h=dt * np.array([v_hi, -v_lo, w_hi, -w_lo]))


class _ArmBarrier(mink.Limit):
    """Base of the workspace rows: sampled barriers grad(h) dq >= -kappa dt h on the arm's joints."""

    def __init__(self, model: mujoco.MjModel, robot, bounds: WorkspaceBounds, kappa: float):
        self.geometry, self.bounds, self.kappa = robot.geometry, bounds, kappa
        self.qadr, self.dofs = robot.qpos_adr[3:6], robot.dof_adr[3:6]
        self.nv = model.nv
        self.relaxed = False  # True: the right-hand sides are max(., 0), which dq = 0 always meets
        self.last: mink.Constraint | None = None

    def rows(self, q2: float, q3: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(G over (dq1, dq2, dq3), h) of G dq <= h."""
        raise NotImplementedError

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        q = configuration.q[self.qadr]
        G3, h = self.rows(float(q[1]), float(q[2]), dt)
        G = np.zeros((G3.shape[0], self.nv))
        G[:, self.dofs] = G3
        self.last = mink.Constraint(G=G, h=np.maximum(h, 0.0) if self.relaxed else h)
        return self.last


class WorkspaceBandLimit(_ArmBarrier):
    """The shell P_in <= |wrist - shoulder| <= P_out; P depends on q3 alone."""

    def rows(self, q2: float, q3: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        g, b = self.geometry, self.bounds
        rho, z, w, u = kin.planar_terms(g, q2, q3)
        P2 = rho * rho + z * z + g.d3 * g.d3
        dP2_dq3 = 2.0 * (z * u - rho * w)
        G = np.array([[0.0, 0.0, dP2_dq3], [0.0, 0.0, -dP2_dq3]])
        h = self.kappa * dt * np.array([b.P_out * b.P_out - P2, P2 - b.P_in * b.P_in])
        return G, h


class ShoulderCylinderLimit(_ArmBarrier):
    """The wrist's horizontal distance from axis 1 at least r_c: rho^2 + d3^2 >= r_c^2."""

    def rows(self, q2: float, q3: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        g, b = self.geometry, self.bounds
        rho, z, w, _ = kin.planar_terms(g, q2, q3)
        G = np.array([[0.0, 2.0 * rho * z, 2.0 * rho * w]])
        return G, self.kappa * dt * np.array([rho * rho + g.d3 * g.d3 - b.r_cyl * b.r_cyl])


class WholeBodyMinkController(Controller):
    """Whole-body differential IK on mink under the unicycle and workspace constraints (module docstring)."""

    telemetry_fields = ("s_A", "s_A_dot", "x_Ad", "y_Ad", "z_Ad", "x_A", "y_A", "z_A", "rho_A", "v_B", "omega_B",
                        "v_lat", "qd1", "qd2", "qd3", "qd4", "qd5", "qd6", "band_active", "band_relaxed")

    def __init__(self, setup: ControllerSetup):
        super().__init__(setup)
        sc, self.dt = setup.scenario, setup.ctrl_dt
        self.path, self.gains = sc.path, sc.gains
        self.speed_law = PaperReferenceLaw(sc.gains)  # eq. (9), here with S_AB = 1
        robot = self.robot = shipped_robot()  # mink poses its own copy of the robot, never the simulation's
        model = robot.model
        self.configuration = mink.Configuration(model)
        self._qpos = self.configuration.data.qpos.copy()
        self._q_lo, self._q_hi = np.array(setup.geometry.q_min), np.array(setup.geometry.q_max)
        self.wrist_task = mink.FrameTask(robot.site_wrist, "site", position_cost=1.0, orientation_cost=0.0,
                                         gain=1.0, lm_damping=0.0)
        # Targets rewritten in place every tick, each with its own array: mink 1.3's SE3.identity() hands out
        # one shared module-level array, which writing in place would corrupt for every other user of it.
        self._target = mink.SE3(wxyz_xyz=np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        self.wrist_task.transform_target_to_world = self._target
        post = np.zeros(model.nv)
        post[robot.dof_adr[3:6]] = POSTURE_COST
        self.posture_task = mink.PostureTask(model, cost=post, gain=min(1.0, POSTURE_RATE * self.dt))
        lim = setup.limits
        speed = np.array([lim.v_max, lim.v_max, lim.omega_max, *lim.q_dot_max])  # (9,) JOINTS order
        reg = np.zeros(model.nv)
        reg[robot.dof_adr] = REGULARIZATION / speed
        self.orientation = OrientationLaw(setup) if sc.tool is not None else None
        self._frozen = [] if self.orientation else [int(i) for i in robot.dof_adr[6:9]]  # j4..j6 (no tool task)
        reg[self._frozen] = FROZEN_DOF_COST
        self.tasks = [self.wrist_task, self.posture_task, mink.DampingTask(model, reg)]
        if self.orientation:
            self.tool_task = mink.FrameTask(robot.site_gripper, "site", position_cost=0.0,
                                            orientation_cost=ORIENTATION_COST, gain=1.0, lm_damping=0.0)
            self._tool_target = mink.SE3(wxyz_xyz=np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
            self._turn, self._now, self._omega = np.zeros(4), np.zeros(4), np.zeros(3)
            self.tool_task.transform_target_to_world = self._tool_target
            self.tasks.append(self.tool_task)
        self.nonholonomic = NonholonomicConstraint(model, int(robot.qpos_adr[2]), int(robot.dof_adr[0]),
                                                   int(robot.dof_adr[1]))
        self.constraints = [self.nonholonomic]
        if self._frozen:
            self.constraints.append(mink.DofFreezingTask(model, self._frozen))
        bounds = WorkspaceBounds.of(setup.geometry, sc.workspace, sc.guard)
        self.unicycle = UnicycleLimit(model, robot, lim)
        self.band = WorkspaceBandLimit(model, robot, bounds, sc.guard.kappa)
        self.cylinder = ShoulderCylinderLimit(model, robot, bounds, sc.guard.kappa)
        arm_speed = {f"j{i + 1}": float(lim.q_dot_max[i]) for i in range(6 if self.orientation else 3)}
        self.limits = [mink.ConfigurationLimit(model, gain=CONFIGURATION_LIMIT_GAIN),
                       mink.VelocityLimit(model, arm_speed), self.unicycle, self.band, self.cylinder]
        self._pe = np.zeros((3, 3))

    def reset(self, observation: Observation) -> None:
        self.s_A = self.setup.scenario.start.s_A
        self.unicycle.previous = (0.0, 0.0)
        self.wrist_hold = tuple(observation.arm_q[3:6])
        if self.orientation:
            self.orientation.reset(observation)
        self._pose(observation)
        self.posture_task.set_target(self._qpos.copy())  # q_0: the start angles (base dofs carry no cost)

    def _pose(self, observation: Observation) -> None:
        """The mink configuration at the measured state (angles past a limit clipped to it)."""
        q, rb = self._qpos, self.robot
        q[rb.qpos_adr[:3]] = observation.base_pose
        q[rb.qpos_adr[3:]] = np.clip(observation.arm_q, self._q_lo, self._q_hi)
        self.configuration.update(q)

    def _wrist_target(self, x_dot: np.ndarray) -> None:
        """The FrameTask's target: the wrist centre moved by x_dot dt, its rotation the current one."""
        data, site = self.configuration.data, self.robot.site_wrist
        target = self._target.wxyz_xyz
        mujoco.mju_mat2Quat(target[:4], data.site_xmat[site])
        target[4:] = data.site_xpos[site] + x_dot * self.dt

    def _tool_target_of(self, omega) -> None:
        """The tool FrameTask's target: the tool frame turned by omega [rad/s] (world) for one tick."""
        data, site = self.configuration.data, self.robot.site_gripper
        turn, now, target = self._turn, self._now, self._tool_target.wxyz_xyz
        mujoco.mju_mat2Quat(now, data.site_xmat[site])
        turn[:] = (1.0, 0.0, 0.0, 0.0)
        self._omega[:] = omega
        mujoco.mju_quatIntegrate(turn, self._omega, self.dt)  # exp(omega dt)
        mujoco.mju_mulQuat(target[:4], turn, now)  # a world-frame turn: exp(omega dt) R
        target[4:] = data.site_xpos[site]

    def solve(self) -> tuple[np.ndarray, bool]:
        """(v (nv,) [m/s, rad/s], relaxed): the QP of the module docstring at the posed configuration."""
        try:
            return self._solve(relaxed=False), False
        except mink.NoSolutionFound:  # the barriers cannot all be met within the joints' limits (a push)
            return self._solve(relaxed=True), True

    def _solve(self, relaxed: bool) -> np.ndarray:
        self.band.relaxed = self.cylinder.relaxed = relaxed
        return mink.solve_ik(self.configuration, self.tasks, self.dt, solver=QP_SOLVER, damping=QP_DAMPING,
                             limits=self.limits, constraints=self.constraints)

    def solve_at(self, observation: Observation) -> TickSolution:
        """The gripper reference's rate (eq. 9), the wrist's task and the QP's velocities at an observation
        (the controller's state is not changed)."""
        g, rb = self.gains, self.robot
        self._pose(observation)
        r_A = self.configuration.data.site_xpos[rb.site_wrist].copy()
        pe = self._pe
        self.path.eval_into(self.s_A, pe)
        r_Ad, d_r = pe[0].copy(), pe[1].copy()
        rho_A = math.hypot(r_Ad[0] - r_A[0], r_Ad[1] - r_A[1])
        s_A_dot = 0.0
        if self.s_A < self.path.s_end:
            s_A_dot = self.speed_law.eq9(1.0, rho_A, max(MIN_PATH_SPEED, math.hypot(d_r[0], d_r[1])))
        x_dot = d_r * s_A_dot + g.k_A * (r_Ad - r_A)  # (3,) the wrist's task velocity, world [m/s]
        self._wrist_target(x_dot)
        if self.orientation:
            self._tool_target_of(self.orientation.target(observation, r_A.tolist(), self.s_A, s_A_dot,
                                                         r_Ad.tolist(), d_r.tolist()))
        v, relaxed = self.solve()
        return TickSolution(v, relaxed, s_A_dot, r_Ad, r_A, rho_A)

    def command_of(self, observation: Observation, v: np.ndarray) -> tuple[Command, float]:
        """The unicycle command of solved velocities v (nv,): (Command, the lateral speed v_lat [m/s])."""
        rb = self.robot
        theta = float(observation.base_pose[2])
        c, s = math.cos(theta), math.sin(theta)
        vx, vy = float(v[rb.dof_adr[0]]), float(v[rb.dof_adr[1]])
        q, hold = observation.arm_q, self.wrist_hold
        if self.orientation:
            wrist_rates, _ = self.orientation.limit(q, tuple(float(v[i]) for i in rb.dof_adr[6:9]))
        else:
            wrist_rates = tuple(WRIST_HOLD_GAIN * (hold[i] - q[3 + i]) for i in range(3))
        q_dot = (*(float(v[i]) for i in rb.dof_adr[3:6]), *wrist_rates)
        # The solver meets its rows only to its tolerance (daqp 0.8 overshot v_max by 0.17 %): the command
        # is clipped to this tick's window so that the base's limits hold exactly.
        v_lo, v_hi, w_lo, w_hi = self.unicycle.window(self.dt)
        v_B = min(max(c * vx + s * vy, v_lo), v_hi)
        omega_B = min(max(float(v[rb.dof_adr[2]]), w_lo), w_hi)
        return Command(v_B, omega_B, q_dot), -s * vx + c * vy

    def step(self, observation: Observation) -> Tick:
        sol = self.solve_at(observation)
        cmd, v_lat = self.command_of(observation, sol.v)
        self.unicycle.previous = (cmd.v_B, cmd.omega_B)
        dq = sol.v * self.dt
        active = any(lim.last is not None and np.any(lim.last.G @ dq >= lim.last.h - ACTIVE_TOL)
                     for lim in (self.band, self.cylinder))
        self.s_A = min(self.path.s_end, self.s_A + sol.s_A_dot * self.dt)
        telemetry = (self.s_A, sol.s_A_dot, *sol.r_Ad.tolist(), *sol.r_A.tolist(), sol.rho_A, cmd.v_B, cmd.omega_B,
                     v_lat, *cmd.q_dot, float(active), float(sol.relaxed))
        return Tick(cmd, telemetry)
