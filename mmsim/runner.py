"""The runner: owns time, the MuJoCo state, disturbances and I/O; the controller only computes.

Physics runs every `sim_dt`, the controller every `ctrl_dt` (a whole number of physics steps). After every
physics step the actual shoulder-wrist distance, from MuJoCo's own `wrist_from_shoulder` sensor (never the
controller's belief), is checked against the scenario's workspace bounds [P_min, P_max].
"""

from __future__ import annotations

import math
import time
from typing import Callable, Protocol

import mujoco
import numpy as np

from mmsim import kinematics as kin
from mmsim.controller import TELEMETRY_FIELDS, BaseLimits, PaperController
from mmsim.disturbances import DisturbanceSchedule, add_obstacles
from mmsim.errors import SimulationFault
from mmsim.result import Result
from mmsim.robot import Robot, load_scene
from mmsim.scenario import Scenario

CONTROLLERS = ("guarded", "paper")
IK_MODES = ("analytic", "mink", "both")
# After the gripper reference reaches the path's end, the run goes on this long for the wrist to settle [s].
SETTLE_AFTER_COMPLETION_S = 1.0
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_BADQPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
_BADQVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)


class Recorder(Protocol):
    """What the runner calls on a recorder (`mmsim.recording.RerunRecorder`)."""

    def begin(self, runner: "Runner") -> None: ...
    def log(self, runner: "Runner", t: float) -> None: ...
    def end(self, runner: "Runner") -> None: ...


def build_controller(kind: str, robot: Robot, scenario: Scenario) -> PaperController:
    limits = BaseLimits(v_max=float(robot.ctrl_max[0]), omega_max=float(robot.ctrl_max[2]))
    args = (robot.geometry, scenario.path, scenario.gains, limits, scenario.rates.ctrl_dt)
    if kind == "paper":
        return PaperController(*args)
    if kind == "guarded":
        from mmsim.guarded import GuardedController

        return GuardedController(*args, workspace=scenario.workspace, guard=scenario.guard,
                                 ctrl_max=robot.ctrl_max[3:6].copy())
    raise ValueError(f"controller must be one of {CONTROLLERS}, got {kind!r}")


