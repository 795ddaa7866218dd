"""Tests for mmsim.control.coordination: the rho_r_dot formula of Sec. 3.3 against finite differences, and the signs
the corrected S_BA / S_AB promise (docs/paper.md, corrections C2 and C3), over many random reference states.

What the corrected design promises, derived from the formulas (E_B = exp(-mu_B soft_sign(R_max - rho_r, w)),
E_A = exp(mu_A (R_min - rho_r))):

- base term   = |r_B'| cos_b S_BA n_B = |r_B'| n_B (cos_b - |cos_b| E_B), n_B > 0 the nominal s_B_dot.
  For rho_r >= R_max, soft_sign <= 0 for every width w >= 0, so E_B >= 1 and the term is <= 0; it is < 0
  when rho_r > R_max and cos_b != 0. At rho_r = R_max exactly E_B = 1: the term is 0 for cos_b > 0 (the
  base reference stops) and 2 |r_B'| cos_b n_B < 0 otherwise.
- arm term    = -|r_A'| cos_a S_AB n_A = |r_A'| n_A (|cos_a| E_A - cos_a).
  For rho_r <= R_min, E_A >= 1 and the term is >= 0; it is > 0 when rho_r < R_min and cos_a != 0.
- sgn(0) = 0: with cos = 0 the S term is exactly 1 and the contribution exactly 0.
- Beyond R_max the arm's term is not controlled: the sum is positive where |cos_b| is small (docs/paper.md,
  section 4, claim 3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmsim.control import coordination as coord
from mmsim.scenario.types import Gains

N_STATES = 2000
FD_STEP_S = 1e-6  # [s] central difference step for rho_r_dot
FD_TOL_MPS = 1e-7  # central differences: h^2 |rho_r'''| ~ 1e-12, round-off eps |r| / h ~ 1e-9
PRINTED_MISMATCH_MPS = 1e-3  # a rate this far from the finite difference is wrong, not round-off
GAINS = Gains()
# sgn(R_max - rho_r) replaced by clip(., -1, 1) over these widths [m]; 0 is the printed jump.
WIDTHS = {"printed_jump": 0.0, "width_2cm": GAINS.coordination_width, "width_10cm": 0.1}


def _states(rng: np.random.Generator, n: int, rho_lo: float, rho_hi: float) -> dict[str, np.ndarray]:
    """n random reference states: positions of both reference points with rho_r in [rho_lo, rho_hi] [m],
    random path headings, path speeds |r'| > 0 and nominal reference rates s_dot > 0."""
    r_Ad = rng.uniform(-5.0, 5.0, (n, 2))
    rho_r = rng.uniform(rho_lo, rho_hi, n)
    bearing = rng.uniform(-math.pi, math.pi, n)
    r_Bd = r_Ad + rho_r[:, None] * np.stack([np.cos(bearing), np.sin(bearing)], axis=1)
    theta_Br, theta_Ar = rng.uniform(-math.pi, math.pi, (2, n))
    speed_B, speed_A = rng.uniform(0.05, 2.0, (2, n))  # |r_B'|, |r_A'| (not arc length in general)
    nominal_B, nominal_A = rng.uniform(0.01, 3.0, (2, n))  # c e^{-alpha rho} v0 / |r'| > 0
    mu_A, mu_B = rng.uniform(0.5, 30.0, n), rng.uniform(0.2, 4.0, n)
    d = r_Bd - r_Ad
    Delta_r = np.arctan2(d[:, 1], d[:, 0])  # from the gripper reference to the base reference
    return {
        "r_Ad": r_Ad, "r_Bd": r_Bd, "rho_r": np.hypot(d[:, 0], d[:, 1]), "theta_Br": theta_Br,
        "theta_Ar": theta_Ar, "speed_B": speed_B, "speed_A": speed_A, "nominal_B": nominal_B,
        "nominal_A": nominal_A, "mu_A": mu_A, "mu_B": mu_B,
        "cos_base": np.cos(Delta_r - theta_Br), "cos_arm": np.cos(Delta_r - theta_Ar),
    }


def _terms(st: dict, i: int, width: float, R_min: float = GAINS.R_min, R_max: float = GAINS.R_max,
           S_AB=coord.S_AB) -> tuple[float, float]:
    """(base term, arm term) of rho_r_dot [m/s] with the S terms applied to the nominal rates."""
    S_BA = coord.S_BA(st["cos_base"][i], st["rho_r"][i], R_max, st["mu_B"][i], width)
    S_ab = S_AB(st["cos_arm"][i], st["rho_r"][i], R_min, st["mu_A"][i])
    return coord.rho_r_rate_terms(st["speed_B"][i], st["cos_base"][i], S_BA * st["nominal_B"][i],
                                  st["speed_A"][i], st["cos_arm"][i], S_ab * st["nominal_A"][i])


