"""A scenario moved by a rigid motion of the floor: turned about a vertical axis, or mirrored, or both.

    turned = transform_scenario(load_scenario("line"), PlanarMotion(math.radians(90)))
    mirrored = transform_scenario(load_scenario("line"), PlanarMotion(mirror=True))

Everything that has a place or a direction in the floor plane moves with the world: the gripper path
(`mmsim.paths.transformed.Transformed`), the base's start pose and its reference, the obstacles (centre and
yaw), the pushes' forces and the odometry bias (a world-frame offset and yaw). Heights, times, gains and
noise levels stay; the noise's draws are the same numbers on the world's x and y axes, which the motion
does not turn (isotropic noise, so the same distribution).

The robot itself cannot be mirrored: the Puma560's shoulder offset d3 puts the wrist to the right of the
arm's plane, so the robot is chiral. A mirrored scenario therefore starts the arm with joint 1 turned so
that the wrist centre starts at the mirror image of where it started (relative to the base, and so in the
world): q1 -> 2 atan2(d3, rho) - q1, rho = rho(q2, q3) of `mmsim.model.kinematics`; joints 2-6 are kept.
Everything that depends only on the wrist's position relative to the base (the workspace, the
controllers' references, the coordination) is then mirrored exactly; only the arm's joint motions, and so
its dynamics, differ.
"""

from __future__ import annotations

import dataclasses
import math

from mmsim.errors import ScenarioError
from mmsim.model import kinematics as kin
from mmsim.paths.transformed import PlanarMotion, Transformed
from mmsim.scenario.types import OdometryNoise, Push, Scenario

__all__ = ["PlanarMotion", "mirrored_arm_q", "motion_name", "transform_scenario"]


def mirrored_arm_q(geometry, arm_q) -> tuple[float, ...]:
    """Joint angles [rad] that put the wrist centre at the mirror image (about the base's x axis) of where
    arm_q puts it: q1 -> 2 atan2(d3, rho) - q1, wrapped to (-pi, pi]; the other joints unchanged."""
    q = tuple(float(v) for v in arm_q)
    rho = kin.planar_terms(geometry, q[1], q[2])[0]
    q1 = math.remainder(2.0 * math.atan2(geometry.d3, rho) - q[0], 2.0 * math.pi)
    return (q1, *q[1:])


def transform_scenario(scenario: Scenario, motion: PlanarMotion, robot=None) -> Scenario:
    """The scenario moved by `motion` (see the module docstring), named `<name>@<motion>`.

    robot: anything with `geometry` and `home_arm_q()` (a `mmsim.model.robot.Robot`), needed to mirror the
    arm's start (default: the shipped model's). A mirrored start that puts joint 1 beyond its limits raises
    ScenarioError naming `start.arm_deg`.
    """
    st = scenario.start
    x, y, yaw = st.base_pose
    start = dataclasses.replace(
        st, base_pose=(*motion.point(x, y), motion.yaw(yaw)),
        base_reference=None if st.base_reference is None else motion.point(*st.base_reference))
    if motion.mirror:
        if robot is None:
            from mmsim.model.robot import shipped_robot

            robot = shipped_robot()
        g = robot.geometry
        q = mirrored_arm_q(g, st.arm_q if st.arm_q is not None else robot.home_arm_q())
        if not g.q_min[0] <= q[0] <= g.q_max[0]:
            raise ScenarioError(scenario.source or f"scenario {scenario.name!r}", "start.arm_deg[0]",
                                f"the mirrored start needs j1 = {math.degrees(q[0]):.1f} deg, beyond its limits "
                                f"[{math.degrees(g.q_min[0]):.1f}, {math.degrees(g.q_max[0]):.1f}] deg")
        start = dataclasses.replace(start, arm_q=q)
    disturbances = []
    for d in scenario.disturbances:
        if isinstance(d, Push):
            d = dataclasses.replace(d, force=(*motion.vector(d.force[0], d.force[1]), d.force[2]))
        elif isinstance(d, OdometryNoise):
            bx, by, byaw = d.bias
            d = dataclasses.replace(d, bias=(*motion.vector(bx, by), -byaw if motion.mirror else byaw))
        disturbances.append(d)
    # A box's mirror image is the box whose axes are the mirrored axes: yaw -> motion.yaw(yaw) either way.
    obstacles = tuple(dataclasses.replace(ob, pos=(*motion.point(ob.pos[0], ob.pos[1]), ob.pos[2]),
                                          yaw=motion.yaw(ob.yaw))
                      for ob in scenario.obstacles)
    return dataclasses.replace(scenario, name=f"{scenario.name}@{motion_name(motion)}",
                               path=Transformed(scenario.path, motion), start=start,
                               disturbances=tuple(disturbances), obstacles=obstacles)


def motion_name(motion: PlanarMotion) -> str:
    """`rot90`, `mirror`, `mirror+rot-90`, ...: the turn in whole degrees where it is whole."""
    deg = math.degrees(motion.angle_rad)
    turn = f"rot{deg:.0f}" if abs(deg - round(deg)) < 1e-9 else f"rot{deg:.3g}"
    parts = (["mirror"] if motion.mirror else []) + ([turn] if motion.angle_rad != 0.0 else [])
    return "+".join(parts) or "identity"