class Runner:
    """One closed-loop run of a scenario. `run()` returns a `Result`; the runner can be run once."""

    def __init__(
        self,
        scenario: Scenario,
        controller: str = "guarded",
        ik: str = "analytic",
        recorder: Recorder | None = None,
        progress: Callable[[float, float], None] | None = None,
        seed: int | None = None,
    ):
        if ik not in IK_MODES:
            raise ValueError(f"ik must be one of {IK_MODES}, got {ik!r}")
        self.scenario, self.ik, self.recorder, self.progress = scenario, ik, recorder, progress
        self.seed = scenario.seed if seed is None else seed
        self.model = load_scene(lambda spec: add_obstacles(spec, scenario.obstacles))
        self.model.opt.timestep = scenario.rates.sim_dt
        self.robot = Robot.from_model(self.model)
        self.data = mujoco.MjData(self.model)
        self._warning_counts = self.data.warning.number
        self.controller = build_controller(controller, self.robot, scenario)
        self.controller_kind = controller
        self.disturbances = DisturbanceSchedule(
            scenario.disturbances, self.robot, np.random.default_rng(self.seed), scenario.obstacles
        )
        self.shell = kin.dextrous_shell(self.robot.geometry)
        self.mink = None
        if ik != "analytic":
            from mmsim.mink_ik import MinkArmIK

            self.mink = MinkArmIK(self.model, self.robot)
            self.controller.use_mink(self.mink, ik)

    # ------------------------------------------------------------------------------------------
    def run(self, duration: float | None = None) -> Result:
        sc, m, d, rb = self.scenario, self.model, self.data, self.robot
        duration = sc.duration if duration is None else duration
        rates = sc.rates
        n_sub = rates.steps_per_tick
        n_ticks = int(round(duration / rates.ctrl_dt))
        P_lo, P_hi = sc.workspace.P_min, sc.workspace.P_max

        mujoco.mj_resetDataKeyframe(m, d, rb.home_key)
        arm_q0 = np.array(sc.start.arm_q) if sc.start.arm_q is not None else rb.arm_q(d).copy()
        rb.set_state(d, np.array(sc.start.base_pose), arm_q0)
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        self.controller.reset(sc.start, rb.base_pose(d), rb.arm_q(d))

        # Preallocated records: per physics step and per control tick.
        n_steps = n_ticks * n_sub
        rel_step = np.full((n_steps + 1, 3), np.nan)  # wrist from shoulder, base axes, every physics step
        t_tick = np.full(n_ticks, np.nan)
        telem = np.full((n_ticks, len(TELEMETRY_FIELDS)), np.nan)
        base_tick = np.full((n_ticks, 3), np.nan)
        wrist_tick = np.full((n_ticks, 3), np.nan)
        ctrl_tick = np.full((n_ticks, 9), np.nan)
        ik_diff = np.full((n_ticks, 3), np.nan) if self.ik == "both" else None
        clipped = np.zeros(9, dtype=np.int64)

        ctrl = np.zeros(9)
        base_meas = np.zeros(3)
        act = rb.actuator_id
        lo, hi = rb.ctrl_min.tolist(), rb.ctrl_max.tolist()
        qadr_base, qadr_arm, act = _as_slice(rb.qpos_adr[:3]), _as_slice(rb.qpos_adr[3:]), _as_slice(act)
        wrist_rel = d.sensordata[rb.sensor_wrist_adr : rb.sensor_wrist_adr + 3]  # view, refreshed by mj_step
        site_w = d.site_xpos[rb.site_wrist]
        tm = self.controller.telemetry
        next_log = 0.0
        log_dt = rates.log_dt
        completed_at = math.nan
        fault: SimulationFault | None = None
        interrupted = False
        step = 0
        tick = 0
        wall0 = time.perf_counter()
        if self.recorder is not None:
            self.recorder.begin(self)
        # MuJoCo's warnings go into the fault message instead of straight to stderr.
        self._mujoco_warnings: list[str] = []
        previous_handler = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda msg: self._mujoco_warnings.append(" ".join(str(msg).split())))
        try:
            for tick in range(n_ticks):
                t = d.time
                # Measure: the base pose estimate (odometry, possibly disturbed) and the joint angles.
                base_meas[:] = d.qpos[qadr_base]
                self.disturbances.measure(t, base_meas)
                arm_q = d.qpos[qadr_arm]
                self.controller.step(base_meas, arm_q, ctrl)
                if ik_diff is not None:
                    ik_diff[tick] = self.controller.ik_difference
                self.disturbances.command(t, ctrl, d)
                for i, c in enumerate(ctrl.tolist()):
                    if c < lo[i]:
                        ctrl[i] = lo[i]
                        clipped[i] += 1
                    elif c > hi[i]:
                        ctrl[i] = hi[i]
                        clipped[i] += 1
                d.ctrl[act] = ctrl

                t_tick[tick] = t
                telem[tick] = tm
                base_tick[tick] = d.qpos[qadr_base]
                ctrl_tick[tick] = ctrl

                for k in range(n_sub):
                    mujoco.mj_step(m, d)
                    rel_step[step] = wrist_rel  # sensors and sites hold the state this step started from
                    step += 1
                    if k == 0:  # so after the first step they describe the state at t
                        wrist_tick[tick] = site_w
                        if self.recorder is not None and t >= next_log - 1e-9:
                            self.recorder.log(self, t)
                            next_log += log_dt
                self._check_divergence(d, t)

                if math.isnan(completed_at) and self._completed(site_w):
                    completed_at = d.time
                if d.time >= completed_at + SETTLE_AFTER_COMPLETION_S:
                    tick += 1
                    break
                if self.progress is not None and tick % 50 == 0:
                    self.progress(d.time, duration)
            else:
                tick = n_ticks
        except SimulationFault as err:
            fault = err
        except KeyboardInterrupt:
            interrupted = True
        except BaseException:
            if self.recorder is not None:  # keep what was recorded so far
                self.recorder.end(self)
            raise
        finally:
            mujoco.set_mju_user_warning(previous_handler)
        # The last state reached: its distance too.
        if fault is None:
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_sensorPos(m, d)
            rel_step[step] = wrist_rel
            step += 1
        rel_step = rel_step[:step]
        wall = time.perf_counter() - wall0
        if self.recorder is not None:
            self.recorder.end(self)

        n = tick
        self.result = Result(
            scenario=sc.name,
            controller=self.controller_kind,
            ik=self.ik,
            seed=self.seed,
            sim_dt=rates.sim_dt,
            ctrl_dt=rates.ctrl_dt,
            t=t_tick[:n],
            telemetry={name: telem[:n, i].copy() for i, name in enumerate(TELEMETRY_FIELDS)},
            base_pose=base_tick[:n],
            wrist=wrist_tick[:n],
            ctrl=ctrl_tick[:n],
            t_step=np.arange(step) * rates.sim_dt,
            P_step=np.linalg.norm(rel_step, axis=1),
            horizontal_step=np.hypot(rel_step[:, 0], rel_step[:, 1]),
            P_min=P_lo,
            P_max=P_hi,
            shell_P_min=self.shell.P_min,
            shell_P_max=self.shell.P_max,
            shoulder_radius=kin.shoulder_singularity_radius(self.robot.geometry),
            path_s_end=sc.path.s_end,
            completed_at=completed_at,
            clipped=dict(zip(("base_x", "base_y", "base_yaw", "j1", "j2", "j3", "j4", "j5", "j6"), clipped.tolist())),
            singular_ticks=self.controller.singular_ticks,
            wall_time_s=wall,
            fault=None if fault is None else str(fault),
            fault_time_s=None if fault is None else fault.sim_time_s,
            interrupted=interrupted,
            ik_difference=None if ik_diff is None else ik_diff[:n],
            shoulder_height=self.robot.geometry.shoulder_height_m,
        )
        return self.result

    # ------------------------------------------------------------------------------------------
    def _completed(self, wrist: np.ndarray) -> bool:
        if not self.controller.completed_path:
            return False
        end = self.controller.gripper_reference  # the path at s_end, evaluated this tick
        dx, dy, dz = wrist[0] - end[0], wrist[1] - end[1], wrist[2] - end[2]
        return math.sqrt(dx * dx + dy * dy + dz * dz) < self.scenario.completion_tolerance

    def _check_divergence(self, d: mujoco.MjData, t_tick: float) -> None:
        """Raise SimulationFault if this control period diverged (MuJoCo then resets the state itself)."""
        w = self._warning_counts  # a view of d.warning's counters
        if w[_BADQACC] or w[_BADQPOS] or w[_BADQVEL] or not math.isfinite(d.qpos[0] + d.qvel[0]):
            detail = self._mujoco_warnings[-1] if self._mujoco_warnings else "non-finite state"
            raise SimulationFault(t_tick, f"MuJoCo: {detail}")


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive indices (a view, no copy when read), else the index array itself."""
    if index.size and np.all(np.diff(index) == 1):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index
