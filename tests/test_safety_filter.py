"""The guard's final stage (`mmsim.control.safety_filter`): the workspace and the joint limits kept by the
final joint-rate command, whatever produced it. Its barrier rows against finite differences of the forward
kinematics, its answer against an independent enumeration of the QP's active sets, the fast path, a joint
at its stop that does not freeze the others, the soft fallback outside the margins; and in closed loop,
with commands saturated on purpose, no violation with either IK."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mmsim.control.guard import WorkspaceBounds
from mmsim.control.safety_filter import EPS_M2, JOINT_STOP_RAD, WorkspaceSafetyFilter
from mmsim.errors import ScenarioError
from mmsim.model import kinematics as kin
from mmsim.paths import Line, Polyline
from mmsim.scenario.types import Gains, Guard, Scenario, Start, Workspace
from mmsim.sim.runner import Runner

from conftest import random_arm_q
from support import HOME_Q, coordination, observe

N_STATES = 400
FD_STEP_S = 1e-6  # [s] finite-difference step of the barrier rates
BARRIER_FD_TOL = 1e-5  # [m^2/s]
QP_TOL = 1e-7  # the filter's objective against the enumeration's best, relative


def _filter(arm, guard: Guard = Guard(), workspace: Workspace = Workspace()) -> WorkspaceSafetyFilter:
    bounds = WorkspaceBounds.of(arm.geometry, workspace, guard)
    return WorkspaceSafetyFilter(arm.geometry, arm.limits, bounds, guard.kappa, guard.joint_limit_margin)


def _barriers(geom, q, b: WorkspaceBounds) -> np.ndarray:
    """(h_out, h_in, h_cyl) from the forward kinematics [m^2]."""
    e = kin.wrist_in_shoulder(geom, q)
    e2 = e @ e
    return np.array([b.P_out**2 - e2, e2 - b.P_in**2, e[0] ** 2 + e[1] ** 2 - b.r_cyl**2])


def _inside(arm, rng, n, f):
    out = []
    for q in random_arm_q(rng, arm, 20 * n):
        if min(kin.singularity_measures(arm.geometry, q)) > 0.02 and np.all(_barriers(arm.geometry, q, f.bounds) > 0):
            out.append(q)
    assert len(out) >= n
    return out[:n]


def _run(f, q, q_dot):
    return np.array(f.apply(coordination(), observe(np.zeros(3), q), tuple(q_dot), 0.0, 0.0)[0])


def test_the_barrier_rows_are_the_barrier_functions_rates(arm, rng):
    """h_dot of the forward kinematics, by finite differences, equals the rows' left-hand sides."""
    f = _filter(arm)
    for q in _inside(arm, rng, N_STATES, f):
        G, s_lo, s_hi, c2, c3, c_lo, P = f.barrier_rows(q)
        qd = rng.normal(size=3)
        q1 = q.copy()
        q1[:3] += FD_STEP_S * qd
        rates = (_barriers(arm.geometry, q1, f.bounds) - _barriers(arm.geometry, q, f.bounds)) / FD_STEP_S
        np.testing.assert_allclose(rates, [G * qd[2], -G * qd[2], c2 * qd[1] + c3 * qd[2]], atol=BARRIER_FD_TOL)
        assert P == pytest.approx(np.linalg.norm(kin.wrist_in_shoulder(arm.geometry, q)), abs=1e-12)
        h = _barriers(arm.geometry, q, f.bounds)
        assert (s_lo, s_hi, c_lo) == pytest.approx((-f.kappa * h[0], f.kappa * h[1], -f.kappa * h[2]))


