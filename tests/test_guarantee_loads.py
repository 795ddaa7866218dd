"""The guarantee at every margin the loader accepts, under every load the arm can resist.

The joints are velocity servos: a load makes a joint run slower or faster than commanded (load over gain). The
guard's last stage measures that error over the last control period and keeps the barrier with the rate the
joint will actually run at; the loader's minimum margin covers what is left, a load that starts or stops
(docs/paper.md, section 6). Held here from outside: a command that drives joint 3 toward a shell at full speed
the whole time, pushes of every body in every direction up to what joint 3's torque limit resists, at the
smallest margin the loader accepts for that scenario, and the workspace checked on the simulated state.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmsim.cli import main
from mmsim.control.api import Command, Controller, Tick
from mmsim.control.guarded import GuardedController
from mmsim.control.ik import IKSolution, IKStrategy
from mmsim.control.safety_filter import WorkspaceSafetyFilter
from mmsim.errors import NonFiniteCommand, ScenarioError
from mmsim.model.spec import ARM_BODIES
from mmsim.model.workspace import WorkspaceBounds
from mmsim.scenario.feasibility import Load, guard_margin_terms
from mmsim.scenario.loader import load_scenario
from mmsim.sim.runner import Runner

from support import HOME_Q, coordination, observe

PUSH_S = (1.5, 3.0)  # the push's window [s]
DIRECTIONS = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (0.6, -0.48, 0.64)]


class DriveToTheShell(Controller):
    """The worst nominal command for the guard: joint 3 toward the outer (or inner) shell at full speed, the
    other joints held, through the guarded controller's last stage."""

    telemetry_fields = ()
    toward = 1.0  # +1: opens the elbow toward P_max; -1: folds it toward P_min

    def __init__(self, setup):
        super().__init__(setup)
        sc = setup.scenario
        self.stage = WorkspaceSafetyFilter(setup.geometry, setup.limits, WorkspaceBounds.of(setup.geometry,
                                           sc.workspace, sc.guard), sc.guard.kappa, sc.guard.joint_limit_margin)

    def reset(self, observation):
        self.hold = observation.arm_q
        self.stage.reset()

    def step(self, observation):
        q, hold = observation.arm_q, self.hold
        nominal = (5.0 * (hold[0] - q[0]), 5.0 * (hold[1] - q[1]), self.toward)
        out, _ = self.stage.apply(coordination(), observation, nominal, 0.0, 0.0)
        return Tick(Command(0.0, 0.0, (*out, *(5.0 * (hold[i] - q[i]) for i in (3, 4, 5)))), ())


class FoldToTheShell(DriveToTheShell):
    toward = -1.0


def _pushed(tmp_path, body: str, force, ctrl_dt: float = 0.01, margin: float | None = None, robot=None):
    """A scenario pushing `body` in PUSH_S at the smallest margin the loader accepts for it (or `margin`)."""
    text = (f'duration = {PUSH_S[1] + 0.6}\n[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [3.55, -0.15, 0.95]\n'
            f'[rates]\nctrl_dt = {ctrl_dt}\nlog_dt = {max(ctrl_dt, 0.02)}\n'
            f'[[disturbances]]\ntype = "push"\nstart = {PUSH_S[0]}\nend = {PUSH_S[1]}\nbody = "{body}"\n'
            f'force = {list(map(float, force))}\n')
    if margin is None:
        from mmsim.model.robot import shipped_robot

        rb = shipped_robot()
        magnitude = math.sqrt(sum(f * f for f in force))
        margin = guard_margin_terms(rb.geometry, rb.limits, 0.42, ctrl_dt, 5.0,
                                    [Load(body, magnitude, *PUSH_S)]).total * (1 + 1e-9)
    path = tmp_path / "pushed.toml"
    path.write_text(text + f"[guard]\nmargin = {margin!r}\n")
    return load_scenario(path)


