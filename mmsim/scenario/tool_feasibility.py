"""Checks of a tool task against the robot: the wrist joints' limits along the path (docs/orientation.md).

The wrist centre's path (the scenario's `path` once it has a [tool]) gets every check of
`mmsim.scenario.feasibility` (reach, the band, the guard). What is left is the wrist: the angles j4..j6 that
an orientation needs depend on the forearm's orientation, so on where the base is, which the controller
decides as it goes. The check therefore takes the arm's nominal pose: the base R_d behind the wrist centre
along the path's horizontal tangent and facing along it (where the guarded controller's base settles on a
straight path), the arm on the start's branch; and it follows the wrist's angles continuously from the
start's (the solution nearest the start's angles at s_A, then the nearest at each next sample). It rejects a
task that takes j4, j5 or j6 within WRIST_MARGIN_RAD of a limit there; for j6, whose range is more than a
turn, it says which start angle would keep the roll inside its range when that exists. The controller keeps
the real limits at run time whatever this estimate says (`mmsim.control.orientation`).
"""

from __future__ import annotations

import math

import numpy as np

from mmsim.model import kinematics as kin
from mmsim.model import wrist as wr
from mmsim.model.spec import ARM_JOINTS, ArmGeometry

NOMINAL_SAMPLES = 241  # samples of the path at which the wrist's angles are followed
WRIST_MARGIN_RAD = 0.1  # [rad] the nominal wrist angles stay this far inside the limits
_TWO_PI = 2.0 * math.pi


def _home_arm_q() -> tuple[float, ...]:
    from mmsim.model.robot import shipped_robot  # the `home` keyframe: the start when start.arm_deg is not set

    return shipped_robot().home_arm_q()


def _nearest_turn(a: float, ref: float) -> float:
    """a + 2 pi k nearest ref [rad]."""
    return ref + math.remainder(a - ref, _TWO_PI)


def nominal_arm(sc, geom: ArmGeometry, start_q) -> tuple[np.ndarray, np.ndarray]:
    """(s (n,), q (n, 6) [rad]): the arm's nominal pose along the path (the module docstring), from s_A on."""
    g = sc.gains
    R_d = sc.guard.R_d if sc.guard.R_d is not None else 0.5 * (g.R_min + g.R_max)
    rho = kin.planar_terms(geom, start_q[1], start_q[2])[0]
    elbow = math.sin(start_q[2] + math.atan2(geom.d4, geom.a3))
    shoulder_sign, elbow_sign = math.copysign(1.0, rho), math.copysign(1.0, elbow)
    path, out = sc.path, np.empty((3, 3))
    prev = tuple(float(v) for v in start_q[3:6])
    s_all, q_all = [], []
    for s in np.linspace(sc.start.s_A, path.s_end, NOMINAL_SAMPLES):
        path.eval_into(float(s), out)
        (x, y, z), (dx, dy, _) = out[0].tolist(), out[1].tolist()
        h = math.hypot(dx, dy)
        theta = math.atan2(dy, dx)
        bx, by = x - R_d * dx / h, y - R_d * dy / h  # the base, R_d behind along the tangent
        c, sn = math.cos(theta), math.sin(theta)
        p = (c * (x - bx) + sn * (y - by), -sn * (x - bx) + c * (y - by), z - geom.shoulder_height_m)
        q123 = wr.arm_angles(geom, p, shoulder_sign, elbow_sign)
        if q123 is None:  # out of reach on this pose: the reach checks speak for the path
            continue
        R36 = wr.frame3(theta, q123).T @ sc.tool.path.rotation(float(s))
        best = None
        for q4, q5, q6 in wr.wrist_angles(R36):
            cand = (_nearest_turn(q4, prev[0]), q5, _nearest_turn(q6, prev[2]))
            dist = sum((a - b) ** 2 for a, b in zip(cand, prev))
            if best is None or dist < best[0]:
                best = (dist, cand)
        prev = best[1]
        s_all.append(float(s))
        q_all.append((*q123, *prev))
    return np.array(s_all), np.array(q_all).reshape(-1, 6)


def check_tool(sc, geom: ArmGeometry, fail) -> None:
    """fail(field, message) for the first wrist joint the tool task takes past its limits (module docstring)."""
    if sc.tool is None:
        return
    start_q = sc.start.arm_q if sc.start.arm_q is not None else _home_arm_q()
    s, q = nominal_arm(sc, geom, start_q)
    m = WRIST_MARGIN_RAD
    for j in (4, 3, 5):  # j5, j4, j6: the tool axis against the forearm first
        lo, hi = geom.q_min[j] + m, geom.q_max[j] - m
        bad = np.flatnonzero((q[:, j] < lo) | (q[:, j] > hi))
        if not bad.size:
            continue
        i = int(bad[0])
        where = (f"at s = {s[i]:.3g} (tool point ({', '.join(f'{v:.2f}' for v in sc.tool.path.tool.position(s[i]))}) "
                 f"m) on the arm's nominal pose (the base R_d behind the wrist, docs/orientation.md)")
        limits = f"[{math.degrees(geom.q_min[j]):.0f}, {math.degrees(geom.q_max[j]):.0f}] deg"
        name = ARM_JOINTS[j]
        if j == 5:
            lo_q, hi_q = float(q[:, j].min()), float(q[:, j].max())
            if hi_q - lo_q <= hi - lo:  # the roll fits j6's range from another start angle
                start6 = start_q[5] + 0.5 * (lo + hi) - 0.5 * (lo_q + hi_q)
                fail("start.arm_deg[5]" if sc.start.arm_q is not None else "start.arm_deg",
                     f"the tool's orientation takes j6 through [{math.degrees(lo_q):.0f}, {math.degrees(hi_q):.0f}] "
                     f"deg from its start angle {math.degrees(start_q[5]):.0f} deg, {where}, past its limits "
                     f"{limits} less {math.degrees(m):.1f} deg; start j6 at about {math.degrees(start6):.0f} deg")
            fail("tool.orientation", f"needs j6 to turn through {math.degrees(hi_q - lo_q):.0f} deg along the path, "
                                     f"more than its range {limits} allows, less {math.degrees(m):.1f} deg at each end")
        hint = " (the tool axis too far from the forearm's)" if j == 4 else ""
        fail("tool.orientation", f"needs {name} = {math.degrees(q[i, j]):.1f} deg{hint} {where}, beyond its limits "
                                 f"{limits} less {math.degrees(m):.1f} deg")
