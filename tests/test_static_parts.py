"""The known static scene parts (table, bin) drawn into every hypothesis, and the support bounded by
its observed extent: the Warp static image and static distances against NumPy references, the
likelihood over the static image against a NumPy likelihood, the plane-only path unchanged, and a
synthetic bin scene where the filter finds the object inside the bin with the static parts."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from helpers import (
    INTRINSICS,
    random_particles,
    reference_likelihood,
    reference_render,
    render_models,
    support_frame,
)

from goalscene.domain.errors import ObservationError
from goalscene.domain.types import CameraIntrinsics, Geometry, ObjectRole, Pose, Scene, SceneObject, ShapeKind
from goalscene.perception.frames import Frame
from goalscene.perception.likelihood import LikelihoodParams, SceneLikelihood
from goalscene.perception.models import ModelLibrary
from goalscene.perception.renderer import SceneRenderer, static_distance
from goalscene.perception.static_scene import (
    StaticScene,
    make_static_scene,
    observed_extent,
    render_static_reference,
    static_distance_reference,
)
from goalscene.perception.support import SupportPlane, fit_support_plane

NO_HIT = 1.0e10


def bin_object(xyz=(0.03, 0.02, 0.04)) -> SceneObject:
    """An open bin 20 x 14 x 8 cm (1 cm walls), world = support frame."""
    g = Geometry(ShapeKind.OPEN_BOX, (0.2, 0.14, 0.08, 0.01))
    return SceneObject("bin", ObjectRole.CONTAINER, g, Pose.from_xyz_rpy(np.array(xyz), np.array([0.0, 0.0, 0.3])))


def bin_static(bound: np.ndarray | None = None) -> StaticScene:
    """The bin of `bin_object` seen from the helpers' camera (world = its support frame)."""
    return make_static_scene(Scene((bin_object(),)), Pose(support_frame()).inverse(), bound)


BOUND = np.array([[1, 0, 0.25], [-1, 0, 0.2], [0, 1, 0.18], [0.6, -0.8, 0.12]], np.float32)


def agree(got: np.ndarray, ref: np.ndarray, max_mismatch: float = 0.002) -> None:
    """Static images (H, W, 4) agree: the same pixels hit (all but a few silhouette pixels, where
    float32 and float64 round differently), the same depth and normal where both hit."""
    hit_g, hit_r = got[..., 0] < NO_HIT / 2, ref[..., 0] < NO_HIT / 2
    assert hit_r.mean() > 0.2
    assert np.mean(hit_g != hit_r) <= max_mismatch
    both = hit_g & hit_r
    np.testing.assert_allclose(got[both, 0], ref[both, 0], atol=2e-5)
    # normals: only where no neighbour differs (a pixel on an edge may take either face)
    near = np.abs(got[..., 0] - ref[..., 0]) < 1e-5
    np.testing.assert_allclose(got[both & near, 1:], ref[both & near, 1:], atol=1e-4)


@pytest.mark.parametrize("with_bound", [True, False])
@pytest.mark.parametrize("with_parts", [True, False])
def test_static_image_matches_numpy_reference(with_bound, with_parts) -> None:
    bound = BOUND if with_bound else None
    static = bin_static(bound) if with_parts else make_static_scene(None, None, bound)
    lib = ModelLibrary.from_trimesh({"box": trimesh.creation.box((0.05, 0.05, 0.05))})
    r = SceneRenderer(lib, ["box"], INTRINSICS, 1, T_camera_support=support_frame(), static=static)
    got = r.static_image()
    assert got is not None
    agree(got, render_static_reference(static, INTRINSICS, support_frame()))
    if with_bound:  # the bound cuts the plane: fewer pixels than the unbounded plane
        plane_only = render_static_reference(make_static_scene(None, None), INTRINSICS, support_frame())
        assert np.sum(got[..., 0] < NO_HIT / 2) < np.sum(plane_only[..., 0] < NO_HIT / 2)


def test_static_distance_matches_numpy_reference() -> None:
    static = bin_static()
    rng = np.random.default_rng(4)
    centre = static.vertices.mean(axis=0)
    pts = centre + rng.normal(0.0, 0.06, (300, 3))
    got = static_distance(static, pts, 0.03)
    ref = np.minimum(static_distance_reference(static, pts), 0.03)
    np.testing.assert_allclose(got, ref, atol=2e-6)
    assert np.any(ref < 0.008) and np.any(ref >= 0.03)  # both near and far points tested