def _printed_S_AB(cos_arm: float, rho_r: float, R_min: float, mu_A: float) -> float:
    """Sec. 3.3 as printed: S_AB = 1 + sgn{cos(Delta_r - theta_Ar)} e^{mu_A (R_min - rho_r)}."""
    return 1.0 + coord.sgn(cos_arm) * math.exp(mu_A * (R_min - rho_r))


def _rho_r_after(st: dict, i: int, s_B_dot: float, s_A_dot: float, dt: float, theta_Ar: float) -> float:
    """rho_r after both reference points moved dt along their headings at |r'| s_dot."""
    vB = st["speed_B"][i] * s_B_dot * np.array([math.cos(st["theta_Br"][i]), math.sin(st["theta_Br"][i])])
    vA = st["speed_A"][i] * s_A_dot * np.array([math.cos(theta_Ar), math.sin(theta_Ar)])
    d = (st["r_Bd"][i] + dt * vB) - (st["r_Ad"][i] + dt * vA)
    return math.hypot(d[0], d[1])


def _rho_r_rate_fd(st: dict, i: int, s_B_dot: float, s_A_dot: float, theta_Ar: float) -> float:
    """d rho_r / dt [m/s] by central differences of the reference points' positions."""
    ahead = _rho_r_after(st, i, s_B_dot, s_A_dot, FD_STEP_S, theta_Ar)
    behind = _rho_r_after(st, i, s_B_dot, s_A_dot, -FD_STEP_S, theta_Ar)
    return (ahead - behind) / (2 * FD_STEP_S)


# --- the rate formula ---------------------------------------------------------------------------


def test_rho_r_rate_terms_match_finite_differences(rng):
    """The two contributions add up to d rho_r / dt of the actual reference points, each on its own too."""
    st = _states(rng, N_STATES, 0.05, 3.0)
    for i in range(N_STATES):
        sB, sA = st["nominal_B"][i], st["nominal_A"][i]
        base, arm = coord.rho_r_rate_terms(st["speed_B"][i], st["cos_base"][i], sB,
                                           st["speed_A"][i], st["cos_arm"][i], sA)
        th = st["theta_Ar"][i]
        fd = _rho_r_rate_fd(st, i, sB, sA, th)
        fd_base = _rho_r_rate_fd(st, i, sB, 0.0, th)
        assert base + arm == pytest.approx(fd, abs=FD_TOL_MPS)
        assert base == pytest.approx(fd_base, abs=FD_TOL_MPS)


def test_printed_theta_Ar_does_not_match_the_rate(rng):
    """docs/paper.md C2: theta_Ar = atan2(p', q') as printed is the heading reflected about 45 degrees; the
    rho_r_dot expression needs atan2(q', p'). With the printed angle the arm's term is wrong."""
    st = _states(rng, N_STATES, 0.05, 3.0)
    wrong = 0
    for i in range(N_STATES):
        th = st["theta_Ar"][i]
        printed = math.atan2(math.cos(th), math.sin(th))  # atan2(p', q') with (p', q') = |r'| (cos, sin)
        d = st["r_Bd"][i] - st["r_Ad"][i]
        cos_printed = math.cos(math.atan2(d[1], d[0]) - printed)
        _, arm = coord.rho_r_rate_terms(1.0, 0.0, 0.0, st["speed_A"][i], cos_printed, 1.0)
        fd = _rho_r_rate_fd(st, i, 0.0, 1.0, th)
        wrong += abs(arm - fd) > PRINTED_MISMATCH_MPS
    assert wrong > N_STATES // 2


# --- the signs the corrected design promises -----------------------------------------------------


@pytest.mark.parametrize("width", WIDTHS.values(), ids=WIDTHS.keys())
def test_base_term_pulls_together_beyond_R_max(rng, width):
    st = _states(rng, N_STATES, GAINS.R_max, GAINS.R_max + 2.0)
    for i in range(N_STATES):
        base, _ = _terms(st, i, width)
        assert base < 0.0, (i, st["rho_r"][i], st["cos_base"][i])


@pytest.mark.parametrize("width", WIDTHS.values(), ids=WIDTHS.keys())
def test_arm_term_pushes_apart_inside_R_min(rng, width):
    st = _states(rng, N_STATES, 1e-3, GAINS.R_min)
    for i in range(N_STATES):
        _, arm = _terms(st, i, width)
        assert arm > 0.0, (i, st["rho_r"][i], st["cos_arm"][i])


