"""Motion coordination of the two virtual vehicles (paper Sec. 3.3), corrected (docs/paper.md, section 3).

All angles [rad], distances [m], in the world's horizontal plane. Scalar functions on floats: they are
called every control tick.

    rho_r   = |r_Bd - r_Ad|                      projected distance between the reference points
    Delta_r = atan2(y_Bd - y_Ad, x_Bd - x_Ad)    direction from the gripper reference to the base's
    theta_Br = atan2(q_B', p_B'),  theta_Ar = atan2(q_A', p_A')   (printed with p', q' swapped: corrected)
    rho_r_dot = |r_B'| cos(Delta_r - theta_Br) s_B_dot - |r_A'| cos(Delta_r - theta_Ar) s_A_dot
    S_BA = 1 - sgn{cos(Delta_r - theta_Br)} exp(-mu_B sgn(R_max - rho_r))
    S_AB = 1 - sgn{cos(Delta_r - theta_Ar)} exp(mu_A (R_min - rho_r))   (printed with +: corrected)

Choices made on purpose:
- sgn(0) = 0: when cos(Delta_r - theta) = 0 the reference's motion does not change rho_r to first order,
  so coordination has nothing to act on and the term is 1 (nominal speed).
- The inner sgn(R_max - rho_r) of S_BA jumps at R_max, which makes S_BA chatter between 1 +- e^-mu_B and
  1 +- e^mu_B. With width w > 0 it is replaced by clip((R_max - rho_r) / w, -1, 1), continuous and equal
  to the printed sign outside R_max +- w. w = 0 keeps the printed jump.

The band [R_min, R_max] is fixed, or (Sec. 3) depends on the gripper reference's height: `height_band` is
the projection of a shell [P_lo, P_hi] around the shoulder at the height dz above it (C5 corrected, or as
printed).
"""

from __future__ import annotations

import math


def sgn(x: float) -> float:
    """Sign with sgn(0) = 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def soft_sign(x: float, width: float) -> float:
    """clip(x / width, -1, 1); the exact sign when width == 0."""
    if width <= 0.0:
        return sgn(x)
    return max(-1.0, min(1.0, x / width))


def S_BA(cos_base: float, rho_r: float, R_max: float, mu_B: float, width: float) -> float:
    """Base coordination term; cos_base = cos(Delta_r - theta_Br). Makes rho_r_dot <= 0 beyond R_max."""
    return 1.0 - sgn(cos_base) * math.exp(-mu_B * soft_sign(R_max - rho_r, width))


def S_AB(cos_arm: float, rho_r: float, R_min: float, mu_A: float, printed_sign: bool = False) -> float:
    """Gripper coordination term (corrected sign); cos_arm = cos(Delta_r - theta_Ar).

    Makes rho_r_dot >= 0 inside R_min: the arm's contribution is -|r_A'| cos_arm s_A_dot. printed_sign:
    the printed 1 + sgn{...} e^{...}, which speeds the reference toward the base inside R_min.
    """
    term = sgn(cos_arm) * math.exp(mu_A * (R_min - rho_r))
    return 1.0 + term if printed_sign else 1.0 - term


def rho_r_rate_terms(
    speed_B: float, cos_base: float, s_B_dot: float, speed_A: float, cos_arm: float, s_A_dot: float
) -> tuple[float, float]:
    """The base's and the gripper reference's contributions to rho_r_dot [m/s] (they add up to it).

    speed_B = |r_B'(s_B)|, speed_A = sqrt(p_A'^2 + q_A'^2).
    """
    return speed_B * cos_base * s_B_dot, -speed_A * cos_arm * s_A_dot


def height_band(dz: float, P_lo: float, P_hi: float, r_cylinder: float, printed: bool = False
                ) -> tuple[float, float]:
    """(R_min, R_max) [m] at the height dz [m] above the shoulder: the shell [P_lo, P_hi] [m] projected on
    the floor (Sec. 3, corrected as C5): R^2 in [max(r_cylinder^2, P_lo^2 - dz^2), P_hi^2 - dz^2], r_cylinder
    the singular cylinder's radius with its margin. printed: the interval as printed,
    [dz^2 - P_lo^2, P_hi^2 - dz^2] (with dz from the shoulder, C4 corrected), whose inner bound is 0 for
    every |dz| < P_lo. A negative square is taken as 0.
    """
    dz2 = dz * dz
    R_max = math.sqrt(max(0.0, P_hi * P_hi - dz2))
    if printed:
        return math.sqrt(max(0.0, dz2 - P_lo * P_lo)), R_max
    return max(r_cylinder, math.sqrt(max(0.0, P_lo * P_lo - dz2))), R_max