def test_the_filtered_rates_keep_every_barrier_and_joint_limit(arm, rng):
    f = _filter(arm)
    changed = 0
    for q in _inside(arm, rng, N_STATES, f):
        q_nom = rng.normal(size=3) * rng.choice([0.3, 3.0, 30.0])  # in the limits, beyond them, far beyond
        out = _run(f, q, q_nom)
        lo, hi = f.joint_box(q)
        assert np.all(np.array(lo) - 1e-12 <= out) and np.all(out <= np.array(hi) + 1e-12)
        h0 = _barriers(arm.geometry, q, f.bounds)
        q1 = q.copy()
        q1[:3] += FD_STEP_S * out
        rates = (_barriers(arm.geometry, q1, f.bounds) - h0) / FD_STEP_S
        assert np.all(rates >= -f.kappa * h0 - BARRIER_FD_TOL), (q, q_nom, out)
        changed += not np.array_equal(out, q_nom)
    assert changed > N_STATES // 2


def _objective(J, x, x_nom):
    d = x - x_nom
    return float(d @ (J.T @ J + EPS_M2 * np.eye(3)) @ d)


def _best_by_enumeration(f, q, x_nom):
    """The QP's optimum over every active set of at most three constraints (KKT systems solved directly)."""
    lo, hi = f.joint_box(q)
    G, s_lo, s_hi, c2, c3, c_lo, _ = f.barrier_rows(q)
    rows = [(np.eye(3)[i], b) for i in range(3) for b in (lo[i], hi[i])]
    rows += [(np.array([0.0, 0.0, G]), s_lo), (np.array([0.0, 0.0, G]), s_hi), (np.array([0.0, c2, c3]), c_lo)]
    g = f.geometry
    rho, z, w, u = kin.planar_terms(g, q[1], q[2])
    J = np.array([[g.d3, -z, -w], [rho, 0.0, 0.0], [0.0, rho, u]])
    H = J.T @ J + EPS_M2 * np.eye(3)

    def feasible(x):
        return (np.all(np.array(lo) - 1e-9 <= x) and np.all(x <= np.array(hi) + 1e-9)
                and s_lo - 1e-9 <= G * x[2] <= s_hi + 1e-9 and c2 * x[1] + c3 * x[2] >= c_lo - 1e-9)

    best = None
    for k in range(4):
        for active in itertools.combinations(rows, k):
            A = np.array([a for a, _ in active]).reshape(k, 3)
            b = np.array([v for _, v in active])
            K = np.block([[H, A.T], [A, np.zeros((k, k))]])
            try:
                sol = np.linalg.solve(K, np.r_[H @ x_nom, b])
            except np.linalg.LinAlgError:
                continue
            x = sol[:3]
            if feasible(x) and (best is None or _objective(J, x, x_nom) < _objective(J, best, x_nom)):
                best = x
    return best, J


def test_the_filter_finds_the_closest_command(arm, rng):
    f = _filter(arm)
    for q in _inside(arm, rng, 150, f):
        x_nom = rng.normal(size=3) * 3.0
        out = _run(f, q, x_nom)
        best, J = _best_by_enumeration(f, q, x_nom)
        assert best is not None
        assert _objective(J, out, x_nom) <= _objective(J, best, x_nom) * (1 + QP_TOL) + 1e-12


def test_a_command_that_keeps_every_constraint_passes_untouched(arm, rng):
    f = _filter(arm)
    kept = 0
    for q in _inside(arm, rng, N_STATES, f):
        q_nom = rng.normal(size=3) * 0.05
        out, telemetry = f.apply(coordination(), observe(np.zeros(3), q), tuple(q_nom), 0.0, 0.0)
        if telemetry[1] == 0.0:
            assert out == tuple(q_nom)
            kept += 1
    assert kept > N_STATES // 2


def test_a_joint_at_its_stop_does_not_freeze_the_others(arm):
    """j2 at its upper stop, the IK asks j2 further up and j1, j3 too: j2 stops, j1 and j3 keep moving."""
    f = _filter(arm)
    q = HOME_Q.copy()
    q[1] = arm.geometry.q_max[1] - JOINT_STOP_RAD  # at the stop
    q_nom = np.array([0.3, 0.5, -0.2])
    out = _run(f, q, q_nom)
    assert out[1] <= 1e-12
    assert abs(out[0]) > 0.1 and abs(out[2]) > 0.05
    J = kin.position_jacobian(arm.geometry, q)
    assert (J @ out) @ (J @ q_nom) > 0.5 * np.linalg.norm(J @ q_nom) * np.linalg.norm(J @ out)  # toward the goal


