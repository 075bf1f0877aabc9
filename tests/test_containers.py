"""Open containers as the simulator and the collision checks see them: a floor and walls."""

from __future__ import annotations

import numpy as np
import pytest

from goalscene.domain.errors import SceneFormatError
from goalscene.domain.scenefile import load_goal_scene
from goalscene.domain.types import Geometry, ObjectRole, Pose, SceneObject, ShapeKind
from goalscene.execution.containers import STAVES, container_parts
from goalscene.execution.loop import RunStatus
from goalscene.execution.run import run_scene

BOWL = (0.1, 0.08, 0.008)  # radius, height, wall [m]


def _inside_any(points: np.ndarray, parts) -> np.ndarray:
    """Whether each world point (N, 3) lies in one of the parts (boxes and upright cylinders)."""
    hit = np.zeros(len(points), bool)
    for p in parts:
        local = p.T_world_object.inverse().apply(points)
        size = p.geometry.size
        if p.geometry.kind is ShapeKind.BOX:
            hit |= np.all(np.abs(local) <= np.array(size) / 2 + 1e-9, axis=1)
        else:
            hit |= (np.hypot(local[:, 0], local[:, 1]) <= size[0] + 1e-9) & (np.abs(local[:, 2]) <= size[1] / 2 + 1e-9)
    return hit


def test_an_open_cylinder_is_its_floor_and_a_closed_ring_of_staves():
    T = Pose.from_xyz_rpy([0.7, 0.2, 0.79], [0, 0, 0.3])
    bowl = SceneObject("bowl", ObjectRole.CONTAINER, Geometry("open_cylinder", BOWL), T)
    parts = container_parts(bowl)
    assert [p.name for p in parts] == ["bowl/floor", *(f"bowl/wall-{k}" for k in range(STAVES))]
    r, h, t = BOWL
    rng = np.random.default_rng(0)
    a, z = rng.uniform(0, 2 * np.pi, 4000), rng.uniform(-h / 2, h / 2, 4000)

    def ring(radius, z):
        return T.apply(np.stack([radius * np.cos(a), radius * np.sin(a), z], axis=1))

    assert _inside_any(ring(r - 0.6 * t, z), parts).all()  # the wall: no gap a finger could pass
    assert not _inside_any(ring(r - 1.6 * t, np.clip(z, -h / 2 + 1.5 * t, h / 2)), parts).any()  # the room inside
    assert not _inside_any(ring(r / np.cos(np.pi / STAVES) + 1e-3, z), parts).any()  # nothing beyond its corners
    floor = T.apply(np.stack([0.8 * r * np.cos(a), 0.8 * r * np.sin(a), np.full_like(a, t / 2 - h / 2)], axis=1))
    assert _inside_any(floor, parts).all()


def _bowl_scene(folder, bowl_role="container"):
    folder.mkdir()
    slot = "(pose-in w1 bowl)" if bowl_role == "container" else "(pose-on w1 bowl)"
    (folder / "bowl.pddl").write_text(
        f"""(define (problem bowl) (:domain tabletop)
  (:objects fetch - robot table - surface bowl - {bowl_role} can - movable
            w1 p-can - pose-symbol tabletop bowl-shape can-shape - geometry-symbol)
  (:init (handempty fetch) (geom table tabletop) (geom bowl bowl-shape) (geom can can-shape)
         {"(on bowl table)" if bowl_role == "container" else ""} {slot} (free w1)
         (pose-on p-can table) (on can table) (pose can p-can) (clear can))
  (:goal ({"in" if bowl_role == "container" else "on"} can bowl)))
"""
    )
    (folder / "bowl.scene.toml").write_text(
        f"""[geometry.tabletop]
box = [0.8, 1.2, 0.05]
[geometry.bowl-shape]
open_cylinder = {{ radius = {BOWL[0]}, height = {BOWL[1]}, wall = {BOWL[2]} }}
[geometry.can-shape]
cylinder = [0.033, 0.11]
[object.table]
geometry = "tabletop"
xyz = [0.85, 0.0, 0.725]
[object.bowl]
geometry = "bowl-shape"
xyz = [0.70, 0.20, 0.79]
[object.can]
geometry = "can-shape"
xyz = [0.65, -0.15, 0.805]
[pose.w1]
xyz = [0.70, 0.20, 0.758]
[pose.p-can]
xyz = [0.65, -0.15, 0.75]
"""
    )
    return folder / "bowl.pddl"


def test_a_can_goes_into_a_bowl(tmp_path):
    # before: "the simulator builds open boxes only, not a open_cylinder container", exit 5
    result = run_scene(_bowl_scene(tmp_path / "ok"), estimator="ground-truth")
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert [s.action for s in result.steps] == ["(pick fetch can table p-can)", "(put-in fetch can bowl w1)"]


def test_an_open_container_declared_as_a_surface_is_a_format_error(tmp_path):
    with pytest.raises(
        SceneFormatError,
        match=r"object\.bowl\.geometry: 'bowl-shape' is an open container .* 'bowl - container', not surface",
    ):
        load_goal_scene(_bowl_scene(tmp_path / "surface", "surface"))
