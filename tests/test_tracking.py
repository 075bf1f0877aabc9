"""The belief tracker's foreground: every known static part's points are taken out, whatever its shape."""

from __future__ import annotations

import numpy as np
import pytest

from goalscene.domain.shapes import geometry_mesh
from goalscene.domain.types import Geometry, ObjectRole, Pose, Scene, SceneObject, ShapeKind
from goalscene.execution.sim.fetch import SimFetch
from goalscene.execution.tracking import STATIC_MARGIN, foreground_points, static_distance

TOP = 0.75  # [m] the table top


@pytest.mark.parametrize(
    "geometry",
    [
        Geometry(ShapeKind.BOX, (0.2, 0.1, 0.05)),
        Geometry(ShapeKind.CYLINDER, (0.06, 0.1)),
        Geometry(ShapeKind.SPHERE, (0.05,)),
        Geometry(ShapeKind.OPEN_CYLINDER, (0.08, 0.06, 0.008)),  # no primitive: through its surface samples
    ],
    ids=lambda g: g.kind.value,
)
def test_static_distance_matches_the_distance_to_the_surface(geometry):
    """Against the slow reference: the distance to a dense sampling of the shape's mesh, for points
    around its surface (the primitives, convex about their origin, from outside only: their exact
    distance is negative inside)."""
    from scipy.spatial import cKDTree

    part = SceneObject("s", ObjectRole.SURFACE, geometry, Pose.from_xyz_rpy([0.7, -0.1, 0.8], [0.3, -0.2, 1.1]))
    mesh = geometry_mesh(geometry)
    primitive = geometry.kind is not ShapeKind.OPEN_CYLINDER
    scale = np.random.default_rng(0).uniform(1.02 if primitive else 0.9, 1.6, (400, 1))
    near = part.T_world_object.apply(mesh.sample(400, seed=1) * scale)
    dense = part.T_world_object.apply(mesh.sample(300_000, seed=2))
    reference, _ = cKDTree(dense).query(near)
    # the reference's own spacing (~0.5 mm), a 32-gon's flats, and the 3 mm grid of the sampled parts
    tolerance = 2.5e-3 if not primitive else 1.5e-3
    np.testing.assert_allclose(static_distance(near, part), reference, atol=tolerance)


def test_a_bowl_on_the_table_leaves_no_foreground():
    """Only a table and an open cylinder (its floor a cylinder, its wall staves) in view: every
    point is a static part's. The bowl's floor (a cylinder part) used to stay in the foreground,
    so tracking saw 13-23 % of the view unexplained and ran the full estimator after every action."""
    table = SceneObject(
        "table", ObjectRole.SURFACE, Geometry(ShapeKind.BOX, (0.8, 1.2, 0.05)), Pose.from_xyz_rpy([0.85, 0, 0.725])
    )
    bowl = SceneObject(
        "bowl",
        ObjectRole.CONTAINER,
        Geometry(ShapeKind.OPEN_CYLINDER, (0.08, 0.06, 0.008)),
        Pose.from_xyz_rpy([0.7, -0.1, TOP + 0.03]),
    )
    sim = SimFetch(Scene((table, bowl)), np.random.default_rng(0), noise=None)
    sim.look_at([0.7, -0.1, TOP])
    frame = sim.observe()
    world = Scene((table, bowl))
    assert len(foreground_points(frame, Scene((table,)))) > 500  # the bowl, unsubtracted, is foreground
    fg = foreground_points(frame, world)
    assert len(fg) == 0, (len(fg), fg[:5])
    assert STATIC_MARGIN < 0.01
