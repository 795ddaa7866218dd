"""The guard: the parts that keep the wrist in the dextrous workspace whatever the paper's law asks
(docs/paper.md, section 6). Each is a stage of the pipeline in `mmsim.control.coordinated`.

- `WorkspaceBounds` (`mmsim.model.workspace`, where the loader's checks read it too): the bounds the guard
  keeps, inside the checked ones by its margin: Pmax' = P_max - margin, Pmin' = P_min + margin,
  r_c = d3 + shoulder_margin + margin (the shoulder singularity, rho = 0, is the cylinder of radius d3
  around axis 1).
- `SafetyGovernor` (a `ReferenceGovernor`): the gripper reference moves only as far as the shell around
  the actual shoulder allows. With e_d = r_Ad - s and g = e_d . r_A', s_A_dot <= kappa h_out(e_d) / (2 g)
  for g > 0, and the mirror bounds for the inner shell and the cylinder. The shoulder's own motion is left
  out (taken as zero), so it needs no base velocity estimate, which odometry noise and a held base would
  corrupt: the reference waits for the base. (It bounds the reference; the filter guarantees the wrist.)
- `WorkspaceSafetyFilter` (a `JointStage`, `mmsim.control.safety_filter`): the guarantee, enforced on the
  final joint-rate command whatever IK produced it (control barrier functions in joint space, with the
  joints' speed limits and stops, solved as a small QP).
"""

from __future__ import annotations

import math

from mmsim.control.coordinated import Coordination, ReferenceGovernor
from mmsim.model.workspace import WorkspaceBounds

__all__ = ["SafetyGovernor", "WorkspaceBounds"]


class SafetyGovernor(ReferenceGovernor):
    """The gripper reference stays inside the guard's shell around the actual (still) shoulder."""

    telemetry_fields = ("governor_active",)

    def __init__(self, bounds: WorkspaceBounds, kappa: float):
        self.bounds, self.kappa = bounds, kappa

    def bound(self, c: Coordination) -> float:
        """Largest s_A_dot that keeps the reference inside the shell around the shoulder (taken still)."""
        b, kappa = self.bounds, self.kappa
        ex, ey, ez = c.x_Ad - c.x_B, c.y_Ad - c.y_B, c.z_Ad - b.z_shoulder
        dx, dy, dz = c.dp_A, c.dq_A, c.dh_A
        e2 = ex * ex + ey * ey + ez * ez
        eh2 = ex * ex + ey * ey
        g = ex * dx + ey * dy + ez * dz  # d|e_d|^2/ds / 2
        gh = ex * dx + ey * dy
        bound = math.inf
        if g > 0.0:
            bound = min(bound, kappa * max(0.0, b.P_out * b.P_out - e2) / (2.0 * g))
        elif g < 0.0:
            bound = min(bound, kappa * max(0.0, e2 - b.P_in * b.P_in) / (-2.0 * g))
        if gh < 0.0:
            bound = min(bound, kappa * max(0.0, eh2 - b.r_cyl * b.r_cyl) / (-2.0 * gh))
        return bound

    def limit(self, c: Coordination, s_A_dot: float) -> tuple[float, tuple[float, ...]]:
        bound = self.bound(c)
        return min(s_A_dot, max(0.0, bound)), (float(bound < s_A_dot),)
