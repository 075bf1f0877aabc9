"""Where a placement puts an object on another that rests on any face, and the vertical extent
behind it (checked against the shapes' meshes); a table or container in the robot's body."""

from __future__ import annotations

import math

import numpy as np
import pytest

from goalscene.domain.rotations import random_rotations
from goalscene.domain.scenefile import GoalScene
from goalscene.domain.shapes import geometry_mesh
from goalscene.domain.types import Action, Geometry, ObjectRole, Pose, Scene, SceneObject, ShapeKind
from goalscene.execution.placement import (
    Held,
    bottom_of,
    level_yaw,
    place_pose,
    support_of,
    top_of,
    vertical_extent,
)

BRICK = Geometry(ShapeKind.BOX, (0.05, 0.08, 0.03))
CAN = Geometry(ShapeKind.CYLINDER, (0.03, 0.10))
BIN = Geometry(ShapeKind.OPEN_BOX, (0.26, 0.18, 0.10, 0.01))
BALL = Geometry(ShapeKind.SPHERE, (0.04,))


@pytest.mark.parametrize("geometry", [BRICK, CAN, BIN, BALL], ids=lambda g: g.kind.value)
def test_the_vertical_extent_is_the_meshs_at_every_orientation(geometry):
    """The slow reference: the shape's mesh vertices along the world's vertical. Boxes are exact;
    a cylinder's and a sphere's meshes are polygons inside the true shape (within 1.5 mm here)."""
    rng = np.random.default_rng(3)
    v = geometry_mesh(geometry).vertices
    tol = 1e-9 if geometry.kind in (ShapeKind.BOX, ShapeKind.OPEN_BOX) else 1.5e-3
    for R in random_rotations(50, rng):
        low, high = vertical_extent(geometry, R)
        z = v @ R[2]
        assert low == pytest.approx(-z.min(), abs=tol) and high == pytest.approx(z.max(), abs=tol)
        assert low >= -z.min() - 1e-9 and high >= z.max() - 1e-9  # never inside the true shape


def _lying(geometry: Geometry, rpy, xyz=(0.6, 0.0, 0.8)) -> SceneObject:
    return SceneObject("t", ObjectRole.MOVABLE, geometry, Pose.from_xyz_rpy(xyz, rpy))


def test_a_box_on_its_side_has_its_top_where_its_side_is():
    """Lying on its side (model x up) the brick's top is 2.5 cm above its centre, not the 1.5 cm
    along its model z that the stack used before; its heading is its most level axis."""
    side = _lying(BRICK, (0.0, math.pi / 2, 0.3))
    assert top_of(side) == pytest.approx(0.8 + 0.025)
    assert bottom_of(side) == pytest.approx(0.8 - 0.025)
    flat = _lying(BRICK, (0.0, 0.0, 0.3))
    assert top_of(flat) == pytest.approx(0.8 + 0.015)
    assert level_yaw(flat.T_world_object.rotation) == pytest.approx(0.3)
    # x is vertical: the heading is that of y or z, a quarter turn from 0.3 or along it
    yaw = level_yaw(side.T_world_object.rotation)
    assert min(abs(math.remainder(yaw - 0.3 - k * math.pi / 2, 2 * math.pi)) for k in range(4)) < 1e-9