def _resisted_force(body: str, share: float) -> float:
    """A force [N] that loads joint 3 with `share` of its torque limit at most (through its lever)."""
    from mmsim.model.robot import shipped_robot

    sv = shipped_robot().limits.servos
    r3 = sv.lever(body)[2]
    return share * sv.torque_max[2] / r3 if r3 > 0 else share * 2.0 * sv.base_force_max_N


@settings(max_examples=14, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(body=st.sampled_from(("base",) + ARM_BODIES), direction=st.sampled_from(DIRECTIONS),
       share=st.sampled_from([0.3, 0.95]), fold=st.booleans())
def test_no_violation_at_the_smallest_accepted_margin_under_any_resisted_push(tmp_path, body, direction, share, fold):
    magnitude = _resisted_force(body, share)
    norm = math.sqrt(sum(c * c for c in direction))
    scenario = _pushed(tmp_path, body, [magnitude * c / norm for c in direction])
    result = Runner(scenario, controller=FoldToTheShell if fold else DriveToTheShell).run()
    assert result.violations == 0, (body, direction, magnitude, result.min_margin, scenario.guard.margin)


@pytest.mark.parametrize("ctrl_dt", [0.001, 0.1])
def test_no_violation_at_the_smallest_accepted_margin_at_1_khz_and_10_hz(tmp_path, ctrl_dt):
    for body, force, controller in (("link6", (0.0, 0.0, 150.0), DriveToTheShell),
                                    ("link6", (-150.0, 0.0, 0.0), FoldToTheShell)):
        result = Runner(_pushed(tmp_path, body, force, ctrl_dt), controller=controller).run()
        assert result.violations == 0, (ctrl_dt, body, force, result.min_margin)


def test_without_the_measured_servo_error_a_push_breaks_the_smallest_margin(tmp_path, monkeypatch):
    """The same push, with the stage blind to the servo's error: the wrist settles beyond its bound by the
    error over kappa, far more than the margin (this is what the measurement is for)."""
    monkeypatch.setattr(WorkspaceSafetyFilter, "servo_error", lambda self, t, q: (0.0, 0.0, 0.0))
    result = Runner(_pushed(tmp_path, "link6", (-50.0, 0.0, 0.0)), controller=FoldToTheShell).run()
    assert result.violations > 100 and result.min_margin < -1e-3


def test_the_margin_the_issue_found_too_small_is_refused_naming_the_bound(tmp_path, capsys):
    """0.1 mm at 100 Hz, a 50 N tug on the wrist: the loader now asks for what the load's step needs."""
    with pytest.raises(ScenarioError) as err:
        _pushed(tmp_path, "link6", (50.0, 0.0, 0.0), margin=1e-4)
    text = str(err.value)
    assert ": guard.margin: 0.0001 m is below " in text and "loads the scenario can put on joint 3" in text
    assert main(["run", str(tmp_path / "pushed.toml"), "--quiet"]) == 2


def test_the_levers_bound_every_joint_3_load_from_a_force(rng):
    """The loader's lever of each body about joint 3 bounds |J_com^T F| on j3 (MuJoCo's own Jacobian, random
    configurations): the margin's load term cannot be too small for any push direction."""
    from mmsim.model.robot import shipped_robot

    rb = shipped_robot()
    m, d = rb.model, mujoco.MjData(rb.model)
    jacp = np.zeros((3, m.nv))
    j3 = rb.dof_adr[5]
    levers = dict(rb.limits.servos.lever_m)
    for q in rng.uniform(rb.geometry.q_min, rb.geometry.q_max, size=(300, 6)):
        rb.set_state(d, (0.0, 0.0, 0.0), q)
        for body in ARM_BODIES:
            mujoco.mj_jacBodyCom(m, d, jacp, None, m.body(body).id)
            assert np.linalg.norm(jacp[:, j3]) <= levers[body][2] * 1.02 + 1e-12, body


def test_gravity_puts_no_load_on_the_joints(robot, model):
    """With zero commands the arm stays where it is: gravity is compensated (so it needs no margin)."""
    d = mujoco.MjData(model)
    robot.reset(d, (0.0, 0.0, 0.0), HOME_Q)
    q0 = robot.arm_q(d).copy()
    for _ in range(1000):
        mujoco.mj_step(model, d)
    assert np.max(np.abs(robot.arm_q(d) - q0)) < 1e-6


def test_the_servo_error_is_measured_and_met(arm):
    """Over one period the joint ran e slower than commanded: the next command makes up e on the active row."""
    from mmsim.model import kinematics as kin

    f = WorkspaceSafetyFilter(arm.geometry, arm.limits, WorkspaceBounds.of(arm.geometry, _Ws(), _Gd()), 5.0, 0.1)
    q = HOME_Q.copy()
    straight = -math.atan2(arm.geometry.d4, arm.geometry.a3)
    for q3 in np.linspace(-2.6, straight, 400):  # a state on the outer bound of the guard
        q[2] = q3
        if np.linalg.norm(kin.wrist_in_shoulder(arm.geometry, q)) >= f.bounds.P_out:
            break
    G = f.barrier_rows(q)[0]
    toward = math.copysign(1.0, -G)  # the rate of joint 3 that shrinks h_out
    blind, _ = f.apply(coordination(), observe((0, 0, 0), q, t=1.0), (0.0, 0.0, toward), 0.0, 0.0)
    f.reset()
    e = 0.05 * toward  # the joint ran 0.05 rad/s faster toward the shell than commanded
    f._last = (0.99, (q[0], q[1], q[2] - 0.01 * (blind[2] + e)), blind)
    assert f.servo_error(1.0, q)[2] == pytest.approx(-e, rel=1e-9)
    met, _ = f.apply(coordination(), observe((0, 0, 0), q, t=1.0), (0.0, 0.0, toward), 0.0, 0.0)
    assert met[2] - blind[2] == pytest.approx(-e, rel=1e-6)  # commanded e less toward it: it runs as the barrier asks


class _Ws:
    P_min, P_max, shoulder_margin = 0.42, 0.84, 0.05


class _Gd:
    margin = 0.01


@pytest.mark.parametrize("q_dot", [(math.nan, math.nan, math.nan), (0.0, 0.0, math.inf), (0.1, -math.inf, 0.0)])
def test_a_rate_that_is_not_finite_is_never_turned_into_motion(arm, q_dot):
    f = WorkspaceSafetyFilter(arm.geometry, arm.limits, WorkspaceBounds.of(arm.geometry, _Ws(), _Gd()), 5.0, 0.1)
    with pytest.raises(NonFiniteCommand, match="not finite"):
        f.apply(coordination(), observe((0, 0, 0), HOME_Q), q_dot, 0.0, 0.0)


class _NaNAfter(IKStrategy):
    """An IK that answers NaN from 0.3 s on (as mink did under extreme odometry noise)."""

    name = "analytic"

    def __init__(self, inner):
        self.inner = inner

    def solve(self, observation, r_A_dot, v_B, omega_B):
        if observation.t >= 0.3:
            return IKSolution((math.nan, math.nan, math.nan), False)
        return self.inner.solve(observation, r_A_dot, v_B, omega_B)


class GuardedWithABrokenIK(GuardedController):
    def __init__(self, setup):
        import dataclasses

        super().__init__(dataclasses.replace(setup, ik=_NaNAfter(setup.ik)))


def test_a_non_finite_ik_answer_is_a_fault_with_its_reason():
    from mmsim.scenario.loader import with_overrides

    result = Runner(with_overrides(load_scenario("line"), duration=1.0), controller=GuardedWithABrokenIK).run()
    assert result.verdict.status == "fault" and "not finite" in result.verdict.reason
    assert result.verdict.at_s == pytest.approx(0.3, abs=0.011)
    assert result.violations == 0 and np.all(np.isfinite(result.ctrl))
