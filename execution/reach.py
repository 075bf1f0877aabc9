"""Reach: whether the Fetch's arm can get its gripper to each object and slot a goal scene needs.

Checked before a run starts, so that a goal scene beyond the arm fails at once with the object or
slot named, not after minutes of perception. A place is in reach when an IK solution (collisions
ignored: reach only) puts the gripper there pointing down, down and forwards at 45 degrees, or
forwards, each pointing away from the robot (the seed's grasps come from these directions); a place
farther than `MAX_REACH` from the shoulder is out without IK.
"""

from __future__ import annotations

import math

import numpy as np

from goalscene.domain.errors import MotionError
from goalscene.domain.scenefile import GoalScene
from goalscene.domain.types import ObjectRole, Pose, Scene
from goalscene.execution.kinematics import Kinematics

MAX_REACH = 1.15  # [m] horizontal distance from the shoulder's axis beyond which nothing is in reach
SHOULDER_XY = np.array([0.03, 0.0])  # [m] the shoulder pan axis in the base frame
GRIP_HEIGHT = 0.05  # [m] a slot is reached at this height above its origin
PITCHES = (math.pi / 2, math.pi / 4, 0.0)  # [rad] approach directions below the horizontal


def reachable(kin: Kinematics, point_base: np.ndarray, rng: np.random.Generator, restarts: int = 6) -> bool:
    """Whether the gripper reaches `point_base` (3,) [m] from one of the `PITCHES`, pointing away from the base."""
    p = np.asarray(point_base, dtype=float)
    if np.hypot(*(p[:2] - SHOULDER_XY)) > MAX_REACH:
        return False
    yaw = math.atan2(p[1], p[0])
    for pitch in PITCHES:
        # gripper x (approach) tilted down by `pitch` towards `yaw`; y horizontal
        x = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])
        y = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        try:
            kin.solve_ik(Pose.from_rt(np.stack([x, y, np.cross(x, y)], axis=1), p), rng, restarts=restarts)
            return True
        except MotionError:
            continue
    return False


def required_places(goal_scene: GoalScene) -> dict[str, np.ndarray]:
    """What the goal scene needs the gripper to reach, by name: every movable at its initial pose
    (its centre) and every slot the goal names or may fill (`pose` goals, the slots of a container
    the goal fills), at `GRIP_HEIGHT` above the slot (world frame [m])."""
    out: dict[str, np.ndarray] = {}
    for o in goal_scene.initial.objects:
        if o.role is ObjectRole.MOVABLE:
            out[o.name] = o.T_world_object.translation.copy()
    slots_of: dict[str, list[str]] = {}
    for f in goal_scene.init:
        if f.predicate == "pose-in":
            slots_of.setdefault(f.args[1], []).append(f.args[0])
    for g in goal_scene.goal:
        if g.predicate == "pose":
            out[g.args[1]] = goal_scene.poses[g.args[1]].translation + [0.0, 0.0, GRIP_HEIGHT]
        elif g.predicate == "in":
            for q in slots_of.get(g.args[1], []):
                out[q] = goal_scene.poses[q].translation + [0.0, 0.0, GRIP_HEIGHT]
    return out


def check_body_clear(goal_scene: GoalScene, T_world_base: Pose, configurations: tuple[np.ndarray, ...]) -> None:
    """MotionError naming every table or container that the robot, standing at `T_world_base`,
    reaches into at one of its arm `configurations` (8,) (where it starts, where it observes from):
    a static part that reaches into the robot's body leaves no motion of the arm free of it."""
    from goalscene.execution.collision import CollisionChecker
    from goalscene.execution.containers import container_parts

    static = [p for o in goal_scene.initial.objects if o.role is not ObjectRole.MOVABLE for p in container_parts(o)]
    checker = CollisionChecker(scene=Scene(tuple(static)), T_world_base=T_world_base)
    hits: dict[str, str] = {}
    for q in configurations:
        for link, part in checker.colliding_pairs(q):
            if part in checker.object_names:  # a scene part, not the robot's own link
                hits.setdefault(part.split("/")[0], link)
    if hits:
        where = ", ".join(f"{name} (its {link})" for name, link in hits.items())
        raise MotionError(
            f"{goal_scene.name}: the robot stands inside {where}: move the part away from the robot's base "
            f"(a support-plane scene's movables are set 0.70 m before it)"
        )


def check_reach(goal_scene: GoalScene, T_world_base: Pose, seed: int = 0) -> None:
    """MotionError naming every required object and slot out of the arm's reach (see `required_places`);
    a container the goal fills needs only as many reachable slots as objects go into it."""
    kin = Kinematics()
    rng = np.random.default_rng(seed)
    T_base_world = T_world_base.inverse()
    places = required_places(goal_scene)
    out = [n for n, p in places.items() if not reachable(kin, T_base_world.apply(p[None])[0], rng)]
    spare = _spare_container_slots(goal_scene, set(out))
    out = [n for n in out if n not in spare]
    if out:
        where = ", ".join(f"{n} at x = {places[n][0]:.2f} m, y = {places[n][1]:.2f} m" for n in out)
        raise MotionError(f"{goal_scene.name}: out of the arm's reach: {where}")


def _spare_container_slots(goal_scene: GoalScene, unreachable: set[str]) -> set[str]:
    """Unreachable container slots that the goal does not need (enough other slots are reachable)."""
    spare: set[str] = set()
    for c in {f.args[1] for f in goal_scene.goal if f.predicate == "in"}:
        slots = [f.args[0] for f in goal_scene.init if f.predicate == "pose-in" and f.args[1] == c]
        need = sum(1 for f in goal_scene.goal if f.predicate == "in" and f.args[1] == c)
        ok = [q for q in slots if q not in unreachable]
        if len(ok) >= need:
            spare |= {q for q in slots if q in unreachable}
    return spare
