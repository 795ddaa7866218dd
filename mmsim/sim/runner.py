"""The runner: owns time, the MuJoCo state, the disturbances and the records; the controller only computes.

Physics runs every `sim_dt`, the controller every `ctrl_dt` (a whole number of physics steps). After every
physics step the actual shoulder-wrist distance, from MuJoCo's own `wrist_from_shoulder` sensor (never the
controller's belief), is checked against the scenario's workspace bounds [P_min, P_max]. The wrist's
progress along the path is measured from its actual position too (`mmsim.paths.tracking`).

    result = Runner(scenario).run()                 # assemble the parts, reset(), tick() until done, finish()
    result = Runner.from_parts(parts).run()         # parts handed in (`mmsim.sim.assembly`)

A run ends when its duration is over, 1 s after the wrist reached the path's end, when it stalls (no
progress along the path for `stall_timeout` while no disturbance holds the robot back), when the physics
diverges or a command is not finite (`fault`), when the controller raises or answers with something that is
not a command (`controller_error`), or when it is interrupted (Ctrl-C, SIGTERM). Every `run()` starts from a
clean state (the home keyframe, the start pose, the seed's random stream, the disturbance schedule), so
running a Runner twice gives the same result twice.
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Callable

import mujoco
import numpy as np

from mmsim.control.api import Command, Observation, Tick
from mmsim.errors import NonFiniteCommand, OutputError
from mmsim.model import workspace as wsp
from mmsim.model.robot import TOOL_AXIS_SENSORS, WRIST_WORLD_SENSOR, history_values
from mmsim.model.spec import JOINTS
from mmsim.output.frames import Frame, Recorder, RunContext
from mmsim.output.orientation import tool_errors
from mmsim.output.result import Result
from mmsim.paths.tracking import PathSamples, ProgressTracker, distance_to_path
from mmsim.scenario.types import Scenario
from mmsim.sim.assembly import RunParts, assemble
from mmsim.sim.controller_calls import ControllerFailure, describe, failure_of, not_finite, telemetry_fields_problem
from mmsim.sim.ending import PACE_WINDOW_S, Ending, Fault, StallState, stall_reason, verdict_of
from mmsim.sim.records import STEP_BLOCK, StepStats, TickRows

# After the wrist reaches the path's end, the run goes on this long for it to settle [s].
SETTLE_AFTER_COMPLETION_S = 1.0
PROGRESS_EVERY_TICKS = 50
_DIVERGED = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                                   mujoco.mjtWarning.mjWARN_BADQVEL))


class Runner:
    """One closed-loop run of a scenario (see the module docstring).

    Runner(scenario, controller, ik, ...) assembles the parts (`mmsim.sim.assembly.assemble`) and is the
    convenience over `Runner.from_parts(parts, ...)`. controller: a name (`guarded`, `paper`, `printed`), a
    `MODULE:CLASS` reference or a `Controller` subclass; ik: `analytic`, `mink` or `both`; recorder: a
    `mmsim.output.frames.Recorder` or None; progress(t, duration) is called every 50 ticks; seed: overrides
    the scenario's. Raises UsageError for a controller or IK that does not exist, ScenarioError for a
    scenario the robot cannot run. `parts` are the parts it was handed.
    """

    def __init__(self, scenario: Scenario, controller="guarded", ik: str = "analytic",
                 recorder: Recorder | None = None, progress: Callable[[float, float], None] | None = None,
                 seed: int | None = None):
        self._take(assemble(scenario, controller, ik), recorder, progress, seed)

    @classmethod
    def from_parts(cls, parts: RunParts, recorder: Recorder | None = None,
                   progress: Callable[[float, float], None] | None = None, seed: int | None = None) -> "Runner":
        """A runner of the parts handed in (see `mmsim.sim.assembly`)."""
        runner = cls.__new__(cls)
        runner._take(parts, recorder, progress, seed)
        return runner

    def _take(self, parts: RunParts, recorder, progress, seed) -> None:
        self.parts = parts
        sc = self.scenario = parts.scenario
        self.controller_name, self.ik_name = parts.controller_name, parts.ik_name
        self.recorder, self.progress = recorder, progress
        self.seed = sc.seed if seed is None else seed
        self.shell = wsp.dextrous_shell(parts.robot.geometry)
        self.samples = PathSamples(sc.path)
        self.tracker = ProgressTracker(self.samples, sc.on_path_tolerance, sc.start.s_A, sc.completion_tolerance)

    # ------------------------------------------------------------------------------------------
    def run(self, duration: float | None = None) -> Result:
        """Reset, tick until the run ends, and return its Result (duration [s]: None for the scenario's)."""
        self.reset(duration)
        previous = mujoco.get_mju_user_warning()  # MuJoCo's warnings go into the fault message, not stderr
        mujoco.set_mju_user_warning(self._mujoco_messages.append)
        try:
            while self.tick():
                pass
        except KeyboardInterrupt:
            self._ending.interrupted_at = self.parts.data.time
        except BaseException:
            try:
                self._end_recording()  # keep what was recorded so far
            except OutputError:
                pass  # the exception on its way out says more
            raise
        finally:
            mujoco.set_mju_user_warning(previous)
        return self.finish()

    def reset(self, duration: float | None = None) -> None:
        """Put the simulation, the disturbances, the controller and the records at the start of a run."""
        sc, p = self.scenario, self.parts
        rb, d = p.robot, p.data
        self.duration = sc.duration if duration is None else duration
        self._n_ticks = round(self.duration / sc.rates.ctrl_dt)
        rb.reset(d, sc.start.base_pose, sc.start.arm_q)
        p.disturbances.reset(np.random.default_rng(self.seed), d)
        self.tracker.reset(sc.start.s_A)
        self._ending = Ending(controller_error=p.controller_failure)
        self._base_meas = np.zeros(3)
        self._qadr_arm = _as_slice(rb.qpos_adr[3:])
        # The robot's nine positions, as a flat view of MjData's qpos when they are in order (they are in the
        # shipped scene), read once a tick; fetched once a run, like every MjData array the tick touches.
        qadr = _as_slice(rb.qpos_adr)
        self._q9 = _flat(d.qpos[qadr]) if isinstance(qadr, slice) else None
        self._pick = operator.itemgetter(*rb.qpos_adr.tolist())  # otherwise: qpos list -> JOINTS order
        self._qpos, self._qvel = _flat(d.qpos), _flat(d.qvel)
        self._disturbed = p.disturbances.acts_on_commands  # nothing to walk through each tick when False
        self._measured = p.disturbances.acts_on_measurements
        self.telemetry_fields = self._start_controller(d.time)
        n_fields = len(self.telemetry_fields)
        # Per-tick rows: float64 t, actual base pose (3), actual wrist (3), with a tool task the actual tool frame
        # (9, row-major) too; float32 actuator commands (9) and telemetry.
        self._tool_frame = sc.tool is not None
        self._rows64 = TickRows(16 if self._tool_frame else 7)
        self._rows32 = TickRows(9 + n_fields, np.float32)
        # The block holds a whole period and the last state (up to MAX_STEPS_PER_TICK steps a period).
        self._steps = StepStats(sc.workspace.P_min, sc.workspace.P_max, max(STEP_BLOCK, sc.rates.steps_per_tick + 1))
        self._clipped = [0] * 9
        self._has_holds = bool(p.disturbances.hold_windows)
        self._path_end = tuple(self.samples.points[-1].tolist())
        self._last_hold = -math.inf
        self._n_sub = sc.rates.steps_per_tick
        self._ctrl_lo, self._ctrl_hi = rb.ctrl_min.tolist(), rb.ctrl_max.tolist()
        act = _as_slice(rb.actuator_id)
        self._ctrl = _flat(d.ctrl[act]) if isinstance(act, slice) else None  # the actuators, when in order
        self._act = act
        self._sensor = d.sensordata[rb.sensor_wrist_adr:rb.sensor_wrist_adr + 3]  # view, refreshed by mj_step
        self._site_w = d.site_xpos[rb.site_wrist]
        # The period's physics is one call: the sensors' histories hold every step's value (the state it started
        # from), so the workspace check reads them all, and the first step's wrist (and tool frame) is the one at t.
        m = p.model
        self._hist_rel = _flat(history_values(m, d, "wrist_from_shoulder"))  # (n_sub, 3), flat
        self._hist_wrist = _flat(history_values(m, d, WRIST_WORLD_SENSOR)[0])  # (3,): the wrist at t
        self._block = _flat(self._steps.block)
        if self._tool_frame:  # the tool frame's axes at t (its rotation's columns)
            self._hist_axes = tuple(history_values(m, d, name)[0] for name in TOOL_AXIS_SENSORS)
        self._warnings = d.warning.number  # a view of MuJoCo's warning counters
        self._mujoco_messages: list[str] = []
        self._ticks = 0
        self._progress_history: list[tuple[float, float]] = []  # (t [s], fraction) every PROGRESS_EVERY_TICKS
        self._wall0 = time.perf_counter()
        self._frames = None
        if self.recorder is not None:
            self._frames = (d.qpos, d.xpos[1:], d.xquat[1:], d.xpos[rb.base_body])
            self.recorder.begin(RunContext(sc, self.controller_name, self.ik_name, self.seed, p.model,
                                           self.telemetry_fields, self.shell,
                                           wsp.shoulder_singularity_radius(rb.geometry), rb.site_shoulder, rb.base_body,
                                           float(d.xpos[rb.base_body][2]), sc.rates))

    def _start_controller(self, t: float) -> tuple[str, ...]:
        """Reset the controller and read its telemetry fields; a failure is recorded (the run then ends)."""
        controller, ending = self.parts.controller, self._ending
        if controller is None:
            return ()
        try:
            controller.reset(self._observe(t))
            fields = controller.telemetry_fields
        except KeyboardInterrupt:
            raise
        except BaseException as err:
            ending.controller_error = failure_of(err, self.controller_name, "reset", t)
            return ()
        problem = telemetry_fields_problem(fields)
        if problem is not None:
            ending.controller_error = ControllerFailure(
                t, "reset", f"the controller {self.controller_name}'s telemetry_fields {problem}", None, ())
            return ()
        return tuple(fields)

    def _observe(self, t: float, q: tuple[float, ...] | None = None) -> Observation:
        """The base pose estimate (odometry, possibly disturbed) and a copy of the joint angles at t; q: the
        robot's nine positions (JOINTS order), when the caller has them."""
        if q is None:
            q = self._positions()
        if self._measured:
            meas = self._base_meas
            meas[:] = q[:3]
            self.parts.disturbances.measure(t, meas)
            return Observation(t, tuple(meas.tolist()), q[3:])
        return Observation(t, q[:3], q[3:])

    def _positions(self) -> tuple[float, ...]:
        """The robot's nine positions now (base x, y, yaw, j1..j6: JOINTS order)."""
        return tuple(self._q9.tolist()) if self._q9 is not None else self._pick(self._qpos.tolist())

    def _command(self, t: float, q: tuple[float, ...]) -> tuple[Tick, tuple[float, ...]] | None:
        """The controller's answer to this tick's observation, checked, with its command as eight floats
        (v_B, omega_B, q_dot); None (the run ends) when it raised, answered with something that is not a
        command, or commanded a value that is not finite."""
        ending, name = self._ending, self.controller_name
        if ending.controller_error is not None:
            return None
        try:
            out = self.parts.controller.step(self._observe(t, q))
        except NonFiniteCommand as err:  # a stage refused a command that is not finite
            ending.fault = Fault(t, f"the controller {name}: {err}")
            return None
        except KeyboardInterrupt:  # Ctrl-C: the run is interrupted, not the controller's error
            raise
        except BaseException as err:  # anything else the user's code raises (SystemExit and its like too)
            ending.controller_error = failure_of(err, name, "step", t)
            return None
        fields = self.telemetry_fields
        try:  # the shape, read once (a user's object may raise on any of these)
            cmd = out.command
            qd = cmd.q_dot
            values = (cmd.v_B, cmd.omega_B, qd[0], qd[1], qd[2], qd[3], qd[4], qd[5])
            well_formed = (type(out) is Tick and type(cmd) is Command and len(qd) == 6
                           and len(out.telemetry) == len(fields))
        except Exception:
            well_formed = False
        v0, v1, v2, v3, v4, v5, v6, v7 = values if well_formed else (None,) * 8
        if (type(v0) is float and type(v1) is float and type(v2) is float and type(v3) is float  # the common
                and type(v4) is float and type(v5) is float and type(v6) is float and type(v7) is float):  # case
            floats = values
        else:
            problem = describe(out, fields)  # (a well-shaped answer: its first value that is not a number)
            if problem is None:  # numbers of other types (ints, numpy scalars): as floats
                floats = tuple(float(v) for v in values)
            else:
                ending.controller_error = ControllerFailure(t, "step", f"the controller {name} {problem} at "
                                                                       f"t = {t:.3f} s", None, ())
                return None
        total = floats[0] + floats[1] + floats[2] + floats[3] + floats[4] + floats[5] + floats[6] + floats[7]
        if total - total != 0.0:  # inf or NaN (or a sum that overflows: not_finite finds the field)
            bad = not_finite(floats)
            if bad is not None:
                ending.fault = Fault(t, f"the controller {name} commanded {bad}, which is not a finite number")
                return None
        return out, floats

    def tick(self) -> bool:
        """One control period: observe, control, disturb, step the physics; False once the run has ended."""
        p = self.parts
        m, d, steps, n_sub = p.model, p.data, self._steps, self._n_sub
        t = d.time
        q = self._positions()  # the state at t
        answer = self._command(t, q)
        if answer is None:
            return False
        out, (v, omega, qd1, qd2, qd3, qd4, qd5, qd6) = answer
        # The base's wheels drive along its actual heading (a unicycle cannot move sideways, whatever the
        # odometry believes): the unicycle command becomes world velocities with the simulated yaw (eq. 3).
        yaw = q[2]
        ctrl = [v * math.cos(yaw), v * math.sin(yaw), omega, qd1, qd2, qd3, qd4, qd5, qd6]
        if self._disturbed:
            p.disturbances.command(t, ctrl, d)
        lo, hi = self._ctrl_lo, self._ctrl_hi
        for i in range(9):
            c = ctrl[i]
            if not lo[i] <= c <= hi[i]:
                if c != c:  # a finite command made NaN by the world map cannot happen, but never drive with one
                    self._ending.fault = Fault(t, f"the actuator command of {JOINTS[i]} is NaN")
                    return False
                ctrl[i] = lo[i] if c < lo[i] else hi[i]
                self._clipped[i] += 1
        try:  # the row of commands and telemetry, before anything moves: telemetry that is not numbers ends it
            self._rows32.stage((*ctrl, *out.telemetry))
        except Exception:  # (struct.error, OverflowError, ..., or what a user's own number type raises)
            problem = describe(out, self.telemetry_fields) or "returned telemetry that is not numbers"
            self._ending.controller_error = ControllerFailure(
                t, "step", f"the controller {self.controller_name} {problem} at t = {t:.3f} s", None, ())
            return False
        u = self._ctrl
        if u is not None:  # element by element: a memoryview takes floats without numpy's conversion
            u[0], u[1], u[2], u[3], u[4], u[5], u[6], u[7], u[8] = ctrl
        else:
            d.ctrl[self._act] = ctrl

        if steps.fill + n_sub > steps.block.shape[0]:
            steps.reduce()
        if self._frames is None:
            mujoco.mj_step(m, d, n_sub)
        else:  # a recorder sees the state at t: after the first step, whose forward pass computed it
            mujoco.mj_step(m, d)
            self._log(t, out.telemetry)
            if n_sub > 1:
                mujoco.mj_step(m, d, n_sub - 1)
        w = self._warnings
        if w[_DIVERGED[0]] or w[_DIVERGED[1]] or w[_DIVERGED[2]] or not math.isfinite(self._qpos[0] + self._qvel[0]):
            detail = " ".join(self._mujoco_messages[-1].split()) if self._mujoco_messages else "non-finite state"
            self._ending.fault = Fault(t, f"MuJoCo: {detail}")
            return False  # this period's rows are not kept: the state they describe diverged
        k0 = steps.fill
        self._block[3 * k0:3 * (k0 + n_sub)] = self._hist_rel  # every step's workspace sensor (the state it
        steps.fill = k0 + n_sub  # started from)
        x, y, z = self._hist_wrist.tolist()  # the wrist at t
        if self._tool_frame:  # row-major: (x, y, z axes) as the rotation's columns
            (x0, x1, x2), (y0, y1, y2), (z0, z1, z2) = (a.tolist() for a in self._hist_axes)
            self._rows64.add((t, q[0], q[1], q[2], x, y, z, x0, y0, z0, x1, y1, z1, x2, y2, z2))
        else:
            self._rows64.add((t, q[0], q[1], q[2], x, y, z))
        self._rows32.commit()
        n = self._ticks
        self._ticks = n + 1

        # Progress along the path, completion and stalls, from the actual wrist at t.
        sc, tracker, ending = self.scenario, self.tracker, self._ending
        tracker.update(t, x, y, z)
        if self._has_holds and p.disturbances.holding(t):
            self._last_hold = t
        if ending.completed_at != ending.completed_at:  # not completed yet (NaN)
            if tracker.at_end:
                ex, ey, ez = self._path_end
                if math.sqrt((x - ex) ** 2 + (y - ey) ** 2 + (z - ez) ** 2) < sc.completion_tolerance:
                    ending.completed_at = d.time
            since = tracker.last_progress_t if tracker.last_progress_t > self._last_hold else self._last_hold
            if t - since > sc.stall_timeout:
                ending.stalled = (since, stall_reason(self._stall_state(x, y, z), since))
                return False
        elif d.time >= ending.completed_at + SETTLE_AFTER_COMPLETION_S:
            return False
        if n % PROGRESS_EVERY_TICKS == 0:
            self._progress_history.append((t, tracker.fraction))
            if self.progress is not None:
                self.progress(d.time, self.duration)
        return n + 1 < self._n_ticks

    def _stall_state(self, x: float, y: float, z: float) -> StallState:
        p, tracker = self.parts, self.tracker
        g = p.robot.geometry
        nxt = self.samples.points[min(tracker.reached + 1, len(self.samples.points) - 1)]
        q = p.data.qpos[self._qadr_arm]
        return StallState(self._fraction(), tuple(float(v) for v in q[:3]), g.q_min, g.q_max,
                          p.disturbances.blocking_contacts(p.data, p.robot.base_body),
                          math.dist((x, y, z), nxt.tolist()))

    def _fraction(self) -> float:
        """The share of the path the wrist has passed along: 1 only once the path is completed."""
        if self._ending.completed_at == self._ending.completed_at:
            return 1.0
        s = self.samples.s
        return min(self.tracker.fraction, float(s[-2] / s[-1]) if s[-1] > 0 else 0.0)

    def _pace(self) -> float | None:
        """The share of the path passed per second over the run's last PACE_WINDOW_S (None if it was shorter)."""
        history = self._progress_history
        if not history or history[-1][0] - history[0][0] < PACE_WINDOW_S:
            return None
        t_end, now = history[-1]
        then = next(f for t, f in reversed(history) if t <= t_end - PACE_WINDOW_S)
        return max(0.0, now - then) / PACE_WINDOW_S

    def _log(self, t: float, telemetry: tuple[float, ...]) -> None:
        qpos, xpos, xquat, base = self._frames
        windows = self.parts.disturbances.active(t)
        self.recorder.frame(Frame(t, qpos, xpos, xquat, self._site_w, base, self._sensor, telemetry, windows))

    def _end_recording(self) -> None:
        if self.recorder is not None:
            self.recorder.end()

    def _end_outputs(self) -> tuple[str, ...]:
        """Close the recorders; what could not be written, one sentence each (the run's result stands)."""
        try:
            self._end_recording()
        except OutputError as err:
            return err.messages
        return ()

    def finish(self) -> Result:
        """The last state's distance, the recording closed, and the Result."""
        p, steps = self.parts, self._steps
        d = p.data
        if self._ending.fault is None:  # the last state reached: its distance too
            mujoco.mj_fwdPosition(p.model, d)
            mujoco.mj_sensorPos(p.model, d)
            steps.room(1)
            steps.block[steps.fill] = self._sensor
            steps.fill += 1
        steps.reduce()
        wall = time.perf_counter() - self._wall0
        output_failures = self._end_outputs()
        sc, ending, geom = self.scenario, self._ending, p.robot.geometry
        ticks64, ticks32 = self._rows64.rows(), self._rows32.rows()
        wrist = ticks64[:, 4:7]
        distances = steps.distances.rows()
        sim_dt = sc.rates.sim_dt
        first = None if steps.first_violation is None else steps.first_violation[0] * sim_dt
        end_time = (steps.steps - 1) * sim_dt
        fraction = self._fraction()
        path_error = distance_to_path(self.samples, wrist)
        pace = self._pace()
        tool = {}
        if self._tool_frame:  # the tool task's errors, from the simulated tool frame (mmsim.output.orientation)
            R_tool = ticks64[:, 7:16].reshape(-1, 3, 3)
            errors = tool_errors(sc.tool.path, sc.start.s_A, wrist, R_tool, self.samples)
            tool = dict(tool_rotation=R_tool, tool_s=errors.s, orientation_error_deg=errors.orientation_deg.astype(
                np.float32), tool_path_error=errors.tool_path_m.astype(np.float32))
        self.result = Result(
            scenario=sc.name, controller=self.controller_name, ik=self.ik_name, seed=self.seed,
            sim_dt=sim_dt, ctrl_dt=sc.rates.ctrl_dt,
            t=ticks64[:, 0], telemetry={name: ticks32[:, 9 + i] for i, name in enumerate(self.telemetry_fields)},
            base_pose=ticks64[:, 1:4], wrist=wrist, ctrl=ticks32[:, :9],
            path_error=path_error.astype(np.float32),
            P_step=distances[:, 0], horizontal_step=distances[:, 1],
            P_min=sc.workspace.P_min, P_max=sc.workspace.P_max,
            shell_P_min=self.shell.P_min, shell_P_max=self.shell.P_max,
            shoulder_radius=wsp.shoulder_singularity_radius(geom), shoulder_height=geom.shoulder_height_m,
            violations=steps.violations, min_margin=steps.min_margin, min_distance=steps.min_distance,
            max_distance=steps.max_distance, min_horizontal=steps.min_horizontal, first_violation_s=first,
            path_s_end=sc.path.s_end, progress_fraction=fraction, completed_at=ending.completed_at,
            clipped=dict(zip(JOINTS, self._clipped)), wall_time_s=wall,
            verdict=verdict_of(ending, steps, sim_dt, end_time, fraction, pace),
            fault=None if ending.fault is None else str(ending.fault),
            fault_time_s=None if ending.fault is None else ending.fault.sim_time_s,
            interrupted=ending.interrupted_at is not None,
            controller_failure=None if ending.controller_error is None else ending.controller_error.as_dict(),
            output_failures=output_failures, **tool)
        return self.result


def _flat(a: np.ndarray) -> memoryview:
    """A flat float64 memoryview of a C-contiguous array: it reads and writes Python floats without numpy's
    per-call conversions (the tick's way into MjData's arrays)."""
    if not (a.flags.c_contiguous and a.dtype == np.float64):
        raise ValueError("a flat view needs a C-contiguous float64 array")  # (a copy would be written in vain)
    return memoryview(a).cast("B").cast("d")


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive indices (a view, no copy when read), else the index array itself."""
    if index.size and np.all(np.diff(index) == 1):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index
