"""The physical constraints catch deep overlaps and the known static parts: two look-alike boxes
overlapping by 12-45 mm are violations (their surface probes alone read at most 5 mm at 5 mm
apart), touching ones and shallow ones within the tolerance are not, and the estimate never exceeds
the boxes' true penetration depth; an object sunk into a bin's floor or straddling its wall is a
violation, one resting in it or against it is not; the static primitives lie within the parts'
meshes; Warp kernel and NumPy twin agree throughout, and the filter hands its static parts to both."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from helpers import YCBV_MODELS

from goalscene.domain.rotations import exp_so3
from goalscene.domain.types import CameraIntrinsics, Geometry, ObjectRole, Pose, Scene, SceneObject, ShapeKind
from goalscene.perception.filter.constraints import ConstraintKernel, violation_reference
from goalscene.perception.filter.shapes import ShapePrior, StaticSolids, static_solids
from goalscene.perception.frames import Frame
from goalscene.perception.support import SupportPlane, support_frame

EPS = 1e-4  # [m]: float32 kernel arithmetic
TOL = 0.01  # [m] the filter's default penetration tolerance
CAMERA = CameraIntrinsics(fx=300.0, fy=300.0, cx=160.0, cy=120.0, width=320, height=240)


def _empty_view() -> tuple[Frame, SupportPlane]:
    """A frame whose observed surface is 10 m away (nothing hidden), a plane far behind (no sinking)."""
    frame = Frame(depth=np.full((CAMERA.height, CAMERA.width), 10.0, np.float32), intrinsics=CAMERA)
    n = np.array([0.0, 0.0, -1.0])
    return frame, SupportPlane(n, 20.0, 1.0, support_frame(n, 20.0))


def _both(priors, T, static=None, tol=TOL, interior=True) -> np.ndarray:
    """The kernel's violations (P,) of scenes T, checked against the NumPy twin (`interior`: the
    test between objects reads the interior probes too; off by default in the filter)."""
    frame, plane = _empty_view()
    kernel = ConstraintKernel(priors, plane, frame, 0.0, penetration=tol, table=tol, static=static, interior=interior)
    fast = kernel(T, np.ones(T.shape[:2], bool))
    ref = violation_reference(priors, plane, frame, T, 0.0, tol, static=static, interior=interior)
    np.testing.assert_allclose(fast, ref, atol=EPS)
    return fast


def _look_alikes(extents, n: int, rng: np.random.Generator):
    """n pairs of identical boxes (n, 2, 4, 4), equally turned at random, 0.6 m in front of the
    camera, the second shifted along a random direction so that their penetration depth (the
    shortest separating translation: the least over the box axes of extent - |offset|) is drawn
    uniformly in [0, 45 mm] (a third of them apart by up to 2 mm instead); and that depth (n,)."""
    e = np.asarray(extents, float)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    want = np.where(np.arange(n) % 3 == 0, -rng.uniform(0.0, 0.002, n), rng.uniform(0.0, 0.045, n))
    offset = np.min((e - want[:, None]) / np.maximum(np.abs(u), 1e-9), axis=1)[:, None] * u
    pd = np.clip(np.min(e - np.abs(offset), axis=1), 0.0, None)
    R = exp_so3(rng.normal(size=(n, 3)))
    T = np.repeat(np.eye(4)[None, None], n, axis=0).repeat(2, axis=1)
    T[:, :, :3, :3] = R[:, None]
    T[:, :, 2, 3] = 0.6
    T[:, 1, :3, 3] += np.einsum("nij,nj->ni", R, offset)
    return T, pd


@pytest.mark.parametrize("extents", [(0.05, 0.05, 0.05), (0.1, 0.06, 0.04)])
def test_look_alike_boxes_overlapping_deeply_are_violations(extents):
    prior = ShapePrior(trimesh.creation.box(extents=extents))
    T, pd = _look_alikes(extents, 120, np.random.default_rng(0))
    got = _both([prior, prior], T)
    assert np.all(got <= np.maximum(pd - TOL, 0.0) + EPS)  # never deeper than the true depth
    assert np.all(got[pd <= TOL] == 0.0)  # touching and shallow (within the tolerance) are kept
    deep = pd >= 0.012
    assert deep.sum() > 40 and np.all(got[deep] > 0.0)  # every overlap of 12-45 mm is caught
    assert np.all(got[deep] >= pd[deep] - TOL - 0.008)  # and read within 8 mm of its depth


def test_two_blocks_5mm_apart_read_their_45mm_overlap_which_surface_probes_miss():
    block = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    prior = ShapePrior(block)
    T = np.repeat(np.eye(4)[None, None], 1, axis=0).repeat(2, axis=1)
    T[0, :, 2, 3] = 0.6
    T[0, 1, 0, 3] += 0.005
    assert _both([prior, prior], T, tol=0.0)[0] == pytest.approx(0.045, abs=0.002)
    surface = ShapePrior(block, n_interior=0)  # the surface probes alone: within 5 mm of each other's surface
    assert len(surface.solid) == len(surface.probe)
    assert _both([surface, surface], T, tol=0.0)[0] == pytest.approx(0.005, abs=0.001)
    assert _both([prior, prior], T, tol=0.0, interior=False)[0] == pytest.approx(0.005, abs=0.001)  # the default


def test_the_static_parts_read_the_interior_probes_whether_or_not_the_pairs_do():
    """A block straddling the bin's 1 cm wall (its surface at most 5 mm inside it: only its interior
    probes read the overlap) is caught alike with the pairs' interior probes on or off."""
    static, T_wc = _bin_world()
    solids = static_solids(static, T_wc)
    block = ShapePrior(trimesh.creation.box(extents=(0.05, 0.05, 0.05)))
    T = _in_camera(T_wc, np.array([[0.64 - 0.13 + 0.005, 0.12, 0.79]]))
    on, off = _both([block], T, static=solids), _both([block], T, static=solids, interior=False)
    assert on[0] > 0.0 and off[0] == on[0]