def test_observed_extent_bounds_the_plane_to_its_inliers() -> None:
    """A table 24 x 16 cm (all in view) in front of a floor 70 cm below: the plane's extent is the
    table's, its corners inside, 6 cm beyond its edges outside."""
    k = INTRINSICS
    Ts = Pose(support_frame())
    table = trimesh.creation.box((0.24, 0.16, 0.001))
    floor = trimesh.creation.box((4.0, 4.0, 0.001))
    floor.apply_translation([0, 0, -0.7])
    depth, _ = reference_render([table, floor], np.stack([Ts.matrix, Ts.matrix])[None], k, None)
    n = Ts.matrix[:3, 2]
    plane = SupportPlane(n, -float(n @ Ts.translation), 0.5, Ts)
    bound = observed_extent(depth[0], k, plane)

    def within(xy):
        return np.all(np.asarray(xy) @ bound[:, :2].T <= bound[:, 2], axis=1)

    assert within([[0.12, 0.08], [-0.12, -0.08], [0.12, -0.08], [-0.12, 0.08]]).all()
    assert not within([[0.18, 0.0], [-0.18, 0.0], [0.0, 0.14], [0.0, -0.14]]).any()
    assert within([[0.13, 0.0], [0.0, 0.09]]).all()  # within the margin


def compose(ren_d, ren_n, static_img):
    """The reference render of objects (P, H, W), (P, H, W, 3) in front of the static image."""
    s_d = np.where(static_img[..., 0] < NO_HIT / 2, static_img[..., 0], 0.0)
    s_n = static_img[..., 1:]
    use_s = (s_d[None] > 0) & ((ren_d <= 0) | (s_d[None] < ren_d))
    return np.where(use_s, s_d[None], ren_d), np.where(use_s[..., None], s_n[None], ren_n)


@pytest.mark.parametrize("strategy", ["roi", "raster", "naive"])
def test_likelihood_over_the_static_image_matches_numpy(strategy) -> None:
    rng = np.random.default_rng(21)
    meshes = render_models()
    names = ["box", "cylinder"]
    lib = ModelLibrary.from_trimesh({n: meshes[n] for n in names})
    ms = [meshes[n] for n in names]
    static = bin_static(BOUND)
    Ts = support_frame()
    static_img = render_static_reference(static, INTRINSICS, Ts)
    T_true = random_particles(rng, 1, 2)
    d, n = compose(*reference_render(ms, T_true, INTRINSICS, None), static_img)
    obs_d = (d[0] + rng.normal(0.0, 0.001, d[0].shape) * (d[0] > 0)).astype(np.float32)
    obs_d[rng.random(obs_d.shape) < 0.05] = 0.0
    obs_n = n[0].astype(np.float32)
    T = random_particles(rng, 8, 2)
    T[:4] = T_true[0]
    T[1:4, :, :3, 3] += rng.normal(0.0, 0.01, (3, 2, 3))
    params = LikelihoodParams()
    lik = SceneLikelihood(
        lib, names, INTRINSICS, 8, params=params, T_camera_support=Ts, static=static, strategy=strategy
    )
    lik.set_observation(obs_d, obs_n)
    got = lik.evaluate(T)
    ref_d1, ref_d2 = reference_likelihood(
        obs_d, obs_n, *compose(*reference_render(ms, T, INTRINSICS, None), static_img), params
    )
    # depth terms agree to rounding; a pixel on an edge may take the other face's normal (<= 1 each)
    np.testing.assert_allclose(got.d1, ref_d1, atol=0.01)
    np.testing.assert_allclose(got.d2, ref_d2, atol=1.0)
    assert np.argmax(got.log_weight) < 4  # the truth or near it scores best


@pytest.mark.parametrize("strategy", ["roi", "raster", "naive"])
def test_an_empty_static_scene_scores_bit_identical_to_the_plane(strategy) -> None:
    """The static image of the plane alone (no parts, no bound) reproduces the plane cast per ray,
    bit for bit on the CPU: the static-image branch of the kernels changes nothing else."""
    rng = np.random.default_rng(5)
    meshes = render_models()
    names = ["box", "mug"]
    lib = ModelLibrary.from_trimesh({n: meshes[n] for n in names})
    Ts = support_frame()
    T_true = random_particles(rng, 1, 2)
    d, n = reference_render([meshes[x] for x in names], T_true, INTRINSICS, Ts)
    T = random_particles(rng, 6, 2)
    out = []
    for static in (None, make_static_scene(None, None)):
        lik = SceneLikelihood(lib, names, INTRINSICS, 6, T_camera_support=Ts, static=static, strategy=strategy)
        lik.set_observation(d[0].astype(np.float32), n[0].astype(np.float32))
        r = lik.evaluate(T)
        out.append((r.d1, r.d2, *lik.render(T[:2])))
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)


