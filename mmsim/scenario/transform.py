"""A scenario moved by a rigid motion of the floor: turned about a vertical axis, or mirrored, or both.

    turned = transform_scenario(load_scenario("line"), PlanarMotion(math.radians(90)))
    mirrored = transform_scenario(load_scenario("line"), PlanarMotion(mirror=True))

Everything that has a place or a direction in the floor plane moves with the world: the gripper path
(`mmsim.paths.transformed.Transformed`), the base's start pose and its reference, the obstacles (centre and
yaw), the pushes' forces and the odometry bias (a world-frame offset and yaw), and a tool task
(`Scenario.tool`): its tool point's path, its orientation (R -> T R S,
`mmsim.paths.transformed.TransformedOrientation`) and its offset (o -> S o), T = [[Q, 0], [0, 1]] the
motion in space and S = diag(1, -1, 1) when mirrored, else I (the mirror image of a right-handed tool frame,
made right-handed again by flipping its y axis). The wrist centre's path of the moved task, a new
`ToolPath`, is then the moved wrist path, and it is both the scenario's `path` and the task's. Heights,
times, gains and noise levels stay; the noise's draws are the same numbers on the world's x and y axes,
which the motion does not turn (isotropic noise, so the same distribution).

The robot itself cannot be mirrored: the Puma560's shoulder offset d3 puts the wrist to the right of the
arm's plane, so the robot is chiral. A mirrored scenario therefore starts the arm with joint 1 turned so
that the wrist centre starts at the mirror image of where it started (relative to the base, and so in the
world): q1 -> 2 atan2(d3, rho) - q1, rho = rho(q2, q3) of `mmsim.model.kinematics`; joints 2-6 are kept.
Everything that depends only on the wrist's position relative to the base (the workspace, the
controllers' references, the coordination) is then mirrored exactly; only the arm's joint motions, and so
its dynamics, differ. With a tool task, joints 4-6 are not kept but chosen so that the tool frame starts at
the mirror image T R0 S of the original start's R0 (`mirrored_tool_arm_q`): the tool starts where the
moved task asks, as the original's did.
"""

from __future__ import annotations

import dataclasses
import math

from mmsim.errors import ScenarioError
from mmsim.model import kinematics as kin
from mmsim.model import wrist as wr
from mmsim.paths.tool import ToolPath
from mmsim.paths.transformed import PlanarMotion, Transformed, TransformedOrientation
from mmsim.scenario.types import OdometryNoise, Push, Scenario

__all__ = ["PlanarMotion", "mirrored_arm_q", "mirrored_tool_arm_q", "motion_name", "transform_scenario",
           "transformed_tool_path"]
_TWO_PI = 2.0 * math.pi


def mirrored_arm_q(geometry, arm_q) -> tuple[float, ...]:
    """Joint angles [rad] that put the wrist centre at the mirror image (about the base's x axis) of where
    arm_q puts it: q1 -> 2 atan2(d3, rho) - q1, wrapped to (-pi, pi]; the other joints unchanged."""
    q = tuple(float(v) for v in arm_q)
    rho = kin.planar_terms(geometry, q[1], q[2])[0]
    q1 = math.remainder(2.0 * math.atan2(geometry.d3, rho) - q[0], 2.0 * math.pi)
    return (q1, *q[1:])


