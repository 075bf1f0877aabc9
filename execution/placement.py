"""Where a refined action puts an object, and the geometry of the belief the refiner asks about.

`place_pose`: the object's resting pose for `place` / `put-in` (the slot's) or `stack` (centred on
the perceived target's top face); `release_poses`: its variants under the shape's symmetry, raised
by `DROP` (where the gripper lets go); `lift_height`: how far to lift out of (or lower into) a
container; `support_of`: what an object rests on (it may be touched while lifted off);
`gripper_free`: the open gripper swept along its approach against the other objects (FCL, no IK),
the cheap test of a placement before any IK. Every pose is in the world frame, lengths in [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from goalscene.domain.scenefile import GoalScene, bottom_offset
from goalscene.domain.shapes import geometry_mesh
from goalscene.domain.types import Action, Geometry, ObjectRole, Pose, Scene, SceneObject, ShapeKind
from goalscene.execution.backend import GRIPPER_OPEN
from goalscene.execution.containers import container_parts

LIFT = 0.10  # [m] lift after a grasp, retreat after a release
CLEARANCE = 0.03  # [m] how far a held object clears a container's walls when lifted out or lowered in
DROP = 0.004  # [m] a placed object is released this far above its resting pose
# [m] an object whose top is this near another's bottom may carry it (perceived stacks interpenetrate)
SUPPORT_GAP = 0.04


@dataclass(frozen=True, eq=False)
class Held:
    """An object in the gripper: its name, shape and `T_gripper_object`; `R_world_picked` (3, 3),
    its orientation where it was picked (the face it rested on), if known; `opening` [m], the
    fingers' opening while they carry it and when they let go of it (a little wider than its
    grasp, `execution.refine.RELEASE_CLEARANCE` either side)."""

    name: str
    geometry: Geometry
    T_gripper_object: Pose
    R_world_picked: np.ndarray | None = None
    opening: float = GRIPPER_OPEN


def rot_z(a: float) -> np.ndarray:
    """The rotation (3, 3) by `a` [rad] about z."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def vertical_extent(geometry: Geometry, R_world_object: np.ndarray) -> tuple[float, float]:
    """How far [m] the lowest point of `geometry` lies below its model origin and the highest above
    it, along the world's vertical, at orientation `R_world_object` (3, 3): whatever face it rests on
    (exact for primitives, centred on their origin; a mesh's vertices otherwise)."""
    up = np.asarray(R_world_object, dtype=float)[2]  # the world's z in the model frame
    kind = geometry.kind
    if kind in (ShapeKind.BOX, ShapeKind.OPEN_BOX):
        half = float(np.abs(up) @ np.asarray(geometry.size[:3], dtype=float)) / 2  # an open box's wall last
        return half, half
    if kind in (ShapeKind.CYLINDER, ShapeKind.OPEN_CYLINDER):
        r, h = geometry.size[:2]
        half = abs(up[2]) * h / 2 + r * math.sqrt(max(0.0, 1.0 - up[2] ** 2))
        return half, half
    if kind is ShapeKind.SPHERE:
        return geometry.size[0], geometry.size[0]
    z = geometry_mesh(geometry).vertices @ up
    return float(-z.min()), float(z.max())


def top_of(obj: SceneObject) -> float:
    """The height [m] of `obj`'s highest point (world frame)."""
    return float(obj.T_world_object.translation[2] + vertical_extent(obj.geometry, obj.T_world_object.rotation)[1])


def bottom_of(obj: SceneObject) -> float:
    """The height [m] of `obj`'s lowest point (world frame)."""
    return float(obj.T_world_object.translation[2] - vertical_extent(obj.geometry, obj.T_world_object.rotation)[0])


def up_axis(R_world_object: np.ndarray) -> int:
    """The model axis (0, 1, 2: x, y, z) nearest the world's vertical: the face an object rests on."""
    return int(np.argmax(np.abs(np.asarray(R_world_object, dtype=float)[2])))


def level_yaw(R_world_object: np.ndarray) -> float:
    """An object's heading [rad] about the vertical, whichever face it rests on (`up_axis`): the yaw
    of its x axis, or of its y axis when x is the one nearest the vertical (so a slight tilt never
    swaps x and y)."""
    R = np.asarray(R_world_object, dtype=float)
    axis = R[:, 1 if up_axis(R) == 0 else 0]
    return math.atan2(axis[1], axis[0])