@pytest.mark.parametrize("face", [(0.0, 0.0), (0.0, math.pi / 2), (math.pi / 2, 0.0)], ids=["z up", "x up", "y up"])
def test_the_heading_does_not_jump_under_a_slight_tilt(face):
    """A perceived pose is never exactly level: tilted 0.5 degrees about any axis, an object's
    heading stays its level heading (before, an upright box's x and y axes, both nearly level,
    swapped on the slightest tilt: its heading jumped by 90 degrees)."""
    rng = np.random.default_rng(5)
    level = Pose.from_xyz_rpy([0, 0, 0], [*face, 0.5]).rotation
    for _ in range(20):
        axis = rng.normal(size=3)
        tilt = Pose.from_xyz_rpy([0, 0, 0], list(np.radians(0.5) * axis / np.linalg.norm(axis))).rotation
        assert abs(math.remainder(level_yaw(tilt @ level) - level_yaw(level), 2 * math.pi)) < math.radians(1.5)


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.4), (0.0, math.pi / 2, 0.4), (math.pi / 2, 0.0, -1.0)])
def test_a_stack_rests_on_the_targets_top_whatever_face_each_rests_on(rpy):
    """The held can keeps the face it was picked on (here on its side); its lowest point comes to
    the target's highest, centred over it."""
    target = _lying(BRICK, rpy)
    R_picked = Pose.from_xyz_rpy([0.0, 0.0, 0.0], [math.pi / 2, 0.0, 0.0]).rotation
    held = Held("c", CAN, Pose.identity(), R_picked)
    action = Action("stack", ("fetch", "c", "t", "brick"))
    rest = place_pose(None, action, Scene((target,)), held)  # type: ignore[arg-type]  # a stack reads no slot
    placed = SceneObject("c", ObjectRole.MOVABLE, CAN, rest)
    assert bottom_of(placed) == pytest.approx(top_of(target), abs=1e-9)
    assert np.allclose(rest.translation[:2], target.T_world_object.translation[:2])
    assert np.allclose(rest.rotation[2], R_picked[2], atol=1e-9)  # turned about the vertical only
    # the can rests on the brick: its support is the brick
    assert support_of("c", Scene((target, placed))) == ("t",)


@pytest.mark.parametrize("mesh", [False, True], ids=["box", "mesh"])
@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.4), (math.pi / 2, 0.0, math.pi / 2), (0.0, math.pi / 2, -0.3)])
def test_a_place_puts_its_object_where_the_slot_says(rpy, mesh, tmp_path):
    """`place_pose` rests the object at `GoalScene.T_world_at` (its model-z bottom on the slot), for
    tilted slots too; before, a lying bar went with its lowest point on the slot origin, 7 cm from
    where the goal scene's (pose bar q) has it."""
    from types import MappingProxyType, SimpleNamespace

    geometry = BRICK
    if mesh:
        path = tmp_path / "brick.stl"
        geometry_mesh(BRICK).apply_translation([0.01, -0.004, 0.02]).export(path)  # an origin off its centre
        geometry = Geometry(ShapeKind.MESH, (), path)
    slot = Pose.from_xyz_rpy([0.7, -0.1, 0.78], rpy)
    obj = SceneObject("bar", ObjectRole.MOVABLE, geometry, slot)
    scene = SimpleNamespace(poses=MappingProxyType({"q": slot}), initial=Scene((obj,)))
    scene.T_world_at = lambda name, q: GoalScene.T_world_at(scene, name, q)  # type: ignore[arg-type]
    want = scene.T_world_at("bar", "q")
    held = Held("bar", geometry, Pose.identity(), want.rotation)
    rest = place_pose(scene, Action("place", ("fetch", "bar", "table", "q")), Scene(()), held)  # type: ignore[arg-type]
    assert rest.isclose(want, atol=1e-9), (rest.translation, want.translation)


def test_a_table_the_robot_stands_inside_is_an_error_before_any_action(tmp_path):
    from helpers import write_spec

    from goalscene.domain.errors import MotionError
    from goalscene.domain.scenefile import load_goal_scene
    from goalscene.execution.fetch import TUCK
    from goalscene.execution.loop import OBSERVE
    from goalscene.execution.reach import check_body_clear
    from goalscene.execution.run import run_scene
    from goalscene.problems.loop_scenes import ROW, Spec

    slots = {k: ROW[k] for k in ("q1", "q2")}
    spec = Spec("near", "a table under the robot", {"a": ("block", "q1")}, slots, ["(pose a q2)"])
    problem = write_spec(spec, tmp_path)
    check_body_clear(load_goal_scene(problem), Pose.identity(), (TUCK, OBSERVE))  # its table's edge: 0.45 m out
    sidecar = tmp_path / "near.scene.toml"
    text = sidecar.read_text()
    assert "xyz = [0.8500, 0.0000, 0.7250]" in text  # the table's centre, 0.8 m deep
    sidecar.write_text(text.replace("xyz = [0.8500, 0.0000, 0.7250]", "xyz = [0.4500, 0.0000, 0.7250]"))
    with pytest.raises(MotionError, match=r"near: the robot stands inside table \(its \w+_link\)"):
        check_body_clear(load_goal_scene(problem), Pose.identity(), (TUCK, OBSERVE))
    result = run_scene(problem, estimator="ground-truth")
    assert result.exit_code == MotionError.exit_code and not result.steps, result.reason
    assert "the robot stands inside table" in result.reason