# --- a synthetic bin scene, as the loop sees one ----------------------------------------------------

CAMERA = CameraIntrinsics(285.0, 285.0, 159.5, 119.5, 320, 240)


def look_at(eye, target) -> Pose:
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return Pose.from_rt(np.stack([x, np.cross(z, x), z], axis=1), np.asarray(eye, float))


@pytest.fixture(scope="module")
def bin_scene(tmp_path_factory):
    """A table, a bin on it and a 5 cm block inside the bin (world frame, z up), seen from a Fetch-like
    head camera; the Frame (with T_world_camera), the static Scene and the block's true pose."""
    from goalscene.domain.shapes import geometry_mesh
    from goalscene.perception.synthetic import degrade, render_depth

    table = SceneObject(
        "table",
        ObjectRole.SURFACE,
        Geometry(ShapeKind.BOX, (0.8, 1.2, 0.05)),
        Pose.from_xyz_rpy(np.array([0.85, 0, 0.725])),
    )
    bin_ = SceneObject(
        "bin",
        ObjectRole.CONTAINER,
        Geometry(ShapeKind.OPEN_BOX, (0.26, 0.18, 0.1, 0.01)),
        Pose.from_xyz_rpy(np.array([0.64, 0.12, 0.8])),
    )
    static = Scene((table, bin_))
    block = trimesh.creation.box((0.05, 0.05, 0.05))
    T_wb = Pose.from_xyz_rpy(np.array([0.6, 0.13, 0.786]), np.array([0.0, 0.0, 0.4]))
    world = [(T_wb.apply(block.vertices), block.faces)]
    for o in static.objects:
        m = geometry_mesh(o.geometry)
        world.append((o.T_world_object.apply(np.asarray(m.vertices)), np.asarray(m.faces)))
    T_wc = look_at(np.array([0.1, 0.0, 1.4]), np.array([0.64, 0.1, 0.78]))
    clean, ids = render_depth(world, CAMERA, T_wc)
    depth = degrade(clean, ids, 1, np.random.default_rng(0))
    path = tmp_path_factory.mktemp("bin") / "block.ply"
    block.export(path)
    T_cb = T_wc.inverse() @ T_wb
    frame = Frame(depth, CAMERA, T_wc, {"block": T_cb}, {"block": path}, source="synthetic bin")
    return frame, static, T_cb


def test_the_filter_finds_the_object_inside_the_bin_with_the_static_parts(bin_scene) -> None:
    from goalscene.perception.filter import ParticleFilterEstimator

    frame, static, T_cb = bin_scene
    est = ParticleFilterEstimator(particles=40, iterations=16)
    got = est.estimate(frame, ["block"], np.random.default_rng(1), static=static)
    err = np.linalg.norm(got.objects[0].T_camera_object.translation - T_cb.translation)
    assert err < 0.01
    pf = est.last_filter
    assert pf is not None and pf.static is not None and pf.static.has_parts
    # the bin's walls and floor are not foreground: what is left lies on the block
    d = np.linalg.norm(T_cb.inverse().apply(pf.foreground.points), axis=1)
    assert np.quantile(d, 0.95) < 0.06


def test_the_static_image_changes_the_score_of_a_pose_explaining_a_wall(bin_scene) -> None:
    """A block put where the bin's near wall is explains the wall's pixels when the wall is not
    drawn (the support behind it is), and explains nothing new when it is: only with the static
    parts does the true pose beat it by the whole block's pixels (at the occlusion cost of each)."""
    from goalscene.perception.filter.scoring import RenderScorer
    from goalscene.perception.frames import load_meshes

    frame, static, T_cb = bin_scene
    names = ["block"]
    meshes = load_meshes(frame, names)
    lib = ModelLibrary.from_trimesh(meshes)
    plane = fit_support_plane(frame.depth, frame.intrinsics, np.random.default_rng(0))
    T_wall = frame.T_world_camera.inverse() @ Pose.from_xyz_rpy(np.array([0.51, 0.12, 0.8]))  # on the -x wall
    T = np.stack([T_cb.matrix, T_wall.matrix])[:, None]
    plain = RenderScorer(lib, names, frame, plane, 2, 0.5)(T)
    static_scene = make_static_scene(
        static, frame.T_world_camera, observed_extent(frame.depth, frame.intrinsics, plane)
    )
    with_static = RenderScorer(lib, names, frame, plane, 2, 0.5, static=static_scene)(T)
    assert with_static[0] > with_static[1]
    # pixel-equivalents: undrawn, each wall pixel the block explains saves the occlusion cost (the
    # wall stands in front of the support), 0.25 of a pixel; drawn, it saves nothing
    assert (with_static[0] - with_static[1]) > (plain[0] - plain[1]) + 5
    assert not np.allclose(with_static, plain)