def yaw_variants(geometry: Geometry) -> tuple[float, ...]:
    """Yaws [rad] about the slot's z under which an object still fills its slot the same way."""
    if geometry.kind in (ShapeKind.CYLINDER, ShapeKind.SPHERE):
        return (0.0, math.pi / 2, -math.pi / 2, math.pi)
    if geometry.kind is ShapeKind.BOX:
        sx, sy, sz = geometry.size
        if abs(sx - sy) < 1e-6 and abs(sy - sz) < 1e-6:  # a cube: any face down, any quarter turn
            return (0.0, math.pi / 2, -math.pi / 2, math.pi)
        return (0.0, math.pi)
    return (0.0,)


def resting_face(geometry: Geometry, R_world_object: np.ndarray) -> str:
    """Which face of a box, cylinder or sphere points up at orientation `R_world_object`, up to the
    shape's symmetry ("x", "y", "z" for a box's axis, "end" or "side" for a cylinder, "" for a cube
    or a sphere, which any orientation gives): what `place_pose` keeps from pick to place."""
    up = np.asarray(R_world_object)[2]  # the world's z in the model frame
    if geometry.kind is ShapeKind.CYLINDER:
        return "end" if abs(up[2]) > math.sqrt(0.5) else "side"
    if geometry.kind is ShapeKind.BOX and len(set(np.round(geometry.size, 6))) > 1:
        return "xyz"[up_axis(R_world_object)]
    return ""


def check_orientations(goal_scene: GoalScene) -> None:
    """MotionError for a goal `(pose o q)` whose slot stands box or cylinder `o` on another face than
    it rests on: `place_pose` turns such an object about the vertical only, so no plan could reach it."""
    from goalscene.domain.errors import MotionError

    for g in goal_scene.goal:
        if g.predicate != "pose" or g.args[0] not in goal_scene.initial.names:
            continue
        obj, q = goal_scene.initial.get(g.args[0]), g.args[1]
        if obj.geometry.kind not in (ShapeKind.BOX, ShapeKind.CYLINDER):
            continue
        now = resting_face(obj.geometry, obj.T_world_object.rotation)
        wanted = resting_face(obj.geometry, goal_scene.T_world_at(obj.name, q).rotation)
        if now != wanted:
            raise MotionError(
                f"{goal_scene.name}: goal (pose {obj.name} {q}) needs {obj.name} turned onto another face "
                f"(its {wanted} up, not its {now}); the robot turns a {obj.geometry.kind.value} only about the vertical"
            )


def place_pose(goal_scene: GoalScene, action: Action, belief: Scene, held: Held) -> Pose:
    """Where `action` puts `held` at rest (world frame): in the slot for place / put-in, centred on
    the perceived target's top face for stack. A box, cylinder or sphere keeps the face it rested
    on where it was picked and only turns about the vertical to the slot's yaw (its shape cannot tell the
    estimator which face is which, so the belief may have it on any; the grasp, in its model
    frame, then stays the same motion of the gripper); a mesh takes the slot's orientation, and on
    a stack keeps its face too. The target's top and headings hold whatever face it rests on."""
    if action.name in ("place", "put-in"):
        # where the slot puts the object (`GoalScene.T_world_at`: for a tilted slot its model-z
        # bottom, not its lowest point, is on the slot), on the support height that implies
        slot = goal_scene.poses[action.args[3]]
        at = slot @ Pose.from_xyz_rpy([0.0, 0.0, bottom_offset(held.geometry)])
        base, R_slot = at.translation - [0.0, 0.0, vertical_extent(held.geometry, at.rotation)[0]], slot.rotation
    else:
        target = belief.get(action.args[2])
        T_t = target.T_world_object
        base = np.array([*T_t.translation[:2], top_of(target)])
        R_slot = rot_z(level_yaw(T_t.rotation))
    primitive = held.geometry.kind in (ShapeKind.BOX, ShapeKind.CYLINDER, ShapeKind.SPHERE)
    if (not primitive and action.name != "stack") or held.R_world_picked is None:
        return Pose.from_rt(R_slot, base + [0.0, 0.0, vertical_extent(held.geometry, R_slot)[0]])
    R_cur = held.R_world_picked
    R = rot_z(level_yaw(R_slot) - level_yaw(R_cur)) @ R_cur  # the slot's heading, as the object's, whatever face is up
    return Pose.from_rt(R, base + [0.0, 0.0, vertical_extent(held.geometry, R)[0]])