@pytest.mark.parametrize("width", WIDTHS.values(), ids=WIDTHS.keys())
def test_signs_hold_exactly_at_the_band_edges(width):
    """At rho_r = R_max the base term is <= 0 and at rho_r = R_min the arm term is >= 0, both cos signs."""
    mu_A, mu_B, n = GAINS.mu_A, GAINS.mu_B, 0.7
    for cos in (0.8, -0.8):
        S_BA = coord.S_BA(cos, GAINS.R_max, GAINS.R_max, mu_B, width)
        assert S_BA == pytest.approx(1.0 - coord.sgn(cos), abs=1e-15)  # 0: the base reference stops
        base, _ = coord.rho_r_rate_terms(0.15, cos, S_BA * n, 1.0, 0.0, 0.0)
        assert base <= 0.0
        S_AB = coord.S_AB(cos, GAINS.R_min, GAINS.R_min, mu_A)
        assert S_AB == pytest.approx(1.0 - coord.sgn(cos), abs=1e-15)
        _, arm = coord.rho_r_rate_terms(0.15, 0.0, 0.0, 1.0, cos, S_AB * n)
        assert arm >= 0.0


@pytest.mark.parametrize("rho_r", [0.1, GAINS.R_min, 0.5, GAINS.R_max, 2.0], ids=lambda r: f"rho_r={r}")
def test_sgn_zero_leaves_the_nominal_speed(rho_r):
    """sgn(0) = 0 (module docstring): a reference moving perpendicular to A->B keeps S = 1, contributes 0."""
    for width in WIDTHS.values():
        assert coord.S_BA(0.0, rho_r, GAINS.R_max, GAINS.mu_B, width) == 1.0
    assert coord.S_AB(0.0, rho_r, GAINS.R_min, GAINS.mu_A) == 1.0
    assert coord.rho_r_rate_terms(0.15, 0.0, 1.3, 1.0, 0.0, 0.9) == (0.0, 0.0)
    assert coord.sgn(0.0) == 0.0 and coord.sgn(-0.0) == 0.0 and coord.sgn(1e-300) == 1.0 and coord.sgn(-1e-300) == -1.0


def test_printed_S_AB_pulls_the_arm_reference_toward_the_base(rng):
    """Sec. 3.3 prints S_AB with +: inside R_min, whenever the gripper reference heads toward the base
    reference (cos > 0) its term in rho_r_dot is negative and rho_r collapses (docs/paper.md C3)."""
    st = _states(rng, N_STATES, 1e-3, GAINS.R_min)
    toward = np.flatnonzero(st["cos_arm"] > 1e-3)
    assert toward.size > N_STATES // 3
    for i in toward:
        _, printed = _terms(st, i, 0.0, S_AB=_printed_S_AB)
        _, corrected = _terms(st, i, 0.0)
        assert printed < 0.0 < corrected


def test_soft_sign_matches_the_printed_sign_outside_the_band_and_is_continuous():
    w, mu_B, R_max = GAINS.coordination_width, GAINS.mu_B, GAINS.R_max
    for cos in (0.6, -0.6):
        outside = [R_max - 3 * w, R_max - w, R_max + w, R_max + 3 * w]
        for rho in outside:
            assert coord.S_BA(cos, rho, R_max, mu_B, w) == coord.S_BA(cos, rho, R_max, mu_B, 0.0)
        # Inside the band: Lipschitz with constant mu_B e^{mu_B} / w (no jump), monotone in rho_r.
        rho = np.linspace(R_max - 2 * w, R_max + 2 * w, 4001)
        S = np.array([coord.S_BA(cos, r, R_max, mu_B, w) for r in rho])
        lipschitz = mu_B * math.exp(mu_B) / w
        assert np.max(np.abs(np.diff(S))) <= lipschitz * (rho[1] - rho[0]) * (1 + 1e-9)
        assert np.all(np.diff(S) * -coord.sgn(cos) >= 0.0)  # cos > 0: falls; cos < 0: rises
        # The printed jump at R_max: from 1 - sgn e^{-mu_B} to 1 - sgn e^{mu_B}.
        eps = 1e-12
        jump = coord.S_BA(cos, R_max + eps, R_max, mu_B, 0.0) - coord.S_BA(cos, R_max - eps, R_max, mu_B, 0.0)
        assert jump == pytest.approx(-coord.sgn(cos) * (math.exp(mu_B) - math.exp(-mu_B)), rel=1e-12)