def test_a_joint_slows_to_rest_at_its_stop(arm):
    f = _filter(arm)
    q = HOME_Q.copy()
    q[0] = arm.geometry.q_max[0] - 0.5
    speeds = []
    for _ in range(400):
        out = _run(f, q, np.array([5.0, 0.0, 0.0]))
        q[:3] += 0.01 * out
        speeds.append(out[0])
        assert q[0] <= arm.geometry.q_max[0] - JOINT_STOP_RAD + 1e-9
    assert speeds[0] == pytest.approx(arm.limits.q_dot_max[0])
    assert np.all(np.diff(speeds) <= 1e-12) and speeds[-1] < 1e-6


def test_outside_the_margin_the_wrist_comes_back_as_fast_as_the_joints_allow(arm):
    """A push left the wrist beyond P_max - margin: whatever the IK asks, joint 3 folds it back in."""
    f = _filter(arm)
    q = HOME_Q.copy()
    straight = -math.atan2(arm.geometry.d4, arm.geometry.a3)
    for q3 in np.linspace(-2.6, straight - 0.05, 40):
        q[2] = q3
        P = np.linalg.norm(kin.wrist_in_shoulder(arm.geometry, q))
        if P <= f.bounds.P_out:
            continue
        out = _run(f, q, np.array([0.0, 0.0, 1.0]))  # the IK asks to open the elbow further
        G = f.barrier_rows(q)[0]
        assert G * out[2] > 0.0  # h_out grows: back toward the shell


@st.composite
def _saturating(draw) -> Scenario:
    """Starts far from the path and facing away, high speeds and gains: commands beyond the joints' limits."""
    heading = draw(st.floats(-math.pi, math.pi))
    x0, y0 = 0.55 + draw(st.floats(-0.05, 0.05)), -0.15 + draw(st.floats(-0.05, 0.05))
    length = draw(st.floats(1.5, 3.0))
    end = (x0 + length * math.cos(heading), y0 + length * math.sin(heading), 0.95)
    path = Line((x0, y0, 0.95), end) if draw(st.booleans()) else Polyline(
        ((x0, y0, 0.95), end, (end[0] + 1.0 * math.cos(heading + 2.2), end[1] + 1.0 * math.sin(heading + 2.2), 0.95)),
        0.1)
    base = (draw(st.floats(-0.8, 0.8)), draw(st.floats(-0.8, 0.8)), math.radians(draw(st.floats(-180, 180))))
    speed = draw(st.floats(0.1, 0.6))
    gains = Gains(v_A0=speed, v_B0=speed, k_A=draw(st.floats(2.0, 60.0)), gamma=draw(st.floats(speed / 0.15, 6.0)))
    return Scenario(name="saturating", source="", path=path, duration=12.0, start=Start(base_pose=base), gains=gains)


@settings(max_examples=12, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenario=_saturating(), ik=st.sampled_from(["analytic", "mink"]))
def test_no_violation_when_the_commands_saturate_with_either_ik(scenario, ik):
    try:
        runner = Runner(scenario, ik=ik)
    except ScenarioError:  # a draw the loader refuses (a base too slow for the band at these speeds)
        assume(False)
    r = runner.run()
    assert r.violations == 0, (r.verdict, r.min_margin)
    assert r.verdict.status in ("ok", "incomplete"), r.verdict
    assert np.max(np.abs(r.telemetry["qd1"])) <= 1.0 + 1e-9  # the stage kept the joints' speed limits
    assert r.clipped["j1"] == r.clipped["j2"] == r.clipped["j3"] == 0
