"""bench.pose_seeds' comparison of seeds' poses: the spread up to a model's symmetries."""

import numpy as np
import trimesh

from bench.pose_seeds import pose_spread, stable, surface_moments, surface_points, symmetries
from goalscene.domain.rotations import axis_angle_rotations


def _pose(axis=(0.0, 0.0, 1.0), deg=0.0, shift=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = axis_angle_rotations(np.asarray(axis, float) / np.linalg.norm(axis), np.radians(deg))
    T[:3, 3] = np.asarray(shift) + [0.02, -0.01, 0.7]
    return T


BOX = trimesh.creation.box(extents=[0.1, 0.06, 0.04])
BOX.apply_translation([0.03, 0.0, 0.01])  # the model origin off the box's centre
CYLINDER = trimesh.creation.cylinder(0.03, 0.1, sections=64)
MUG = trimesh.util.concatenate(
    [CYLINDER, trimesh.creation.box(extents=[0.03, 0.01, 0.05]).apply_translation([0.04, 0, 0])]
)


def test_a_box_has_the_half_turns_a_cylinder_its_axis_a_mug_nothing():
    group, axis = symmetries(BOX, surface_points(BOX))
    assert len(group) == 4 and axis is None  # identity and the half turns about the three axes
    group, axis = symmetries(CYLINDER, surface_points(CYLINDER))
    assert axis is not None and abs(abs(axis[2]) - 1) < 1e-6 and len(group) >= 2  # and its half turn end over end
    group, axis = symmetries(MUG, surface_points(MUG))
    assert len(group) == 2 and axis is None  # the handle leaves one half turn: end over end in its own plane


def test_a_symmetric_turn_is_no_spread_and_a_small_real_one_is():
    box = BOX
    flipped = pose_spread([_pose(), _pose((0, 0, 1), 180.0)], box)  # about the model's z through its origin
    # the half turn about z through the origin moves the centre (6 cm): it is a turn and a shift, not a symmetry
    assert flipped["position_mm"] > 50
    T = _pose()
    flip = T.copy()
    c, _ = surface_moments(BOX)
    R = axis_angle_rotations(np.array([1.0, 0.0, 0.0]), np.radians(180.0))
    flip[:3, :3] = T[:3, :3] @ R
    flip[:3, 3] = T[:3, :3] @ c + T[:3, 3] - flip[:3, :3] @ c  # the same centre: the box onto itself
    s = pose_spread([T, flip], box)
    assert s["position_mm"] < 0.01 and s["rotation_deg"] < 1e-3 and s["adds_mm"] < 1.0 and stable(s)
    s = pose_spread([T, _pose((1, 1, 0), 1.0), _pose(shift=(0.0005, 0, 0))], box)
    assert 0.5 < s["position_mm"] < 2 and abs(s["rotation_deg"] - 1.0) < 1e-3 and stable(s)
    assert not stable(pose_spread([T, _pose(shift=(0.003, 0, 0))], box))


def test_a_turn_about_a_cylinders_axis_is_free_a_mugs_is_not():
    cyl = CYLINDER
    s = pose_spread([_pose(), _pose((0, 0, 1), 40.0), _pose((0, 0, 1), -75.0)], cyl)
    assert s["rotation_deg"] < 1e-3 and s["position_mm"] < 1e-6 and stable(s)
    mug = MUG
    s = pose_spread([_pose(), _pose((0, 0, 1), 3.0)], mug)
    assert abs(s["rotation_deg"] - 3.0) < 1e-3 and not stable(s)
    assert pose_spread([_pose()], mug) == {"position_mm": 0.0, "rotation_deg": 0.0, "adds_mm": 0.0}