@pytest.mark.parametrize("width", WIDTHS.values(), ids=WIDTHS.keys())
def test_inside_the_band_the_base_reference_never_runs_backwards(rng, width):
    """For rho_r <= R_max - w, S_BA >= 1 - e^{-mu_B} > 0: coordination slows the base reference, never reverses it."""
    st = _states(rng, N_STATES, 1e-3, GAINS.R_max - width)
    for i in range(N_STATES):
        S = coord.S_BA(st["cos_base"][i], st["rho_r"][i], GAINS.R_max, st["mu_B"][i], width)
        assert S >= 1.0 - math.exp(-st["mu_B"][i]) - 1e-15
        assert S > 0.0


def _rho_r_dot_beyond_R_max(cos_base: float, rho_r: float) -> float:
    """rho_r_dot [m/s] at the default gains with both robots on their references (rho_A = rho_B = 0), the
    gripper reference running straight away from the base reference (cos(Delta_r - theta_Ar) = -1) and the
    base reference's path at cos(Delta_r - theta_Br) = cos_base (|r_B'| = v_B0, eq. 13; |r_A'| = 1)."""
    g = GAINS
    S_BA = coord.S_BA(cos_base, rho_r, g.R_max, g.mu_B, g.coordination_width)
    S_AB = coord.S_AB(-1.0, rho_r, g.R_min, g.mu_A)
    base, arm = coord.rho_r_rate_terms(g.v_B0, cos_base, S_BA * g.c_B_value, 1.0, -1.0, S_AB * g.c_A_value * g.v_A0)
    return base + arm


@pytest.mark.parametrize("side", [1.0, -1.0], ids=["base_path_away_from_A", "base_path_toward_A"])
def test_beyond_R_max_the_arm_term_outruns_the_base_where_cos_is_small(side):
    """docs/paper.md, claim 3: 'rho_r_dot < 0 when rho_r > R_max if cos(Delta_r - theta_Br) != 0' fails for
    small cosines. 4 cm beyond R_max, at the default gains, the base's term is v_B0 c_B |cos| |S_BA| with
    S_BA = 1 - sgn(cos) e^{mu_B}, the arm's v_A0 c_A S_AB: rho_r grows for |cos| below
    c* = v_A0 c_A S_AB / (v_B0 c_B (e^{mu_B} - sgn(cos))), 0.147 with the base path heading away from the
    gripper reference and 0.112 heading toward it; only beyond c* does the base term win."""
    g, rho_r = GAINS, GAINS.R_max + 0.04
    S_AB = 1.0 + math.exp(g.mu_A * (g.R_min - rho_r))  # the gripper reference moves away: its S_AB > 1
    c_star = g.v_A0 * g.c_A_value * S_AB / (g.v_B0 * g.c_B_value * (math.exp(g.mu_B) - side))
    lo, hi = 1e-9, 1.0  # rho_r_dot(side * cos) > 0 at lo, < 0 at hi: bisect for the sign change
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _rho_r_dot_beyond_R_max(side * mid, rho_r) > 0.0 else (lo, mid)
    assert lo == pytest.approx(c_star, abs=1e-9)
    assert c_star == pytest.approx(0.147 if side > 0 else 0.112, abs=0.0005)
    assert _rho_r_dot_beyond_R_max(side * 0.5 * c_star, rho_r) > 0.0
    assert _rho_r_dot_beyond_R_max(side * 2.0 * c_star, rho_r) < 0.0


def test_height_band_is_the_projected_workspace():
    """Sec. 3 derives R_min(z), R_max(z) from the projection of the shell; corrected (C5) it is
    mmsim.model.workspace.projected_bounds (the vectorised form the loader and the recording use); as
    printed, [dz^2 - P_min^2, P_max^2 - dz^2], its inner bound is 0 wherever |dz| < P_min."""
    from mmsim.model import workspace as wsp

    P_lo, P_hi, r = 0.42, 0.84, 0.2
    dz = np.linspace(-0.6, 0.6, 241)
    lo, hi = wsp.projected_bounds(P_lo, P_hi, dz, r)
    band = np.array([coord.height_band(float(z), P_lo, P_hi, r) for z in dz])
    np.testing.assert_allclose(band[:, 0], lo, atol=1e-12)
    np.testing.assert_allclose(band[:, 1], hi, atol=1e-12)
    printed = np.array([coord.height_band(float(z), P_lo, P_hi, r, printed=True) for z in dz])
    np.testing.assert_allclose(printed[:, 1], hi, atol=1e-12)
    np.testing.assert_allclose(printed[:, 0], np.sqrt(np.maximum(0.0, dz**2 - P_lo**2)), atol=1e-12)
    assert np.all(printed[np.abs(dz) < P_lo, 0] == 0.0) and np.all(band[:, 0] >= r)
