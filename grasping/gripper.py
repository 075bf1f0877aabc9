"""The Fetch's parallel gripper as the grasp generator sees it: its opening and its collision boxes.

The boxes are the robot description's own (`execution/robot/fetch.urdf`: the palm of `gripper_link`
and the two finger pads), placed in the `gripper_link` tool-centre frame for a given opening, so the
object-level checks here and the whole-robot checks of feasibility use the same shapes. Frame:
x is the approach (palm towards fingertips), y the closing axis (the pads' inner faces at
y = +-opening / 2), z = x cross y. Units [m].
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from goalscene.execution.fetch import FINGERS, GRIPPER_FRAME, load_fetch

GRIPPER_LINKS = ("gripper_link", "r_gripper_finger_link", "l_gripper_finger_link")
FINGER_LINKS = ("r_gripper_finger_link", "l_gripper_finger_link")
# [m] the gap either side of an object that the fingers leave when they are pre-shaped for its
# grasp (the plan-and-execute loop's approach, and `goalscene grasps`' feasibility with it): room
# for the belief's error, not the gripper's full 0.10 m opening
PRESHAPE_CLEARANCE = 0.01


@dataclass(frozen=True)
class GripperSpec:
    """What a grasp must fit. `max_opening` [m]: the fingers' full travel (0.10 m on the Fetch);
    `clearance` [m]: the gap left on each side of the object while the open gripper moves in, so
    a pair of width w needs an opening of w + 2 * clearance <= max_opening; `min_width` [m]: pairs
    narrower than this (mesh noise, thin edges) are not grasps; `friction` (mu): the contact
    normals must lie within atan(mu) of the closing axis."""

    max_opening: float = 0.10
    clearance: float = 0.005
    min_width: float = 0.005
    friction: float = 0.5

    @property
    def max_width(self) -> float:
        """The widest object pair [m] that still fits with the clearance on both sides."""
        return self.max_opening - 2 * self.clearance

    def opening(self, width: np.ndarray | float) -> np.ndarray:
        """The opening [m] the gripper approaches with for pairs of `width` [m]."""
        return np.minimum(np.asarray(width, dtype=float) + 2 * self.clearance, self.max_opening)


@dataclass(frozen=True, eq=False)
class GripperBox:
    """One box of the gripper: `half` (3,) half extents [m] at `T_gripper_box` (4, 4)."""

    link: str
    half: np.ndarray
    T_gripper_box: np.ndarray


def gripper_boxes(opening: float) -> tuple[GripperBox, ...]:
    """The palm and the two finger pads of the robot description, in the gripper_link frame, with
    the fingers at `opening` [m] (each finger joint at half of it)."""
    return _boxes(round(float(opening), 6))


@functools.lru_cache(maxsize=256)
def _boxes(opening: float) -> tuple[GripperBox, ...]:
    import pinocchio as pin

    fetch = load_fetch()
    model, gm = fetch.model, fetch.collision_model
    data = model.createData()
    q = fetch.configuration(gripper_opening=opening)
    pin.forwardKinematics(model, data, q)
    T_base_gripper = pin.updateFramePlacement(model, data, fetch.frame_id(GRIPPER_FRAME)).homogeneous
    T_gripper_base = np.linalg.inv(T_base_gripper)
    out = []
    for go in gm.geometryObjects:
        link = model.frames[go.parentFrame].name
        if link not in GRIPPER_LINKS:
            continue
        if type(go.geometry).__name__ != "Box":
            raise NotImplementedError(f"gripper shape of {link} is not a box")
        T = T_gripper_base @ data.oMi[go.parentJoint].homogeneous @ go.placement.homogeneous
        half = np.array(go.geometry.halfSide, dtype=float)
        half.setflags(write=False)
        T.setflags(write=False)
        out.append(GripperBox(link, half, T))
    assert {b.link for b in out} == set(GRIPPER_LINKS), f"the robot description lacks a gripper box ({FINGERS})"
    return tuple(out)


def swept_boxes(opening: float, standoff: float) -> tuple[GripperBox, ...]:
    """The volume each gripper box sweeps while the gripper moves along its own x from `standoff`
    [m] back to the grasp: the same box, longer by `standoff` and reaching back as far (exact, the
    motion being a translation along the box's x axis, which is the gripper's)."""
    out = []
    for b in gripper_boxes(opening):
        x = b.T_gripper_box[:3, 0]
        if abs(abs(x[0]) - 1.0) > 1e-9:
            raise NotImplementedError("gripper boxes are expected to be aligned with the approach axis")
        T = np.array(b.T_gripper_box)
        T[:3, 3] -= np.array([standoff / 2, 0.0, 0.0])
        half = b.half + np.array([standoff / 2, 0.0, 0.0])
        out.append(GripperBox(b.link, half, T))
    return tuple(out)
