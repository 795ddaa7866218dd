"""Where the guarded controller's guarantee ends: a push beyond what the joints' torque limits resist, and
an obstacle that appears where the arm already is.

    python benchmarks/guarantee_limits.py

1. The wrist held folded in (the band [R_min, R_max] near the inner shell), a 0.5 s shove on link 6 toward
   the shoulder, of a force found by bisection: the largest force with no violation and the smallest with
   one, and the peak torque joint 3 needed against its limit.
2. On `line`, a 0.4 m box appears at 8 s around the wrist: the contact, not the controller, moves the arm.
README's "Limits of the guarantee" quotes both.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import mujoco
import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from mmsim.model.robot import Robot, load_scene
from mmsim.paths import Line
from mmsim.scenario.types import Gains, Obstacle, Push, Scenario
from mmsim.sim.runner import Runner

PUSH_AT_S, PUSH_FOR_S, DURATION_S = 8.0, 0.5, 12.0


def folded_scenario(force_n: float) -> Scenario:
    """A slow line at 0.95 m with the band at 0.25-0.30 m: the wrist about 0.46 m from the shoulder."""
    geom = Robot.from_model(load_scene()).geometry
    dz = 0.95 - geom.shoulder_height_m
    toward = np.array([-0.275, 0.0, -dz])  # from the wrist (ahead of the base) to the shoulder
    toward /= np.linalg.norm(toward)
    push = Push(PUSH_AT_S, PUSH_AT_S + PUSH_FOR_S, "link6", tuple(force_n * toward))
    return Scenario(name="folded_push", source="", path=Line((0.33, -0.15, 0.95), (3.33, -0.15, 0.95)),
                    duration=DURATION_S, gains=Gains(R_min=0.25, R_max=0.30, v_A0=0.05, v_B0=0.05),
                    disturbances=(push,))


def outcome(force_n: float) -> tuple[int, float, float]:
    """(violating steps, min margin [m], peak |torque| of j3 during the push [N m])."""
    runner = Runner(folded_scenario(force_n))
    torques = []

    class Probe:  # records j3's actuator force at every control tick around the push
        def begin(self, context):
            pass

        def frame(self, f):
            if PUSH_AT_S - 0.1 <= f.t <= PUSH_AT_S + PUSH_FOR_S + 0.2:
                torques.append(abs(float(runner.parts.data.actuator_force[runner.parts.robot.actuator_id[5]])))

        def end(self):
            pass

    runner.recorder = Probe()
    r = runner.run()
    return r.violations, r.min_margin, max(torques, default=math.nan)


def main() -> int:
    lo, hi = 100.0, 600.0
    assert outcome(lo)[0] == 0 and outcome(hi)[0] > 0, "bracket the threshold"
    while hi - lo > 5.0:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if outcome(mid)[0] == 0 else (lo, mid)
    limit = float(load_scene().actuator_forcerange[Robot.from_model(load_scene()).actuator_id[5], 1])
    for f in (lo, hi):
        v, margin, tau = outcome(f)
        print(f"{f:5.0f} N toward the shoulder on link6: {v:5d} violating steps, min margin {1000 * margin:6.1f} mm, "
              f"peak j3 torque {tau:5.1f} N m (limit {limit:.1f} N m)")
    r = Runner(appearing_obstacle()).run()
    print(f"a box appearing around the wrist at {PUSH_AT_S:.0f} s: {r.violations} violating steps, "
          f"min margin {1000 * r.min_margin:.1f} mm ({r.verdict.status}: {r.verdict.reason})")
    return 0


def appearing_obstacle() -> Scenario:
    """`line`, with a 0.4 m box appearing at PUSH_AT_S around the wrist (where a first run puts it then)."""
    sc = Scenario(name="appearing_box", source="", path=Line((0.55, -0.15, 0.95), (5.55, -0.15, 0.95)),
                  duration=DURATION_S)
    probe = Runner(sc)
    probe.run(duration=PUSH_AT_S)
    d, m = probe.parts.data, probe.parts.model
    wrist = d.xpos[m.body("link5").id]
    box = Obstacle("box", tuple(float(v) for v in wrist), (0.2, 0.2, 0.2), start=PUSH_AT_S, end=PUSH_AT_S + 2.0)
    return dataclasses.replace(sc, obstacles=(box,))


if __name__ == "__main__":
    sys.exit(main())
