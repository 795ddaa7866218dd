"""The guarantee's own checks, held from outside: each test computes what it expects from the scenario's
numbers and the simulated state (never from the code's own intermediate values), so a broken check fails it.

- the per-step check reads the simulated state at every physics step (a probe around mj_step recomputes the
  shoulder-wrist distance from MuJoCo's sites, independently of the sensor and the records);
- margins and counts are exact at both bounds and for NaN;
- faults end the run and keep no row of the state that diverged;
- the filter never lets an unfiltered command through, even when its solver fails;
- the guard's constants are the ones its derivation assumed (the barrier's rate is the scenario's kappa, the
  cylinder's radius has the guard's margin);
- every acceptance bound is tested just inside and just outside, against the documented formula.
tests/planted/guarantee.py plants a mistake in each of these; `python tests/run_planted.py -k guarantee`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mmsim.control.api import Command, Tick
from mmsim.control.safety_filter import WorkspaceSafetyFilter
from mmsim.errors import ScenarioError
from mmsim.model.workspace import WorkspaceBounds
from mmsim.paths import Line
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.scenario.types import Push, Scenario
from mmsim.sim.records import StepStats
from mmsim.sim.runner import Runner

from support import HOME_Q, HOME_WRIST, coordination, observe
from test_guarantee_loads import DriveToTheShell, FoldToTheShell

P_MIN, P_MAX = 0.42, 0.84


class StepProbe:
    """Wraps mujoco.mj_step: after each physics step, the shoulder-wrist distance of the state that step
    started from (the sites of its forward pass), from the sites' world positions alone."""

    def __init__(self, monkeypatch):
        self.P: list[float] = []
        self.H: list[float] = []
        real = mujoco.mj_step

        def step(m, d, nstep=1):
            wrist, shoulder = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "wrist_center"), \
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "shoulder")
            for _ in range(nstep):
                real(m, d)
                e = d.site_xpos[wrist] - d.site_xpos[shoulder]
                self.P.append(float(np.linalg.norm(e)))
                base = d.xmat[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")].reshape(3, 3)
                local = base.T @ e
                self.H.append(float(math.hypot(local[0], local[1])))

        monkeypatch.setattr(mujoco, "mj_step", step)


def _probed_run(monkeypatch, scenario, controller="guarded"):
    probe = StepProbe(monkeypatch)
    result = Runner(scenario, controller=controller).run()
    return result, np.array(probe.P), np.array(probe.H)


@pytest.mark.parametrize("name, seconds", [("noisy_odometry", 6.0), ("u_turn", 4.0)])
def test_the_per_step_distance_is_the_simulated_one_at_every_step(monkeypatch, name, seconds):
    """Against the sites of every physics step: not the controller's belief (its observation repeated over a
    tick), not a shoulder placed at the odometry's base pose (noisy_odometry has 2 cm of noise)."""
    sc = with_overrides(load_scenario(name), duration=seconds)
    result, P, H = _probed_run(monkeypatch, sc)
    n = result.P_step.size - 1  # the last is the final state's, after the last step
    assert n == P.size
    np.testing.assert_allclose(result.P_step[:n], P, atol=2e-6)  # float32 records
    np.testing.assert_allclose(result.horizontal_step[:n], H, atol=2e-6)
    assert np.ptp(np.diff(P)) > 0.0  # the distance moves within ticks: a check per tick would not see it


def test_the_margin_and_the_count_are_the_per_step_ones_on_both_sides(monkeypatch):
    """`paper` on u_turn leaves the workspace at the inner shell: the count is the steps outside, the margin
    the worst of both sides, from the probe's distances and the scenario's bounds."""
    sc = with_overrides(load_scenario("u_turn"), duration=22.0)
    result, P, _ = _probed_run(monkeypatch, sc, controller="paper")
    ws = sc.workspace
    outside = int(np.count_nonzero((P < ws.P_min) | (P > ws.P_max)))
    assert outside > 0 and abs(result.violations - outside) <= 1  # (the final state's step may add one)
    worst = min(float(np.min(P)) - ws.P_min, ws.P_max - float(np.max(P)))
    assert worst < 0 and result.min_margin == pytest.approx(worst, abs=2e-6)
    assert result.summary()["workspace"]["min_margin_m"] == pytest.approx(worst, abs=2e-6)


def _stats(distances: list[float]) -> StepStats:
    s = StepStats(P_MIN, P_MAX)
    for P in distances:  # a distance as a sensor vector along x
        s.block[s.fill] = (P, 0.0, 0.0)
        s.fill += 1
    s.reduce()
    return s


def test_the_bounds_themselves_are_inside_and_the_next_floats_are_outside():
    s = _stats([P_MIN, P_MAX, 0.6])
    assert s.violations == 0 and s.min_margin == 0.0
    s = _stats([math.nextafter(P_MIN, 0.0), 0.6, math.nextafter(P_MAX, 1.0)])
    assert s.violations == 2 and s.first_violation[0] == 0 and s.min_margin < 0.0


def test_a_nan_distance_is_a_violation_and_does_not_hide_the_others():
    s = _stats([0.6, math.nan, 0.5, 0.83])
    assert s.violations == 1 and s.first_violation[0] == 1
    assert s.min_distance == 0.5 and s.max_distance == 0.83  # the block's extremes are kept
    assert s.min_margin == pytest.approx(0.01)
    all_nan = _stats([math.nan, math.nan])
    assert all_nan.violations == 2 and math.isnan(all_nan.min_margin)


def test_a_diverged_tick_ends_the_run_and_leaves_no_row():
    """A push far beyond anything the arm resists (built in code: a file refuses it) diverges the physics."""
    sc = Scenario(name="diverges", source="", path=Line(HOME_WRIST, (HOME_WRIST[0] + 2, HOME_WRIST[1], HOME_WRIST[2])),
                  duration=3.0, disturbances=(Push(1.0, 1.5, "link6", (1e13, 0.0, 0.0)),))
    r = Runner(sc).run()
    assert r.verdict.status == "fault" and r.verdict.at_s == pytest.approx(1.0, abs=0.011)
    assert r.t[-1] < r.verdict.at_s - 1e-9  # the tick that diverged is not in the records
    assert np.all(np.isfinite(r.P_step)) and r.P_step.size == r.t.size * sc.rates.steps_per_tick
    assert np.all(np.isfinite(r.ctrl)) and np.all(np.isfinite(r.wrist))


def test_a_solver_that_fails_never_lets_the_nominal_command_through(arm, monkeypatch):
    import daqp

    f = WorkspaceSafetyFilter(arm.geometry, arm.limits, WorkspaceBounds.of(arm.geometry, _Ws(), _Gd()), 5.0, 0.1)
    monkeypatch.setattr(daqp, "solve", lambda *a, **k: (np.full(3, np.nan), 0.0, -1, None))
    out, telemetry = f.apply(coordination(), observe((0, 0, 0), HOME_Q), (5.0, -5.0, 5.0), 0.0, 0.0)
    assert out == (0.0, 0.0, 0.0) and telemetry[1] == 1.0


class _Ws:
    P_min, P_max, shoulder_margin = P_MIN, P_MAX, 0.05


class _Gd:
    margin = 0.01


def _drive(tmp_path, controller, extra: str = "", seconds: float = 2.5):
    path = tmp_path / "drive.toml"
    path.write_text(f'duration = {seconds}\n[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\n'
                    f'end = [3.55, -0.15, 0.95]\n{extra}')
    return Runner(load_scenario(path), controller=controller).run()


class DriveWithTheGuardedStage(DriveToTheShell):
    """The same drive through the last stage the guarded controller itself builds from the setup."""

    def __init__(self, setup):
        from mmsim.control.guarded import GuardedController

        super().__init__(setup)
        self.stage = GuardedController(setup).joint_stages[-1]


@pytest.mark.parametrize("kappa, controller", [(2.0, DriveToTheShell), (5.0, DriveWithTheGuardedStage)])
def test_the_barrier_closes_in_at_the_scenarios_kappa(tmp_path, kappa, controller):
    """Driven at full speed toward the outer shell, the wrist's distance to the guard's bound shrinks as
    e^(-kappa t) (h_dot = -kappa h, h = P_out^2 - P^2): the rate fitted from the simulated state is kappa."""
    r = _drive(tmp_path, controller, f"[guard]\nkappa = {kappa}\nmargin = 0.01\n", seconds=3.0)
    P_out = P_MAX - 0.01
    h = P_out ** 2 - r.P_step.astype(float) ** 2
    t = np.arange(h.size) * 0.001
    window = (h > 1e-3) & (h < 2e-2) & (t > 0.2)  # where the barrier rules, away from its floor
    slope = np.polyfit(t[window], np.log(h[window]), 1)[0]
    assert -slope == pytest.approx(kappa, rel=0.1), (slope, kappa)


def test_the_singular_cylinder_keeps_the_guards_margin(tmp_path):
    """j2 driven to swing the wrist over the shoulder: the horizontal distance stays at d3 + shoulder margin
    + the guard's margin (from the scenario's numbers and the model's d3), less what sampling allows."""

    class SwingOver(DriveToTheShell):
        def step(self, observation):
            q, hold = observation.arm_q, self.hold
            out, _ = self.stage.apply(coordination(), observation, (0.0, 1.0, 5.0 * (hold[2] - q[2])), 0.0, 0.0)
            return Tick(Command(0.0, 0.0, (*out, 0.0, 0.0, 0.0)), ())

    from mmsim.model.robot import shipped_robot

    d3 = shipped_robot().geometry.d3
    r = _drive(tmp_path, SwingOver, "[start]\narm_deg = [0, 60, -150, 0, -20, 0]\n[guard]\nmargin = 0.02\n", 3.0)
    floor = d3 + 0.05 + 0.02
    assert r.min_horizontal == pytest.approx(floor, abs=1.5e-3), (r.min_horizontal, floor)


def test_the_inner_shell_holds_with_the_guards_margin(tmp_path):
    r = _drive(tmp_path, FoldToTheShell, "[guard]\nmargin = 0.02\n")
    assert r.min_distance == pytest.approx(P_MIN + 0.02, abs=1e-3) and r.violations == 0


def _margin_bound(ctrl_dt: float, kappa: float) -> float:
    """docs/paper.md section 6's minimum margin, from the model's constants (no pushes, no obstacles)."""
    from mmsim.model.robot import shipped_robot

    rb = shipped_robot()
    g, lim, sv = rb.geometry, rb.limits, rb.limits.servos
    L = math.hypot(g.a3, g.d4)
    slope = g.a2 * L / P_MIN
    qd3, tau3 = lim.q_dot_max[2], lim.servo_time_constant_s[2]
    sampling = g.a2 * L * qd3 ** 2 * ctrl_dt ** 2 / (2 * P_MIN)
    lag = slope * kappa * ctrl_dt * qd3 * tau3
    base_stop = sv.base_coupling_kg_m * math.sqrt(2) * sv.base_force_max_N / sv.total_mass_kg
    return sampling + lag + slope * base_stop * (ctrl_dt + tau3) / sv.kv[2]


@pytest.mark.parametrize("ctrl_dt, kappa", [(0.1, 5.0), (0.01, 5.0), (0.05, 12.0)])
def test_the_margin_is_accepted_just_above_its_bound_and_refused_just_below(tmp_path, ctrl_dt, kappa):
    low = _margin_bound(ctrl_dt, kappa)
    base = (f'[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [3.55, -0.15, 0.95]\n'
            f"[rates]\nctrl_dt = {ctrl_dt}\nlog_dt = {ctrl_dt}\n[gains]\nk_A = 3\nk_B = 3\n")
    path = tmp_path / "m.toml"
    path.write_text(base + f"[guard]\nkappa = {kappa}\nmargin = {low * 1.001!r}\n")
    load_scenario(path)
    path.write_text(base + f"[guard]\nkappa = {kappa}\nmargin = {low * 0.999!r}\n")
    with pytest.raises(ScenarioError, match="guard.margin: .* is below"):
        load_scenario(path)


@pytest.mark.parametrize("kappa_dt, ok", [(0.999, True), (1.0, False)])
def test_kappa_times_the_period_must_be_below_one(tmp_path, kappa_dt, ok):
    path = tmp_path / "k.toml"
    path.write_text('[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [3.55, -0.15, 0.95]\n'
                    f"[rates]\nctrl_dt = 0.05\nlog_dt = 0.05\n[gains]\nk_A = 3\nk_B = 3\n"
                    f"[guard]\nkappa = {kappa_dt / 0.05!r}\nmargin = 0.02\n")
    if ok:
        load_scenario(path)
    else:
        with pytest.raises(ScenarioError, match="guard.kappa: kappa \\* rates.ctrl_dt must be < 1"):
            load_scenario(path)


@pytest.mark.parametrize("q3_deg, ok", [(-225.0, False), (-210.0, True)])
def test_a_start_below_P_min_is_refused(tmp_path, q3_deg, ok):
    """q3 = -225 deg puts the wrist 0.346 m from the shoulder, inside P_min = 0.42 m; -210 deg does not."""
    from mmsim.model import workspace as wsp
    from mmsim.model.robot import shipped_robot

    P = wsp.shell_distance(shipped_robot().geometry, math.radians(q3_deg))
    assert (P >= P_MIN) == ok
    path = tmp_path / "s.toml"
    path.write_text(f'[start]\narm_deg = [0, 30, {q3_deg}, 0, -20, 0]\n[path]\ntype = "line"\n'
                    'start = [0.55, -0.15, 0.95]\nend = [3.55, -0.15, 0.95]\n')
    if ok:
        try:
            load_scenario(path)
        except ScenarioError as err:
            assert "outside the workspace" not in str(err)
    else:
        with pytest.raises(ScenarioError, match="start.arm_deg: puts the wrist 0.346 m from the shoulder"):
            load_scenario(path)


def test_the_longest_period_the_loader_accepts_checks_every_one_of_its_steps():
    """10 000 physics steps a control period (the loader's most): each step's distance is recorded, in a block
    that holds the whole period (it held 8192, and such a run ended in a traceback)."""
    from mmsim.scenario.loader import MAX_STEPS_PER_TICK, parse_scenario

    sc = parse_scenario('duration = 0.3\n[rates]\nsim_dt = 1e-5\nctrl_dt = 0.1\n[path]\ntype = "line"\n'
                        'start = [0.55, -0.15, 0.95]\nend = [3.0, -0.15, 0.95]\n', "fine.toml")
    assert sc.rates.steps_per_tick == MAX_STEPS_PER_TICK
    r = Runner(sc).run()
    assert r.verdict.status == "incomplete" and r.t.size == 3
    assert r.P_step.size == 3 * MAX_STEPS_PER_TICK + 1 and np.all(np.isfinite(r.P_step)) and r.violations == 0