def mirrored_tool_arm_q(geometry, theta_B: float, arm_q, motion: PlanarMotion) -> tuple[float, ...] | None:
    """Joint angles [rad] for the start of a mirrored tool task: j1..j3 from `mirrored_arm_q` (the wrist centre
    at its mirror image), j4..j6 so that the tool frame starts at T R0 S (the module docstring), R0 the tool
    frame of arm_q with the base's heading theta_B [rad], the base's heading then motion.yaw(theta_B). Of the
    two wrist solutions (`mmsim.model.wrist.wrist_angles`), each angle is taken at the turn nearest the
    original's that lies within its joint's limits, and the solution nearest the original j4..j6 is kept;
    None when neither fits the limits."""
    q = mirrored_arm_q(geometry, arm_q)
    R0 = wr.tool_rotation(theta_B, arm_q)
    R36 = wr.frame3(motion.yaw(theta_B), q).T @ (motion.space_matrix @ R0 @ motion.frame_flip)
    best = None
    for branch in wr.wrist_angles(R36):
        angles = []
        for j, a in zip((3, 4, 5), branch):
            ref, lo, hi = q[j], geometry.q_min[j], geometry.q_max[j]
            near = ref + math.remainder(a - ref, _TWO_PI)
            fits = [v for v in (near, near - _TWO_PI, near + _TWO_PI) if lo <= v <= hi]
            if not fits:
                break
            angles.append(min(fits, key=lambda v: abs(v - ref)))
        else:
            dist = sum((a - b) ** 2 for a, b in zip(angles, q[3:]))
            if best is None or dist < best[0]:
                best = (dist, tuple(angles))
    return None if best is None else (*q[:3], *best[1])


def transformed_tool_path(path: ToolPath, motion: PlanarMotion) -> ToolPath:
    """The wrist centre's path of a tool task moved by `motion`: the tool point's path moved, the orientation
    moved (R -> T R S) and the offset o -> S o (the module docstring), so the wrist path is the moved one."""
    flip = -1.0 if motion.mirror else 1.0
    ox, oy, oz = path.offset
    return ToolPath(Transformed(path.tool, motion), TransformedOrientation(path.orientation, motion),
                    (ox, flip * oy, oz))


def transform_scenario(scenario: Scenario, motion: PlanarMotion, robot=None) -> Scenario:
    """The scenario moved by `motion` (see the module docstring), named `<name>@<motion>`.

    robot: anything with `geometry` and `home_arm_q()` (a `mmsim.model.robot.Robot`), needed to mirror the
    arm's start (default: the shipped model's). A mirrored start that puts joint 1 beyond its limits raises
    ScenarioError naming `start.arm_deg[0]`; one whose tool frame needs j4..j6 beyond theirs (a tool task),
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
        arm_q = tuple(float(v) for v in (st.arm_q if st.arm_q is not None else robot.home_arm_q()))
        q = mirrored_arm_q(g, arm_q)
        where = scenario.source or f"scenario {scenario.name!r}"
        if not g.q_min[0] <= q[0] <= g.q_max[0]:
            raise ScenarioError(where, "start.arm_deg[0]",
                                f"the mirrored start needs j1 = {math.degrees(q[0]):.1f} deg, beyond its limits "
                                f"[{math.degrees(g.q_min[0]):.1f}, {math.degrees(g.q_max[0]):.1f}] deg")
        if scenario.tool is not None:
            q = mirrored_tool_arm_q(g, yaw, arm_q, motion)
            if q is None:
                limits = ", ".join(f"[{math.degrees(g.q_min[j]):.0f}, {math.degrees(g.q_max[j]):.0f}]"
                                   for j in (3, 4, 5))
                raise ScenarioError(where, "start.arm_deg",
                                    f"the mirrored start's tool frame needs j4..j6 beyond their limits {limits} deg "
                                    f"on both wrist solutions")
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
    path, tool = Transformed(scenario.path, motion), scenario.tool
    if tool is not None:
        tool_path = transformed_tool_path(tool.path, motion)
        path = tool_path if scenario.path is tool.path else path  # (a path built on the task's stays that)
        tool = dataclasses.replace(tool, path=tool_path)
    return dataclasses.replace(scenario, name=f"{scenario.name}@{motion_name(motion)}", path=path, tool=tool,
                               start=start, disturbances=tuple(disturbances), obstacles=obstacles)


def motion_name(motion: PlanarMotion) -> str:
    """`rot90`, `mirror`, `mirror+rot-90`, ...: the turn in whole degrees where it is whole."""
    deg = math.degrees(motion.angle_rad)
    turn = f"rot{deg:.0f}" if abs(deg - round(deg)) < 1e-9 else f"rot{deg:.3g}"
    parts = (["mirror"] if motion.mirror else []) + ([turn] if motion.angle_rad != 0.0 else [])
    return "+".join(parts) or "identity"
