"""Disturbances of a scenario, applied by the runner: what the controller does not know about.

- `BaseHold`: a safety behaviour overrides the base's command with zero (the paper's motivating case).
- `Push`: an external force on a body (`MjData.xfrc_applied`).
- `OdometryNoise`: Gaussian noise and a bias on the measured base pose, from the run's seeded generator.
- `ActuatorWeakness`: a joint, or the base, delivers only a fraction of its command.
- `Obstacle`: a fixed box added to the scene; it stops the base by contact.

Each acts in its window [start, end) of simulated time [s].
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mmsim.robot import ARM_JOINTS, Robot
from mmsim.scenario import ActuatorWeakness, BaseHold, Disturbance, Obstacle, OdometryNoise, Push

# Obstacles touch the base (contype 1) and the arm (contype 2); see the model README.
OBSTACLE_CONTYPE, OBSTACLE_CONAFFINITY = 1, 3


def add_obstacles(spec: mujoco.MjSpec, obstacles: tuple[Obstacle, ...]) -> None:
    """Add each obstacle to the scene's worldbody as a fixed box."""
    for ob in obstacles:
        quat = np.zeros(4)
        mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 0.0, 1.0]), ob.yaw)
        spec.worldbody.add_geom(
            name=ob.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(ob.size),
            pos=list(ob.pos),
            quat=list(quat),
            contype=OBSTACLE_CONTYPE,
            conaffinity=OBSTACLE_CONAFFINITY,
            rgba=[0.75, 0.35, 0.2, 1.0],
        )


class DisturbanceSchedule:
    """Applies a scenario's disturbances. Body and actuator names are resolved once, here."""

    def __init__(
        self,
        disturbances: tuple[Disturbance, ...],
        robot: Robot,
        rng: np.random.Generator,
        obstacles: tuple[Obstacle, ...] = (),
    ):
        self.rng = rng
        self.robot_model = robot.model
        self.holds = [(d.start, d.end) for d in disturbances if isinstance(d, BaseHold)]
        self.noise = [d for d in disturbances if isinstance(d, OdometryNoise)]
        self.pushes = []
        for d in disturbances:
            if isinstance(d, Push):
                body = robot.model.body(d.body).id  # validated by the scenario loader
                self.pushes.append((d.start, d.end, body, np.array(d.force)))
        self.weak = []
        for d in disturbances:
            if isinstance(d, ActuatorWeakness):
                idx = [0, 1, 2] if d.joint == "base" else [3 + ARM_JOINTS.index(d.joint)]
                self.weak.append((d.start, d.end, idx, d.fraction))
        self._pushing = [False] * len(self.pushes)
        model = robot.model
        self.obstacles = []
        for ob in obstacles:
            if ob.start > 0.0 or ob.end < math.inf:
                gid = model.geom(ob.name).id
                self.obstacles.append((ob.start, ob.end, gid, model.geom_rgba[gid].copy()))
        self._present = [True] * len(self.obstacles)

    def active(self, t: float) -> list[str]:
        """Names of the disturbances active at time t (for the recording and the summary)."""
        out = ["base_hold" for a, b in self.holds if a <= t < b]
        out += ["odometry_noise" for d in self.noise if d.start <= t < d.end]
        out += ["push" for a, b, _, _ in self.pushes if a <= t < b]
        out += ["actuator_weakness" for a, b, _, _ in self.weak if a <= t < b]
        out += ["obstacle" for a, b, _, _ in self.obstacles if a <= t < b]
        return out

    def measure(self, t: float, base_pose: np.ndarray) -> None:
        """Corrupt the measured base pose (x, y, yaw) in place."""
        for d in self.noise:
            if d.start <= t < d.end:
                base_pose[0] += d.bias[0] + d.sigma_xy * self.rng.standard_normal()
                base_pose[1] += d.bias[1] + d.sigma_xy * self.rng.standard_normal()
                base_pose[2] += d.bias[2] + d.sigma_yaw * self.rng.standard_normal()

    def command(self, t: float, ctrl: np.ndarray, data: mujoco.MjData) -> None:
        """Override or weaken the actuator commands, and apply pushes, for the coming control period."""
        for a, b in self.holds:
            if a <= t < b:
                ctrl[0] = ctrl[1] = ctrl[2] = 0.0
        for a, b, idx, fraction in self.weak:
            if a <= t < b:
                for i in idx:
                    ctrl[i] *= fraction
        for k, (a, b, gid, rgba) in enumerate(self.obstacles):
            on = a <= t < b
            if on != self._present[k]:
                model = self.robot_model
                model.geom_contype[gid] = OBSTACLE_CONTYPE if on else 0
                model.geom_conaffinity[gid] = OBSTACLE_CONAFFINITY if on else 0
                model.geom_rgba[gid] = rgba if on else (0.0, 0.0, 0.0, 0.0)
                self._present[k] = on
        for k, (a, b, body, force) in enumerate(self.pushes):
            on = a <= t < b
            if on != self._pushing[k]:
                data.xfrc_applied[body, :3] += force if on else -force
                self._pushing[k] = on
