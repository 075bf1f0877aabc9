"""Containers as what they are: a floor and walls, not the solid outer shape a sidecar declares.

A sidecar declares a container (a bin, a box) by its outer box; its slots lie on its floor,
`FLOOR` above the box's bottom (problems/README.md). The simulator builds the container from these
parts and the motion planner checks against them, so an object can be lowered into it.
"""

from __future__ import annotations

import numpy as np

from goalscene.domain.types import Geometry, ObjectRole, Pose, SceneObject, ShapeKind

FLOOR = 0.01  # [m] floor thickness: a container's slots lie this far above its outer box's bottom
WALL = 0.01  # [m] wall thickness
STAVES = 16  # boxes around an open cylinder's wall


def container_parts(obj: SceneObject) -> tuple[SceneObject, ...]:
    """The floor and four walls (boxes, in the world frame) of a box-shaped container `obj`, named
    `<name>/floor`, `<name>/wall-x`, `<name>/wall+x`, `<name>/wall-y`, `<name>/wall+y`; an open
    cylinder's floor (a cylinder) and its wall as `STAVES` boxes round it (`<name>/wall-0` ...), which
    is how the simulator and the collision checks see it; any other object is returned as it is."""
    kind = obj.geometry.kind
    if obj.role is ObjectRole.CONTAINER and kind is ShapeKind.OPEN_CYLINDER:
        return _cylinder_parts(obj)
    if obj.role is not ObjectRole.CONTAINER or kind not in (ShapeKind.BOX, ShapeKind.OPEN_BOX):
        return (obj,)
    sx, sy, sz = obj.geometry.size[:3]
    floor, wall = (obj.geometry.size[3],) * 2 if kind is ShapeKind.OPEN_BOX else (FLOOR, WALL)  # open_box: its own wall
    parts = {
        "floor": ((0.0, 0.0, (floor - sz) / 2), (sx, sy, floor)),
        "wall-x": (((wall - sx) / 2, 0.0, 0.0), (wall, sy, sz)),
        "wall+x": (((sx - wall) / 2, 0.0, 0.0), (wall, sy, sz)),
        "wall-y": ((0.0, (wall - sy) / 2, 0.0), (sx - 2 * wall, wall, sz)),
        "wall+y": ((0.0, (sy - wall) / 2, 0.0), (sx - 2 * wall, wall, sz)),
    }
    return tuple(
        SceneObject(
            f"{obj.name}/{part}",
            ObjectRole.CONTAINER,
            Geometry(ShapeKind.BOX, size),
            obj.T_world_object @ Pose.from_xyz_rpy(np.array(offset)),
        )
        for part, (offset, size) in parts.items()
    )


def _cylinder_parts(obj: SceneObject) -> tuple[SceneObject, ...]:
    """An open cylinder (radius r, height h, wall and floor t) as its floor and `STAVES` wall boxes,
    each as thick as the wall and as wide as the chord it spans at the outer radius (so that
    neighbours meet on the outside and overlap a little inside: no gap for a finger)."""
    r, h, t = obj.geometry.size[:3]
    T = obj.T_world_object
    parts = [
        SceneObject(
            f"{obj.name}/floor",
            ObjectRole.CONTAINER,
            Geometry(ShapeKind.CYLINDER, (r, t)),
            T @ Pose.from_xyz_rpy([0.0, 0.0, (t - h) / 2]),
        )
    ]
    width = 2.0 * r * np.tan(np.pi / STAVES)
    for k in range(STAVES):
        a = 2.0 * np.pi * k / STAVES
        centre = (r - t / 2) * np.array([np.cos(a), np.sin(a), 0.0])
        parts.append(
            SceneObject(
                f"{obj.name}/wall-{k}",
                ObjectRole.CONTAINER,
                Geometry(ShapeKind.BOX, (t, width, h)),
                T @ Pose.from_xyz_rpy(centre, [0.0, 0.0, a]),
            )
        )
    return tuple(parts)


def part_owner(name: str) -> str:
    """The object a part belongs to: `bin/floor` -> `bin`; any other name is its own owner."""
    return name.split("/", 1)[0]