def _bin_world() -> tuple[Scene, Pose]:
    """A table, an open bin on it (26 x 18 x 10 cm, 1 cm walls; floor top at z = 0.76) and a
    cylinder, a sphere and an open cylinder beside it (world frame, z up), and a head camera's
    T_world_camera looking down at them from 0.6 m."""

    def obj(name, kind, size, xyz):
        return SceneObject(name, ObjectRole.SURFACE, Geometry(kind, size), Pose.from_xyz_rpy(np.array(xyz)))

    parts = (
        obj("table", ShapeKind.BOX, (0.8, 1.2, 0.05), (0.85, 0.0, 0.725)),
        obj("bin", ShapeKind.OPEN_BOX, (0.26, 0.18, 0.1, 0.01), (0.64, 0.12, 0.8)),
        obj("post", ShapeKind.CYLINDER, (0.03, 0.2), (0.6, -0.15, 0.85)),
        obj("ball", ShapeKind.SPHERE, (0.05,), (0.8, -0.1, 0.8)),
        obj("pot", ShapeKind.OPEN_CYLINDER, (0.08, 0.12, 0.01), (0.85, 0.15, 0.81)),
    )
    z = np.array([0.0, 0.0, -1.0])  # looking straight down from above the bin, x along -y of the world
    R = np.stack([[0.0, -1.0, 0.0], np.cross(z, [0.0, -1.0, 0.0]), z], axis=1)
    return Scene(parts), Pose.from_rt(R, np.array([0.7, 0.0, 1.4]))


def _in_camera(T_wc: Pose, xyz: np.ndarray) -> np.ndarray:
    """Scenes (n, 1, 4, 4) of one upright object at world positions xyz (n, 3), camera frame."""
    T = np.repeat(np.eye(4)[None], len(xyz), axis=0)
    T[:, :3, 3] = xyz
    return np.einsum("ij,njk->nik", T_wc.inverse().matrix, T)[:, None]


def test_objects_sunk_into_a_bin_or_through_its_wall_are_violations():
    static, T_wc = _bin_world()
    solids = static_solids(static, T_wc)
    assert len(solids) == 1 + 5 + 1 + 1 + 2  # the bin's floor and walls, the open cylinder's floor and wall
    block = ShapePrior(trimesh.creation.box(extents=(0.05, 0.05, 0.05)))
    wall_x = 0.64 - 0.13 + 0.005  # the middle of the bin's -x wall
    cases = {  # block centre (world) -> violation expected
        (0.62, 0.12, 0.785): False,  # resting on the bin's floor (top at 0.76)
        (0.62, 0.12, 0.780): False,  # 5 mm into it: within the tolerance
        (0.62, 0.12, 0.770): True,  # 15 mm into it
        (0.62, 0.12, 0.745): True,  # through the floor onto the table
        (wall_x - 0.03, 0.12, 0.775): False,  # on the table against the wall, from outside
        (wall_x - 0.022, 0.12, 0.775): False,  # 8 mm into the wall from outside: within the tolerance
        (wall_x - 0.015, 0.12, 0.775): True,  # 15 mm: through the 1 cm wall
        (wall_x, 0.12, 0.79): True,  # straddling the wall: its surface is at most 5 mm inside
        (0.62, 0.12, 0.745 + 0.03): True,  # half sunk into the bin's floor
        (0.6, -0.15 + 0.055, 0.775): False,  # beside the post, touching
        (0.6, -0.15 + 0.02, 0.775): True,  # through the post
        (0.8, -0.1 + 0.07, 0.775): False,  # beside the ball
        (0.8, -0.1 + 0.03, 0.8): True,  # in the ball
        (0.85, 0.15, 0.77): True,  # 15 mm into the pot's floor (top at 0.76)
        (0.85, 0.15, 0.785): False,  # resting in the pot
        (0.85, 0.15 + 0.075, 0.85): True,  # straddling the pot's wall
    }
    T = _in_camera(T_wc, np.array(list(cases)))
    got = _both([block], T, static=solids)
    assert list(got > 0) == list(cases.values()), got
    assert np.all(_both([block], T) == 0.0)  # without the static parts, nothing is wrong with them


