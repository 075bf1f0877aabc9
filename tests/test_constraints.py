"""The filter's physical constraints are conservative: the penetration depth of two objects in
contact is never deeper than the exact meshes' (the same lower bound on the separating translation
from open3d's exact signed distances, Embree, as the reference), on the Warp kernel and its NumPy
twin alike; and the tolerance on sinking into the
table follows the plane fit's residual, so a noisy plane fit does not reject the true poses."""

import dataclasses

import numpy as np
import pytest
import trimesh
from helpers import YCBV_FRAME, YCBV_MODELS

from goalscene.domain.rotations import exp_so3
from goalscene.domain.types import CameraIntrinsics
from goalscene.perception.filter import FilterParams, ParticleFilter
from goalscene.perception.filter.constraints import ConstraintKernel, table_tolerance, violation_reference
from goalscene.perception.filter.shapes import ShapePrior
from goalscene.perception.frames import Frame, load_meshes, read_frame
from goalscene.perception.support import SupportPlane, support_frame
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame

o3d = pytest.importorskip("open3d")

EPS = 1e-4  # [m]: float32 kernel arithmetic and the reference's own float32 rounding


def _exact_sdf(mesh: trimesh.Trimesh):
    """Exact signed distance (< 0 inside) of points to a watertight mesh: open3d's ray casting."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    return lambda x: scene.compute_signed_distance(o3d.core.Tensor(np.asarray(x, np.float32))).numpy()


def _meshes() -> dict[str, trimesh.Trimesh]:
    brick = trimesh.load(YCBV_MODELS / "061_foam_brick.obj", force="mesh")
    out = {
        "brick": brick,
        "box": trimesh.creation.box(extents=[0.1, 0.06, 0.04]),
        "cylinder": trimesh.creation.cylinder(0.035, 0.12, sections=48),
        "sphere": trimesh.creation.icosphere(3, 0.04),
    }
    assert all(m.is_watertight for m in out.values())
    return out


def _posed(prior: ShapePrior, T: np.ndarray) -> np.ndarray:
    return prior.solid @ T[:3, :3].T + T[:3, 3]


def _probe_depth(pa, sdf_a, Ta, pb, sdf_b, Tb) -> float:
    """The exact lower bound [m] on the translation that separates the two objects that their solid
    probes give (0 if none): the greatest of a probe's exact depth in its own object minus its exact
    signed distance to the other (surface probes: their depth in the other), either way round."""

    def into(p_in, sdf_in, T_in, p_own, sdf_own, T_own) -> float:
        own = np.maximum(-sdf_own(p_own.solid), 0.0)
        return float(np.max(own - sdf_in((_posed(p_own, T_own) - T_in[:3, 3]) @ T_in[:3, :3])))

    return max(0.0, into(pa, sdf_a, Ta, pb, sdf_b, Tb), into(pb, sdf_b, Tb, pa, sdf_a, Ta))


def _touching_pairs(pa, sdf_a, pb, sdf_b, rng, n):
    """n scenes (n, 2, 4, 4): a at 0.6 m in front of the camera, b turned at random and brought
    along a random direction until the probe points first touch, then pushed in by 0-15 mm."""
    scenes = np.repeat(np.eye(4)[None, None], n, axis=0).repeat(2, axis=1)
    scenes[:, 0, :3, :3] = exp_so3(rng.normal(size=(n, 3)))
    scenes[:, 1, :3, :3] = exp_so3(rng.normal(size=(n, 3)))
    scenes[:, :, 2, 3] = 0.6
    for i in range(n):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        lo, hi = 0.0, pa.radius + pb.radius  # overlapping at lo, apart at hi
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            Tb = scenes[i, 1].copy()
            Tb[:3, 3] = scenes[i, 0, :3, 3] + mid * u
            inside = _probe_depth(pa, sdf_a, scenes[i, 0], pb, sdf_b, Tb) > 0
            lo, hi = (mid, hi) if inside else (lo, mid)
        scenes[i, 1, :3, 3] = scenes[i, 0, :3, 3] + (hi - rng.uniform(0.0, 0.015)) * u
    return scenes


def _empty_view(priors):
    """A frame whose observed surface is 10 m away (nothing hidden), a plane far behind (no sinking)."""
    k = CameraIntrinsics(fx=300.0, fy=300.0, cx=80.0, cy=60.0, width=160, height=120)
    frame = Frame(depth=np.full((120, 160), 10.0, np.float32), intrinsics=k)
    n = np.array([0.0, 0.0, -1.0])
    return frame, SupportPlane(n, 20.0, 1.0, support_frame(n, 20.0))


@pytest.mark.parametrize("a,b", [("brick", "box"), ("cylinder", "brick"), ("sphere", "box"), ("box", "box")])
def test_the_penetration_depth_is_never_deeper_than_the_exact_meshes(a, b):
    meshes = _meshes()
    pa, pb = ShapePrior(meshes[a], np.random.default_rng(1)), ShapePrior(meshes[b], np.random.default_rng(2))
    sdf_a, sdf_b = _exact_sdf(meshes[a]), _exact_sdf(meshes[b])
    T = _touching_pairs(pa, sdf_a, pb, sdf_b, np.random.default_rng(3), 40)
    exact = np.array([_probe_depth(pa, sdf_a, s[0], pb, sdf_b, s[1]) for s in T])
    frame, plane = _empty_view([pa, pb])
    kernel = ConstraintKernel([pa, pb], plane, frame, 0.0, penetration=0.0, table=0.0, interior=True)
    fast = kernel(T, np.ones((len(T), 2), bool))
    ref = violation_reference([pa, pb], plane, frame, T, 0.0, 0.0, interior=True)
    assert np.mean(exact > 0.005) > 0.4  # most pairs really interpenetrate
    for est in (fast, ref):
        assert np.all(est <= exact + EPS), (est - exact).max()
        # and not vacuous: within one pitch of the coarser grid (2.5 mm here) of the exact depth
        assert np.all(est >= exact - max(pa.sdf_pitch, pb.sdf_pitch)), (exact - est).max()
    np.testing.assert_allclose(fast, ref, atol=EPS)


def test_signed_distance_bound_against_the_exact_one_at_random_points():
    """`ShapePrior.signed_distance` never puts a point deeper inside than the exact signed distance
    does, and it is tight there: within sqrt(3) pitches of the exact depth (99 % within 0.75)."""
    mesh = _meshes()["brick"]
    prior, exact = ShapePrior(mesh), _exact_sdf(mesh)
    x = np.random.default_rng(0).uniform(mesh.bounds[0] - 0.005, mesh.bounds[1] + 0.005, size=(20000, 3))
    bound, true = prior.signed_distance(x), exact(x)
    assert np.all(np.minimum(bound, 0.0) >= np.minimum(true, 0.0) - EPS)  # no point deeper inside
    inside = true < 0
    gap = bound[inside] - true[inside]
    # at most twice the distance to the nearest node (sqrt(3) pitches); mostly far less
    assert (
        inside.mean() > 0.3
        and gap.max() <= np.sqrt(3) * prior.sdf_pitch
        and np.quantile(gap, 0.99) < 0.75 * prior.sdf_pitch
    )


def _table(frame: Frame, lift: float) -> SupportPlane:
    """The frame's true table plane (the world's z = 0), lifted by `lift` [m] towards the camera."""
    T_cw = frame.T_world_camera.inverse().matrix
    n = T_cw[:3, 2]
    d = -float(n @ T_cw[:3, 3]) - lift
    return SupportPlane(n, d, 1.0, support_frame(n, d))


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    """A synthetic frame with 3 mm depth noise and a support plane 12 mm above the true table (as a
    fit on a bowed or tilted table comes out), with the filter built on that plane."""
    ycb = load_meshes(read_frame(YCBV_FRAME), ["025_mug"])
    f = synthetic_frame(
        np.random.default_rng(7), tmp_path_factory.mktemp("noisy"), ycb_meshes=ycb, intrinsics=PRIMESENSE.scaled(0.5)
    )
    rng = np.random.default_rng(0)
    depth = np.where(f.depth > 0, f.depth + rng.normal(0.0, 0.003, f.depth.shape), 0.0)
    f = dataclasses.replace(f, depth=depth.astype(np.float32))
    plane = _table(f, 0.012)
    names = list(f.ground_truth)
    params = FilterParams(particles=4, iterations=1)
    pf = ParticleFilter(load_meshes(f, names), names, f, rng, params, scorer=lambda T: np.zeros(len(T)), plane=plane)
    return pf, np.stack([f.ground_truth[n].matrix for n in names])


def test_table_tolerance_follows_the_plane_fits_residual(noisy):
    pf, gt = noisy
    low = min(float(pf.plane.height(q.hull @ T[:3, :3].T + T[:3, 3]).min()) for q, T in zip(pf.priors, gt))
    assert low < -pf.params.penetration  # the true poses sink further than the fixed 1 cm tolerance
    assert -low <= pf.table_tolerance <= 0.03  # the residual covers it, within the band
    # a plane fitted right on the table keeps the least tolerance: the 3 mm noise alone is not cause
    assert table_tolerance(pf.frame, _table(pf.frame, 0.0), 0.01) == 0.01


def test_a_noisy_plane_fit_keeps_the_true_poses_and_still_rejects_sinking(noisy):
    pf, gt = noisy
    sunk = gt.copy()
    sunk[0, :3, 3] -= 0.03 * pf.plane.normal  # 3 cm further into the table
    T = np.stack([gt, sunk])
    v = pf.violation(T)
    assert v[0] == 0.0 and v[1] > 0.0
    np.testing.assert_allclose(v, pf.violation_reference(T), atol=EPS)
