"""Disturbances of a scenario, applied by the runner: what the controller does not know about.

- `BaseHold`: a safety behaviour overrides the base's command with zero (the paper's motivating case).
- `Push`: an external force on a body (`MjData.xfrc_applied`).
- `OdometryNoise`: Gaussian noise and a bias on the measured base pose, from the run's seeded generator.
- `ActuatorWeakness`: a joint, or the base, delivers only a fraction of its command.
- `Obstacle`: a fixed box added to the scene; it stops the base by contact. A timed one collides and
  shows only in its window.

Each acts in its window [start, end) of simulated time [s].
"""

from __future__ import annotations

import mujoco
import numpy as np

from mmsim.model.robot import Robot
from mmsim.model.spec import ARM_JOINTS
from mmsim.scenario.types import WINDOW_KINDS, ActuatorWeakness, BaseHold, Obstacle, OdometryNoise, Push, Scenario

# Obstacles touch the base (contype 1) and the arm (contype 2); see the model README.
OBSTACLE_CONTYPE, OBSTACLE_CONAFFINITY = 1, 3
OBSTACLE_RGBA = (0.75, 0.35, 0.2, 1.0)


def add_obstacles(spec: mujoco.MjSpec, obstacles: tuple[Obstacle, ...]) -> None:
    """Add each obstacle to the scene's worldbody as a fixed box."""
    for ob in obstacles:
        spec.worldbody.add_geom(name=ob.name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(ob.size),
                                pos=list(ob.pos), quat=list(ob.quat_wxyz), contype=OBSTACLE_CONTYPE,
                                conaffinity=OBSTACLE_CONAFFINITY, rgba=list(OBSTACLE_RGBA))


class DisturbanceSchedule:
    """Applies a scenario's disturbances. Body, actuator and geom names are resolved once, here."""

    def __init__(self, scenario: Scenario, robot: Robot):
        model = self.model = robot.model
        disturbances = scenario.disturbances
        self.holds = [(d.start, d.end) for d in disturbances if isinstance(d, BaseHold)]
        self.noise = [d for d in disturbances if isinstance(d, OdometryNoise)]
        self.pushes = [(d.start, d.end, model.body(d.body).id, np.array(d.force))
                       for d in disturbances if isinstance(d, Push)]
        self.weak = [(d.start, d.end, [0, 1, 2] if d.joint == "base" else [3 + ARM_JOINTS.index(d.joint)], d.fraction)
                     for d in disturbances if isinstance(d, ActuatorWeakness)]
        self.obstacles = [(ob.start, ob.end, model.geom(ob.name).id) for ob in scenario.obstacles if ob.timed]
        self.obstacle_geoms = {model.geom(ob.name).id: ob.name for ob in scenario.obstacles}
        # (start, end, index into WINDOW_KINDS, holds the robot) of every window, for flags and stalls.
        self.windows = [(w.start, w.end, WINDOW_KINDS.index(w.kind), w.holds_robot) for w in scenario.windows()]
        self.hold_windows = [(a, b) for a, b, _, holds in self.windows if holds]
        self.rng = np.random.default_rng(scenario.seed)
        # What the runner must hand over each tick: commands (holds, weakness, timed obstacles, pushes) and the
        # measured base pose (noise). A scenario without them costs nothing each tick.
        self.acts_on_commands = bool(self.holds or self.weak or self.obstacles or self.pushes)
        self.acts_on_measurements = bool(self.noise)
        self._pushing = [False] * len(self.pushes)
        self._present = [True] * len(self.obstacles)

    def reset(self, rng: np.random.Generator, data: mujoco.MjData) -> None:
        """Back to the start of a run: no push applied, every obstacle present (as compiled), a new rng."""
        self.rng = rng
        for k, (_, _, body, force) in enumerate(self.pushes):
            if self._pushing[k]:
                data.xfrc_applied[body, :3] -= force
        self._pushing = [False] * len(self.pushes)
        for k in range(len(self.obstacles)):
            self._show(k, True)

    def active(self, t: float) -> tuple[bool, ...]:
        """Per name of WINDOW_KINDS: is a window of that kind active at time t [s]?"""
        flags = [False] * len(WINDOW_KINDS)
        for a, b, kind, _ in self.windows:
            if a <= t < b:
                flags[kind] = True
        return tuple(flags)

    def holding(self, t: float) -> bool:
        """A disturbance that holds the robot back (hold, push, weakness, a timed obstacle) is active at t."""
        for a, b in self.hold_windows:
            if a <= t < b:
                return True
        return False

    def measure(self, t: float, base_pose: np.ndarray) -> None:
        """Corrupt the measured base pose (x, y, yaw) in place."""
        for d in self.noise:
            if d.start <= t < d.end:
                base_pose[0] += d.bias[0] + d.sigma_xy * self.rng.standard_normal()
                base_pose[1] += d.bias[1] + d.sigma_xy * self.rng.standard_normal()
                base_pose[2] += d.bias[2] + d.sigma_yaw * self.rng.standard_normal()

    def command(self, t: float, ctrl: list[float], data: mujoco.MjData) -> None:
        """Override or weaken the nine actuator commands (in place), and apply pushes, for the coming period."""
        for a, b in self.holds:
            if a <= t < b:
                ctrl[0] = ctrl[1] = ctrl[2] = 0.0
        for a, b, idx, fraction in self.weak:
            if a <= t < b:
                for i in idx:
                    ctrl[i] *= fraction
        for k, (a, b, _) in enumerate(self.obstacles):
            on = a <= t < b
            if on != self._present[k]:
                self._show(k, on)
        for k, (a, b, body, force) in enumerate(self.pushes):
            on = a <= t < b
            if on != self._pushing[k]:
                data.xfrc_applied[body, :3] += force if on else -force
                self._pushing[k] = on

    def blocking_contacts(self, data: mujoco.MjData, base_body: int) -> tuple[tuple[str, str], ...]:
        """(`base` or `arm`, obstacle name) for each obstacle the robot touches in data's contacts."""
        m, found = self.model, []
        for k in range(data.ncon):
            g1, g2 = int(data.contact.geom1[k]), int(data.contact.geom2[k])
            for ob, other in ((g1, g2), (g2, g1)):
                if ob in self.obstacle_geoms:
                    touch = ("base" if m.geom_bodyid[other] == base_body else "arm", self.obstacle_geoms[ob])
                    if touch not in found:
                        found.append(touch)
        return tuple(found)

    def _show(self, k: int, on: bool) -> None:
        gid = self.obstacles[k][2]
        m = self.model
        m.geom_contype[gid] = OBSTACLE_CONTYPE if on else 0
        m.geom_conaffinity[gid] = OBSTACLE_CONAFFINITY if on else 0
        m.geom_rgba[gid] = OBSTACLE_RGBA if on else (0.0, 0.0, 0.0, 0.0)
        self._present[k] = on