def test_static_parts_reach_only_the_plugins_that_use_them(bin_scene) -> None:
    from goalscene.perception.plugin import GroundTruthEstimator

    frame, static, T_cb = bin_scene
    gt = GroundTruthEstimator().estimate(frame, ["block"], np.random.default_rng(0), static=static)
    np.testing.assert_allclose(gt.objects[0].T_camera_object.matrix, T_cb.matrix)
    blind = Frame(frame.depth, frame.intrinsics, None, {}, dict(frame.model_paths))
    from goalscene.perception.filter import ParticleFilterEstimator

    with pytest.raises(ObservationError, match="T_world_camera"):
        ParticleFilterEstimator(particles=4, iterations=1).estimate(
            blind, ["block"], np.random.default_rng(0), static=static
        )


def test_the_belief_tracker_hands_its_static_parts_to_the_estimator(bin_scene) -> None:
    """A first view (no prior) goes to the estimator with the tracker's static parts."""
    from goalscene.domain.types import ObjectEstimate, SceneEstimate
    from goalscene.execution.tracking import BeliefTracker
    from goalscene.perception.plugin import PoseEstimator

    class Recording(PoseEstimator):
        needs_models = False

        def __init__(self) -> None:
            self.seen: list = []

        def _estimate(self, frame, names, rng, progress):
            self.seen.append(None)
            return self.answer(frame, names)

        def _estimate_static(self, frame, names, rng, progress, static):
            self.seen.append(static)
            return self.answer(frame, names)

        def answer(self, frame, names):
            T = frame.ground_truth["block"]
            obj = ObjectEstimate("block", T, frame.T_world_camera @ T, 0.0, 0.0)
            return SceneEstimate((obj,), frame.T_world_camera, 0.0)

    frame, static, _ = bin_scene
    est = Recording()
    geometry = Geometry(ShapeKind.BOX, (0.05, 0.05, 0.05))
    BeliefTracker(est, static, {"block": geometry}).estimate(frame, ["block"], np.random.default_rng(0))
    assert est.seen == [static]


def test_no_foreground_beside_the_static_parts_is_one_observation_error(bin_scene) -> None:
    """With the only object declared a static part too, every point above the plane is a static
    part's: an ObservationError that says so (not 'no points above the plane')."""
    from goalscene.perception.filter.foreground import find_foreground

    frame, static, T_cb = bin_scene
    block = SceneObject(
        "block", ObjectRole.MOVABLE, Geometry(ShapeKind.BOX, (0.05, 0.05, 0.05)), frame.T_world_camera @ T_cb
    )
    plane = fit_support_plane(frame.depth, frame.intrinsics, np.random.default_rng(0))
    everything = make_static_scene(Scene((*static.objects, block)), frame.T_world_camera)
    assert (
        len(
            find_foreground(
                frame, plane, 0.05, 0.01, 0.01, 0.01, static=make_static_scene(static, frame.T_world_camera)
            ).points
        )
        >= 10
    )
    with pytest.raises(ObservationError, match="but the known static parts'"):
        find_foreground(frame, plane, 0.05, 0.01, 0.01, 0.01, static=everything)


def test_a_support_plane_out_of_view_is_one_observation_error(bin_scene) -> None:
    """A plane no pixel lies on (here the fitted one moved 1 m away) is an ObservationError, not an
    IndexError from the empty set of its inliers."""
    from goalscene.perception.filter.foreground import find_foreground

    frame, _, _ = bin_scene
    fit = fit_support_plane(frame.depth, frame.intrinsics, np.random.default_rng(0))
    away = SupportPlane(fit.normal, fit.offset + 1.0, fit.inlier_fraction, fit.T_camera_support)
    with pytest.raises(ObservationError, match="support plane"):
        find_foreground(frame, away, 0.05, 0.01, 0.01, 0.01)