def release_poses(rest: Pose, geometry: Geometry) -> list[Pose]:
    """The object poses T_world_object where the gripper lets go of an object that comes to `rest`:
    each of its `yaw_variants` about the vertical, `DROP` above."""
    return [
        Pose.from_rt(rot_z(yaw) @ rest.rotation, rest.translation + [0.0, 0.0, DROP]) for yaw in yaw_variants(geometry)
    ]


def translate(T: Pose, offset) -> Pose:
    """`T` moved by `offset` (3,) [m] in the world frame."""
    return Pose.from_rt(T.rotation, T.translation + np.asarray(offset, dtype=float))


def inside_footprint(obj: SceneObject, point_world: np.ndarray) -> bool:
    """Whether `point_world`'s (x, y) lies within `obj`'s footprint: its world-axis bounding box in
    x and y (whichever face it rests on)."""
    v = obj.T_world_object.apply(geometry_mesh(obj.geometry).vertices)
    p = np.asarray(point_world)
    return bool(np.all(p[:2] >= v[:, :2].min(axis=0)) and np.all(p[:2] <= v[:, :2].max(axis=0)))


def lift_height(name: str, belief: Scene, T_world_object: Pose) -> float:
    """How far [m] to lift the object `name` at `T_world_object` straight up: LIFT, or out of its container."""
    lift = LIFT
    bottom = bottom_of(SceneObject(name, ObjectRole.MOVABLE, belief.get(name).geometry, T_world_object))
    for o in belief.objects:
        if o.role is ObjectRole.CONTAINER and inside_footprint(o, T_world_object.translation):
            lift = max(lift, top_of(o) - bottom + CLEARANCE)
    return lift


def support_of(name: str, belief: Scene) -> tuple[str, ...]:
    """The objects directly under `name`'s footprint centre (what it may touch while lifted off)."""
    obj = belief.get(name)
    p = obj.T_world_object.translation
    bottom = bottom_of(obj)
    out = []
    for o in belief.objects:
        if o.name == name:
            continue
        top = top_of(o)
        if (inside_footprint(o, p) and abs(top - bottom) < SUPPORT_GAP) or (
            o.role is ObjectRole.CONTAINER and inside_footprint(o, p)
        ):
            out.append(o.name)
    return tuple(out)


def with_pose(belief: Scene, held: Held, T_world_object: Pose) -> Scene:
    """`belief` with `held` as a scene object at `T_world_object` (replacing any entry of it)."""
    others = tuple(o for o in belief.objects if o.name != held.name)
    return Scene((*others, SceneObject(held.name, ObjectRole.MOVABLE, held.geometry, T_world_object)))


def fcl_objects(scene: Scene) -> list:
    """fcl collision objects of `scene` (containers as floor and walls), world frame."""
    import fcl

    from goalscene.execution.collision import fcl_geometry

    out = []
    for o in scene.objects:
        for part in container_parts(o):
            T = part.T_world_object.matrix
            out.append(fcl.CollisionObject(fcl_geometry(part.geometry)[0], fcl.Transform(T[:3, :3], T[:3, 3])))
    return out


def gripper_free(T_world_gripper: Pose, obstacles: list, standoff: float, opening: float = GRIPPER_OPEN) -> bool:
    """Whether the gripper (palm and pads, `grasping.gripper`) open to `opening` [m] (default fully)
    at `T_world_gripper`, swept back along its approach by `standoff` [m], is clear of `obstacles`
    (`fcl_objects`)."""
    import fcl

    from goalscene.grasping.gripper import swept_boxes

    request, result = fcl.CollisionRequest(), fcl.CollisionResult()
    for b in swept_boxes(opening, standoff):
        T = T_world_gripper.matrix @ b.T_gripper_box
        box = fcl.CollisionObject(fcl.Box(*(2 * b.half)), fcl.Transform(T[:3, :3], T[:3, 3]))
        for o in obstacles:
            if fcl.collide(box, o, request, result):
                return False
    return True
