"""The arm's dextrous workspace: the shell of the wrist centre around the shoulder and its projection on
the floor plane. Pure functions on an `ArmGeometry` (no MuJoCo).

The shoulder-wrist distance depends on joint 3 alone (docs/paper.md, section 2):
    P(q3)^2 = a2^2 + a3^2 + d3^2 + d4^2 + 2 a2 (a3 c3 - d4 s3),
largest for the straight arm (singular) and smallest at an end of joint 3's range. The horizontal
distance sqrt(rho^2 + d3^2) is never below d3: the cylinder of radius d3 around axis 1 is the shoulder
singularity (rho = 0). At a height dz above the shoulder a shell [P_lo, P_hi] projects on the floor to
    R^2 in [max(r_singular^2, P_lo^2 - dz^2), P_hi^2 - dz^2]      (the paper's Sec. 3, corrected).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mmsim.model.kinematics import ArmGeometry


class Shell(NamedTuple):
    """The dextrous shell of the wrist centre around the shoulder, [m]."""

    P_min: float  # smallest shoulder-wrist distance over joint 3's range
    P_max: float  # the straight arm (singular)
    q3_straight: float  # joint 3 angle of the straight arm [rad]


def shell_distance(geom: ArmGeometry, q3: float) -> float:
    """P(q3): shoulder-wrist distance [m]. P^2 = a2^2 + a3^2 + d3^2 + d4^2 + 2 a2 (a3 c3 - d4 s3)."""
    a2, a3, d3, d4 = geom.a2, geom.a3, geom.d3, geom.d4
    return math.sqrt(a2 * a2 + a3 * a3 + d3 * d3 + d4 * d4 + 2.0 * a2 * (a3 * math.cos(q3) - d4 * math.sin(q3)))


def dextrous_shell(geom: ArmGeometry) -> Shell:
    """P_min and P_max of the wrist centre over joint 3's range [m] (no margins: P_max is singular)."""
    a2, a3, d3, d4 = geom.a2, geom.a3, geom.d3, geom.d4
    L = math.hypot(a3, d4)
    # a3 c3 - d4 s3 = L cos(q3 + beta): largest at q3 = -beta, smallest at pi - beta (mod 2 pi).
    beta = math.atan2(d4, a3)
    q3_straight = -beta
    P_max = math.sqrt((a2 + L) ** 2 + d3 * d3)
    lo, hi = geom.q_min[2], geom.q_max[2]
    candidates = [lo, hi]
    for k in range(-2, 3):
        q = math.pi - beta + 2.0 * math.pi * k
        if lo <= q <= hi:
            candidates.append(q)
    P_min = min(shell_distance(geom, q) for q in candidates)
    return Shell(P_min=P_min, P_max=P_max, q3_straight=q3_straight)


def shoulder_singularity_radius(geom: ArmGeometry, margin_m: float = 0.0) -> float:
    """Horizontal shoulder-wrist distance at which rho = 0 (it is d3), plus a margin [m]."""
    return geom.d3 + margin_m


def projected_bounds(P_lo: float, P_hi: float, dz, r_singular: float) -> tuple[np.ndarray, np.ndarray]:
    """[R_min, R_max] of the horizontal shoulder-wrist distance at heights dz above the shoulder [m].

    dz: a number or an array of them. R^2 in [max(r_singular^2, P_lo^2 - dz^2), P_hi^2 - dz^2]; both bounds
    are NaN where the height is out of reach (the interval is empty). Returns arrays shaped like dz.
    """
    dz2 = np.square(np.asarray(dz, dtype=float))
    r_max_sq = P_hi * P_hi - dz2
    r_min_sq = np.maximum(r_singular * r_singular, P_lo * P_lo - dz2)
    reach = r_max_sq > r_min_sq
    with np.errstate(invalid="ignore"):
        lo = np.where(reach, np.sqrt(np.where(reach, r_min_sq, 0.0)), np.nan)
        hi = np.where(reach, np.sqrt(np.where(reach, r_max_sq, 0.0)), np.nan)
    return lo, hi


class WorkspaceBounds(NamedTuple):
    """The bounds the guard keeps [m]: the checked workspace [P_min, P_max] shrunk by the guard's margin, and
    the shoulder's singular cylinder (radius d3) widened by the workspace's shoulder margin and the guard's."""

    P_out: float  # P_max - margin
    P_in: float  # P_min + margin
    r_cyl: float  # d3 + shoulder_margin + margin
    z_shoulder: float  # the shoulder's height above the floor

    @classmethod
    def of(cls, geometry: ArmGeometry, workspace, guard) -> "WorkspaceBounds":
        """From a scenario's `Workspace` (P_min, P_max, shoulder_margin) and `Guard` (margin)."""
        return cls(workspace.P_max - guard.margin, workspace.P_min + guard.margin,
                   shoulder_singularity_radius(geometry, workspace.shoulder_margin + guard.margin),
                   geometry.shoulder_height_m)


def height_reach(P_hi: float, r_singular: float) -> float:
    """Largest |dz| [m] at which the shell of outer radius P_hi reaches outside the singular cylinder."""
    return math.sqrt(max(0.0, P_hi * P_hi - r_singular * r_singular))