def _occupied(o3d, mesh: trimesh.Trimesh, x: np.ndarray) -> np.ndarray:
    """Whether points x (n, 3) lie inside any closed component of `mesh` (a container's walls and
    floor touch: one ray-parity test each, not over their shared faces)."""
    out = np.zeros(len(x), bool)
    for part in mesh.split(only_watertight=False):
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(part.vertices, np.float32)), o3d.core.Tensor(part.faces.astype(np.uint32))
        )
        out |= scene.compute_occupancy(o3d.core.Tensor(x.astype(np.float32)), nsamples=3).numpy() > 0
    return out


def test_the_static_primitives_lie_within_the_parts_meshes():
    """A point that a primitive puts inside lies at least that deep inside the part's mesh (its
    distance to the mesh is at least the depth), and outside they agree within 1 mm (the cylinders'
    polygons): open3d's exact distance to the triangles as the reference."""
    o3d = pytest.importorskip("open3d")
    from goalscene.domain.shapes import geometry_mesh

    static, T_wc = _bin_world()
    rng = np.random.default_rng(2)
    for obj in static.objects[1:]:
        mesh = geometry_mesh(obj.geometry)
        solids = static_solids(Scene((obj,)), T_wc)
        lo, hi = mesh.bounds
        x_model = rng.uniform(lo - 0.01, hi + 0.01, size=(4000, 3))
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32))
        )
        dist = scene.compute_distance(o3d.core.Tensor(x_model.astype(np.float32))).numpy()
        x_camera = (T_wc.inverse() @ obj.T_world_object).apply(x_model)
        sd = solids.signed_distance(x_camera).min(axis=1)
        inside = sd < 0
        assert inside.mean() > 0.05
        assert np.all(-sd[inside] <= dist[inside] + EPS), obj.name
        assert np.all(np.abs(sd[~inside] - dist[~inside]) < 0.001 + EPS), obj.name
        assert np.all(_occupied(o3d, mesh, x_model[inside])), obj.name


def test_kernel_and_numpy_agree_near_every_kind_of_static_part():
    static, T_wc = _bin_world()
    solids = static_solids(static, T_wc)
    brick = ShapePrior(trimesh.load(YCBV_MODELS / "061_foam_brick.obj", force="mesh"))
    rng = np.random.default_rng(3)
    centres = np.array([o.T_world_object.translation for o in static.objects[1:]])
    xyz = centres[rng.integers(len(centres), size=300)] + rng.uniform(-0.1, 0.1, size=(300, 3))
    T = _in_camera(T_wc, xyz)
    T[:, 0, :3, :3] = T[:, 0, :3, :3] @ exp_so3(rng.normal(size=(300, 3)))
    got = _both([brick], T, static=solids)
    assert 0.2 < np.mean(got > 0) < 0.9


def test_an_empty_static_scene_constrains_nothing():
    solids = static_solids(Scene(()), None)
    assert isinstance(solids, StaticSolids) and len(solids) == 0
    prior = ShapePrior(trimesh.creation.box(extents=(0.05, 0.05, 0.05)))
    T, _ = _look_alikes((0.05, 0.05, 0.05), 12, np.random.default_rng(4))
    np.testing.assert_array_equal(_both([prior, prior], T, static=solids), _both([prior, prior], T))


def test_the_filter_checks_its_static_parts_in_kernel_and_reference():
    """`ParticleFilter(static=...)`: a block straddling the bin's wall is a violation in the
    filter's own kernel and reference, and the true block resting in the bin is not."""
    pytest.importorskip("open3d")
    from goalscene.domain.shapes import geometry_mesh
    from goalscene.perception.filter import FilterParams, ParticleFilter
    from goalscene.perception.synthetic import render_depth

    static, T_wc = _bin_world()
    block = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    world = [(np.asarray(block.vertices) + [0.62, 0.12, 0.786], np.asarray(block.faces))]
    for o in static.objects:
        m = geometry_mesh(o.geometry)
        world.append((o.T_world_object.apply(np.asarray(m.vertices)), np.asarray(m.faces)))
    depth, _ = render_depth(world, CAMERA, T_wc)
    frame = Frame(depth=depth, intrinsics=CAMERA, T_world_camera=T_wc)
    rng = np.random.default_rng(0)
    params = FilterParams(particles=4, iterations=1)
    pf = ParticleFilter(
        {"block": block}, ["block"], frame, rng, params, scorer=lambda T: np.zeros(len(T)), static=static
    )
    assert pf.constraint_kernel.static is not None and len(pf.constraint_kernel.static) == 10
    T = _in_camera(T_wc, np.array([[0.62, 0.12, 0.786], [0.64 - 0.125, 0.12, 0.79]]))
    v = pf.violation(T)
    assert v[0] == 0.0 and v[1] > 0.0
    np.testing.assert_allclose(v, pf.violation_reference(T), atol=EPS)
