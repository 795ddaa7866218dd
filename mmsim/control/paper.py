"""The paper's controller (Egerstedt & Hu 2000): `PaperController` with the printed formulas' errors
corrected (`--controller paper`), `PrintedController` exactly as printed (`--controller printed`).

Both are the pipeline of `mmsim.control.coordinated` with the paper's parts:
- `PaperReferenceLaw`, the virtual vehicles: s_A_dot = S_AB c_A e^{-alpha_A rho_A} v_A0 / |r_A'| (eq. 9),
  s_B_dot = S_BA c_B e^{-alpha_B rho_B} (eq. 7 with |r_B'| = v_B0 by eq. 13), with the calibrations
  c_B = e^{alpha_B v_B0 / gamma} (Sec. 4.1) and its arm analogue c_A = e^{alpha_A v_A0 / k_A};
- `PaperBaseLaw`, Algorithm 3.1 (eq. 8): v_B = gamma rho_B cos(dtheta_B),
  omega_B = k_B dtheta_B + theta_Bd_dot (corrected; printed: + theta_Bd).
No governor and no stages: the command goes to the robot as the law computes it (the runner clips it to
the actuators' ranges). docs/paper.md lists every correction and every other difference.
"""

from __future__ import annotations

import math

from mmsim.control.api import ControllerSetup
from mmsim.control.coordinated import PRINTED, BaseLaw, CoordinatedController, Coordination, Errata, ReferenceLaw
from mmsim.scenario.types import Gains

# theta_Bd_dot = (dx dy_dot - dy dx_dot) / (rho_B^2 + eps^2): the eps guards rho_B -> 0 [m].
THETA_BD_RATE_EPS_M = 0.01
# Below this base tracking error theta_Bd = atan2(dy, dx) is undefined and is held [m].
THETA_BD_HOLD_M = 1e-6
# Once the base reference stands still (the path's end), the heading loop is weighted by
# rho_B^2 / (rho_B^2 + HEADING_FADE_M^2) [m]: the base stops on its reference instead of spinning round it.
HEADING_FADE_M = 0.02


def arm_calibration(gains: Gains, errata: Errata = Errata()) -> float:
    """c_A: the scenario's, else e^{alpha_A v_A0 / k_A} (`Gains.c_A_value`); 1 as printed (the paper gives none)."""
    if gains.c_A is None and errata.calibration:
        return 1.0
    return gains.c_A_value


class PaperReferenceLaw(ReferenceLaw):
    """Eqs. (7) and (9) with the coordination terms S_BA and S_AB."""

    def __init__(self, gains: Gains, errata: Errata = Errata()):
        self.gains = gains
        self.c_A, self.c_B = arm_calibration(gains, errata), gains.c_B_value

    def eq9(self, S_AB: float, rho_A: float, speed_A: float) -> float:
        """Eq. (9): s_A_dot = S_AB c_A exp(-alpha_A rho_A) v_A0 / sqrt(p_A'^2 + q_A'^2) [path units/s]."""
        g = self.gains
        return S_AB * self.c_A * math.exp(-g.alpha_A * rho_A) * g.v_A0 / speed_A

    def eq7(self, phi: float, rho_B: float) -> float:
        """Eq. (7) with eq. (13): |r_B'| = v_B0, so s_B_dot = phi c_B exp(-alpha_B rho_B), phi = S_BA."""
        return phi * self.c_B * math.exp(-self.gains.alpha_B * rho_B)

    def gripper_rate(self, c: Coordination) -> float:
        return self.eq9(c.S_AB, c.rho_A, c.speed_A)

    def base_rate(self, c: Coordination, s_A_dot: float) -> float:
        return self.eq7(c.S_BA, c.rho_B)


class PaperBaseLaw(BaseLaw):
    """Algorithm 3.1 (eq. 8): toward the base reference at a speed proportional to the distance."""

    def __init__(self, gains: Gains, errata: Errata = Errata()):
        self.gains, self.printed_heading = gains, errata.heading_law
        self.theta_Bd = 0.0

    def reset(self, theta_B: float) -> None:
        self.theta_Bd = theta_B

    def heading_error(self, dx: float, dy: float, rho_B: float, theta_B: float) -> float:
        """dtheta_B = theta_Bd - theta_B wrapped to (-pi, pi] [rad], as printed too (docs/paper.md, section 5);
        theta_Bd = atan2(dy, dx) is held while rho_B ~ 0, where it is undefined. (dx, dy): base reference
        minus base [m]."""
        if rho_B > THETA_BD_HOLD_M:
            self.theta_Bd = math.atan2(dy, dx)
        return math.remainder(self.theta_Bd - theta_B, 2.0 * math.pi)

    @staticmethod
    def theta_Bd_rate(dx: float, dy: float, rho_B: float, theta_B: float, v_B: float, x_Bd_dot: float,
                      y_Bd_dot: float) -> float:
        """theta_Bd_dot = (dx dy_dot - dy dx_dot) / (rho_B^2 + eps^2) [rad/s], the base moving at v_B [m/s]
        along theta_B and its reference at (x_Bd_dot, y_Bd_dot) [m/s]."""
        dx_dot = x_Bd_dot - v_B * math.cos(theta_B)
        dy_dot = y_Bd_dot - v_B * math.sin(theta_B)
        return (dx * dy_dot - dy * dx_dot) / (rho_B * rho_B + THETA_BD_RATE_EPS_M**2)

    def command(self, c: Coordination, x_Bd_dot: float, y_Bd_dot: float) -> tuple[float, float, float, float]:
        g = self.gains
        dx, dy = c.x_Bd - c.x_B, c.y_Bd - c.y_B
        dtheta_B = self.heading_error(dx, dy, c.rho_B, c.theta_B)
        v_B = g.gamma * c.rho_B * math.cos(dtheta_B)
        if self.printed_heading:  # as printed: an angle added to a rate
            return v_B, g.k_B * dtheta_B + self.theta_Bd, self.theta_Bd, dtheta_B
        omega_B = g.k_B * dtheta_B + self.theta_Bd_rate(dx, dy, c.rho_B, c.theta_B, v_B, x_Bd_dot, y_Bd_dot)
        if x_Bd_dot == 0.0 and y_Bd_dot == 0.0:  # the reference has stopped: the base stops on it
            rho2 = c.rho_B * c.rho_B
            omega_B *= rho2 / (rho2 + HEADING_FADE_M**2)
        return v_B, omega_B, self.theta_Bd, dtheta_B


class PaperController(CoordinatedController):
    """`--controller paper`: the paper's algorithm with the printed formulas' errors corrected."""

    errata_kept = Errata()

    def __init__(self, setup: ControllerSetup):
        gains, errata = setup.scenario.gains, self.kept_errata(setup)
        super().__init__(setup, reference_law=PaperReferenceLaw(gains, errata), base_law=PaperBaseLaw(gains, errata),
                         errata=errata)

    def kept_errata(self, setup: ControllerSetup) -> Errata:
        """The printed errors this controller keeps on this scenario."""
        return self.errata_kept


class PrintedController(PaperController):
    """`--controller printed`: the algorithm exactly as printed, its errors included; the scenario's
    `printed.S_BA_jump` takes S_BA's smoothing away too."""

    errata_kept = PRINTED

    def kept_errata(self, setup: ControllerSetup) -> Errata:
        return self.errata_kept._replace(S_BA_jump=setup.scenario.printed.S_BA_jump)
