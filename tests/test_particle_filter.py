"""The scene particle filter: its pieces against references, its search with a scorer we can
compute by hand, and its convergence on a small synthetic scene with the Warp CPU likelihood."""

import numpy as np
import pytest
import trimesh
from helpers import YCBV_FRAME, pose_cost
from scipy.spatial.transform import Rotation

from goalscene.domain.rotations import exp_so3, random_rotations, rotation_angle
from goalscene.perception.filter import FilterParams, Hypothesis, ParticleFilter, ParticleFilterEstimator, moves
from goalscene.perception.filter.annealing import annealed_lambda, beam_select, groups
from goalscene.perception.filter.filter import Job
from goalscene.perception.filter.foreground import (
    farthest_points,
    nearest_surface,
    start_points,
    unexplained_clusters,
)
from goalscene.perception.filter.scoring import downsample_depth
from goalscene.perception.filter.shapes import ShapePrior
from goalscene.perception.frames import load_meshes
from goalscene.perception.metrics import add_s, model_points
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame

SMALL = PRIMESENSE.scaled(0.5)

YCBV = str(YCBV_FRAME)


def test_exp_so3_matches_scipy():
    w = np.random.default_rng(0).normal(size=(50, 3))
    w[0] = 0.0
    assert np.allclose(exp_so3(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-12)


def test_random_rotations_are_uniform_rotations():
    R = random_rotations(20000, np.random.default_rng(1))
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)
    # Haar measure: E[R] = 0 and the angle density is (1 - cos t) / pi, mean pi/2 + 2/pi
    assert np.abs(R.mean(axis=0)).max() < 0.02
    ang = rotation_angle(R, np.eye(3)[None])
    assert abs(ang.mean() - (np.pi / 2 + 2 / np.pi)) < 0.02


def test_shape_prior_signed_distance_of_a_box():
    box = trimesh.creation.box(extents=[0.1, 0.06, 0.04])
    prior = ShapePrior(box, np.random.default_rng(0))
    d = prior.signed_distance(np.array([[0.0, 0, 0], [0.04, 0, 0], [0.0, 0, 0.026], [0.3, 0, 0]]))
    # centre: 2 cm inside (half the smallest extent); 1 cm inside the x face; 6 mm above the top
    assert -0.025 < d[0] < -0.015 and -0.015 < d[1] < -0.005 and 0.0 < d[2] < 0.011 and d[3] > 0
    assert np.isclose(prior.radius, np.linalg.norm([0.05, 0.03, 0.02]))


def test_shape_prior_hull_heights_match_turning_every_vertex():
    prior = ShapePrior(trimesh.creation.cylinder(0.03, 0.1), np.random.default_rng(0))
    R = random_rotations(7, np.random.default_rng(1))
    up = np.array([0.2, -0.9, 0.3]) / np.linalg.norm([0.2, -0.9, 0.3])
    np.testing.assert_allclose(prior.heights(R, up), np.einsum("nij,hj->nhi", R, prior.hull) @ up, atol=1e-12)


def test_nearest_surface_matches_a_brute_force_search(scene):
    """Per foreground cell, the nearest surface sample over the given objects (their model-frame
    trees) and its owner, against all distances computed; beyond the bound: inf and -1."""
    f, names, meshes = scene
    pf = ParticleFilter(
        meshes,
        names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1),
        scorer=lambda T: np.zeros(len(T)),
    )
    T = np.stack([f.ground_truth[n].matrix for n in names])
    T[1, :3, 3] += [0.01, -0.005, 0.0]
    surf = [q.points @ T[k, :3, :3].T + T[k, :3, 3] for k, q in enumerate(pf.priors)]
    cells = pf.foreground.cells
    dist = np.stack([np.linalg.norm(cells[:, None] - x[None], axis=2).min(axis=1) for x in surf])
    for objects, bound in (([0, 1], np.inf), ([1], np.inf), ([0, 1], 0.01)):
        d, owner = nearest_surface(cells, pf.priors, T, objects, bound)
        want = dist[objects].min(axis=0)
        within = want < bound
        np.testing.assert_allclose(d[within], want[within], atol=1e-9)
        assert np.all(np.isinf(d[~within])) and np.all(owner[~within] == -1)
        np.testing.assert_array_equal(owner[within], np.asarray(objects)[dist[objects].argmin(axis=0)][within])
    assert 0 < np.isfinite(nearest_surface(cells, pf.priors, T, [0, 1], 0.01)[0]).sum() < len(cells)


def test_downsample_depth_takes_the_median_of_valid_readings():
    d = np.zeros((4, 4), np.float32)
    d[:2, :2] = [[1.0, 2.0], [0.0, 6.0]]
    out, f = downsample_depth(d, 0.5)
    assert f == 0.5 and out[0, 0] == 2.0 and out[1, 1] == 0.0


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    # a box and a cylinder side by side (stacks are harder at this budget: see bench/NOTES.md)
    f = synthetic_frame(np.random.default_rng(6), tmp_path_factory.mktemp("pf"), n_objects=2, intrinsics=SMALL)
    names = list(f.ground_truth)
    return f, names, load_meshes(f, names)


def _hand_scored(scene, seed: int, particles: int):
    """The scene's ground truth gt (K, 4, 4), the hand-computed scorer toward it, and a filter
    (`particles`, one iteration, generator `seed`) that scores with it."""
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    score = pose_cost(gt)
    pf = ParticleFilter(
        meshes, names, f, np.random.default_rng(seed), FilterParams(particles=particles, iterations=1), scorer=score
    )
    return gt, score, pf


def test_search_converges_with_a_scorer_computed_by_hand(scene):
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    params = FilterParams(particles=80, iterations=120, refine_top=0, swaps=False)
    pf = ParticleFilter(meshes, names, f, np.random.default_rng(0), params, scorer=pose_cost(gt))
    res = pf.run()
    assert len(res.trace) == 120 and np.all(np.diff(res.trace) >= 0)  # the best never gets worse
    for k in range(2):
        assert np.linalg.norm(res.T_camera_objects[k, :3, 3] - gt[k, :3, 3]) < 0.004
        assert rotation_angle(res.T_camera_objects[k, :3, :3], gt[k, :3, :3]) < np.radians(6)


def test_constraints_reject_sinking_hiding_and_interpenetration(scene):
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    pf = ParticleFilter(
        meshes,
        names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1),
        scorer=lambda T: np.zeros(len(T)),
    )
    assert pf.violation(gt[None])[0] == 0.0
    sunk, merged, away = gt.copy(), gt.copy(), gt.copy()
    sunk[0, :3, 3] -= 0.03 * pf.plane.normal  # 3 cm into the table
    merged[1, :3, 3] = merged[0, :3, 3]  # both objects in the same place
    away[0, :3, 3] = [5.0, 0.0, 0.6]  # out of view
    v = pf.violation(np.stack([sunk, merged, away]))
    assert np.all(v > 0)


def test_icp_recovers_a_perturbed_mug(tmp_path):
    """Multi-object ICP from 6 mm / 3.5 degrees off: the mug (curved, well constrained) comes back
    to within 3 mm ADD-S; its box neighbour (planar faces may slide) gets no worse."""
    ycb = load_meshes(__import__("goalscene.perception.frames", fromlist=["read_frame"]).read_frame(YCBV), ["025_mug"])
    f = synthetic_frame(np.random.default_rng(4), tmp_path, ycb_meshes=ycb, n_objects=2, intrinsics=SMALL)
    names = list(f.ground_truth)
    meshes = load_meshes(f, names)
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    pf = ParticleFilter(
        meshes,
        names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1),
        scorer=lambda T: np.zeros(len(T)),
    )
    rng = np.random.default_rng(2)
    start = gt.copy()
    for k in range(2):
        start[k, :3, :3] = exp_so3(rng.normal(size=3) * 0.06) @ gt[k, :3, :3]
        start[k, :3, 3] += rng.normal(size=3) * 0.006
    out = pf.icp(start)
    for k, n in enumerate(names):
        pts = model_points(meshes[n])
        before, after = add_s(start[k], gt[k], pts), add_s(out[k], gt[k], pts)
        if n == "025_mug":
            assert after < 0.003 and after < 0.5 * before
        else:
            assert after < before + 0.001


def test_converges_on_a_small_synthetic_scene_with_the_warp_likelihood(scene):
    """End to end on the CPU: 2 objects in contact, 320x240, 120 particles, 90 iterations."""
    f, names, meshes = scene
    est = ParticleFilterEstimator(particles=120, iterations=90)
    out = est.estimate(f, names, np.random.default_rng(0))
    for n in names:
        assert add_s(out.get(n).T_camera_object, f.ground_truth[n], model_points(meshes[n])) < 0.01
        assert out.get(n).T_world_object.isclose(f.T_world_camera @ out.get(n).T_camera_object)
    assert out.score == max(out.trace) and out.estimator == "particle-filter"
    assert all(o.spread_translation >= 0 for o in out.objects)


def test_assignment_exchange_moves_a_misplaced_object_back_to_its_points(scene):
    """Object 0 put 15 cm away from where its points are: the points it should explain form an
    unexplained cluster (none at the ground truth), and the exchange re-seeds it there."""
    _, names, meshes = scene
    gt, score, pf = _hand_scored(scene, 0, 200)
    assert unexplained_clusters(pf.foreground, pf.priors, gt, pf.params.cluster_radius) == []
    wrong = gt.copy()
    wrong[0, :3, 3] += (
        0.15 * np.cross(pf.plane.normal, [1.0, 0.0, 0.0]) / np.linalg.norm(np.cross(pf.plane.normal, [1.0, 0.0, 0.0]))
    )
    clusters = unexplained_clusters(pf.foreground, pf.priors, wrong, pf.params.cluster_radius)
    assert clusters and np.linalg.norm(clusters[0].mean(axis=0) - gt[0, :3, 3]) < meshes[names[0]].scale
    best = moves.exchange(pf, Hypothesis(wrong, score(wrong[None])[0]))
    assert best.score > float(score(wrong[None])[0])
    assert np.linalg.norm(best.poses[0, :3, 3] - gt[0, :3, 3]) < 0.015
    # the well-placed object stays (the joint ICP may nudge it)
    assert np.linalg.norm(best.poses[1, :3, 3] - gt[1, :3, 3]) < 0.005
    assert rotation_angle(best.poses[1, :3, :3], gt[1, :3, :3]) < np.radians(3)


def test_swap_moves_two_objects_back_to_each_others_places(scene):
    """Objects 0 and 1 at each other's places (orientations kept): the pair swap puts both back
    (within 2 cm of the truth, from 5 cm or more; the hand-made scorer weighs the rotation too,
    so a canonical pose over the other's points with the right face down may win 1.5 cm off, and
    the ICP's 10 iterations then pull on the real points), and a scene that is right stays as it is."""
    gt, score, pf = _hand_scored(scene, 2, 200)
    swapped = gt.copy()
    swapped[0, :3, 3], swapped[1, :3, 3] = gt[1, :3, 3], gt[0, :3, 3]
    assert min(np.linalg.norm(swapped[k, :3, 3] - gt[k, :3, 3]) for k in (0, 1)) > 0.05
    best = moves.swaps(pf, Hypothesis(swapped, score(swapped[None])[0]))
    assert best.score > float(score(swapped[None])[0])
    for k in (0, 1):
        assert np.linalg.norm(best.poses[k, :3, 3] - gt[k, :3, 3]) < 0.02
    right = moves.swaps(pf, Hypothesis(gt, score(gt[None])[0]))
    np.testing.assert_array_equal(right.poses, gt)


def test_farthest_points_are_spaced_and_cover_the_points():
    pts = np.random.default_rng(0).uniform(0, 0.3, size=(500, 3))
    idx = farthest_points(pts, 0.05, 10_000)
    chosen = pts[idx]
    gaps = np.linalg.norm(chosen[:, None] - chosen[None], axis=2)[np.triu_indices(len(idx), 1)]
    assert np.all(gaps > 0.05)
    assert np.linalg.norm(pts[:, None] - chosen[None], axis=2).min(axis=1).max() <= 0.05  # none left uncovered
    assert len(farthest_points(pts, 0.05, 3)) == 3 and farthest_points(pts, 1.0, 10) == idx[:1]


def test_start_points_are_places_on_every_object(scene):
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    pf = ParticleFilter(
        meshes,
        names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1),
        scorer=lambda T: np.zeros(len(T)),
    )
    cells = {tuple(c) for c in np.round(pf.foreground.cells, 9)}
    for k in range(2):
        r = pf.priors[k].radius
        starts = start_points(pf.foreground, r, None)
        assert 1 <= len(starts) <= 8
        for c in starts:  # foreground cells, within one object radius of one another
            assert {tuple(x) for x in np.round(c, 9)} <= cells
            assert np.linalg.norm(c[:, None] - c[None], axis=2).max() < 2 * r
        centres = np.array([c.mean(axis=0) for c in starts])
        for j in range(2):  # some place lies on every object
            assert np.min(np.linalg.norm(centres - gt[j, :3, 3], axis=1)) < pf.priors[j].radius + r


def test_the_multi_start_fits_at_as_many_places_as_the_params_say(scene):
    """`start_places` bounds the places an object is fitted at (each gives 6 x `start_yaws`
    canonical poses, twice that where it is stacked); the defaults: 16 half a radius apart."""
    f, names, meshes = scene
    assert FilterParams().start_places == 16 and FilterParams().start_radius == 0.5
    fits = {}
    for n in (1, 16):
        params = FilterParams(particles=4, iterations=1, start_places=n, start_yaws=1)
        pf = ParticleFilter(meshes, names, f, np.random.default_rng(0), params, scorer=lambda T: np.zeros(len(T)))
        empty = pf.parked_scene()
        fits[n] = len(pf.multistarts([Job(0, empty, 0, [])])[0].scores)  # no rough draws: the fits alone
    assert 6 <= fits[1] <= 12 < fits[16]
    # places farther apart: fewer of them fit on the same points (start_radius reaches start_points)
    params = FilterParams(particles=4, iterations=1, start_places=16, start_yaws=1, start_radius=2.0)
    pf = ParticleFilter(meshes, names, f, np.random.default_rng(0), params, scorer=lambda T: np.zeros(len(T)))
    assert len(pf.multistarts([Job(0, pf.parked_scene(), 0, [])])[0].scores) < fits[16]
    with pytest.raises(ValueError, match="start_places"):
        FilterParams(start_places=0)
    with pytest.raises(ValueError, match="start_radius"):
        FilterParams(start_radius=0.0)


def test_canonical_poses_rest_on_the_plane_or_on_what_is_under_them(scene):
    f, names, meshes = scene
    pf = ParticleFilter(
        meshes,
        names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1),
        scorer=lambda T: np.zeros(len(T)),
    )
    prior = pf.priors[0]
    low_cells = start_points(pf.foreground, prior.radius, None)[0]
    low_cells = low_cells - pf.plane.normal * (pf.plane.height(low_cells).max() - 0.01)  # at most 1 cm high
    T = pf.proposals.canonical(0, low_cells, yaws=3)
    assert T.shape == (18, 4, 4)
    assert np.allclose(np.einsum("nij,nkj->nik", T[:, :3, :3], T[:, :3, :3]), np.eye(3), atol=1e-9)
    heights = np.array([pf.plane.height(prior.hull @ t[:3, :3].T + t[:3, 3]) for t in T])
    assert np.allclose(heights.min(axis=1), 0.0, atol=1e-6)  # resting on the table
    assert len({tuple(np.round(t[:3, :3], 6).ravel()) for t in T}) == 18  # all different
    high_cells = low_cells + pf.plane.normal * 0.30  # a 31 cm high place: a stack
    T = pf.proposals.canonical(0, high_cells)
    heights = np.array([pf.plane.height(prior.hull @ t[:3, :3].T + t[:3, 3]) for t in T])
    assert len(T) == 24  # every orientation twice: under the stack's top, and on the table
    assert np.allclose(heights[:12].min(axis=1), 0.0, atol=1e-6)
    assert np.allclose(heights[12:].max(axis=1), 0.31, atol=1e-6)  # its top at the place's top


def test_multistart_fits_an_object_at_its_own_points(scene):
    """With object 1 in place and object 0 away, the multi-start candidates (rough draws plus
    ICP-fitted canonical poses) hold a pose of object 0 within 1.5 cm of its ground truth (ADD-S;
    the anneal that follows refines it)."""
    _, names, meshes = scene
    gt, score, pf = _hand_scored(scene, 1, 20)
    T = gt.copy()
    T[0, 0, 3] += 50.0
    cand, lw, weights = pf.multistarts([Job(0, T, None, [])])[0]
    assert weights is None  # nothing placed: uniform proposal weights
    assert cand.shape[1:] == (2, 4, 4) and len(cand) == len(lw) > 4 * 20
    assert np.all(cand[:, 1] == gt[1])  # the placed object does not move
    best = cand[int(np.argmax(lw))]
    assert add_s(best[0], gt[0], model_points(meshes[names[0]])) < 0.015


def test_batched_multistarts_equal_one_by_one(scene):
    """Jobs for different objects and scenes, batched (one scoring call, one ICP call per object),
    give exactly the candidates and scores of the same jobs run one by one from the same seed;
    each job's proposal weights come from its own placed objects."""
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    params = FilterParams(particles=12, iterations=1)
    away = [gt.copy(), gt.copy(), gt.copy()]
    away[0][0, 0, 3] += 50.0
    away[1][1, 0, 3] += 50.0
    away[2][0, 0, 3] += 50.0
    away[2][0, 1, 3] += 0.02
    jobs = [(0, away[0], 30, [1]), (1, away[1], None, [0]), (0, away[2], 30, [])]
    pf = ParticleFilter(meshes, names, f, np.random.default_rng(5), params, scorer=pose_cost(gt))
    batched = pf.multistarts([Job(*job) for job in jobs])
    pf = ParticleFilter(meshes, names, f, np.random.default_rng(5), params, scorer=pose_cost(gt))
    for job, (cand, lw, weights) in zip(jobs, batched):
        want = pf.multistarts([Job(*job)])[0]
        np.testing.assert_array_equal(cand, want.scenes)
        np.testing.assert_array_equal(lw, want.scores)
        assert (weights is None) == (not job[3])
        if weights is not None:
            np.testing.assert_array_equal(weights, want.weights)
    assert len(batched[1][0]) > 4 * 12 and len(batched[0][0]) > 30  # the default draws, and fits beyond the draws


def test_annealed_lambda_leaves_the_target_effective_sample_size(scene):
    """lambda_r against the definition: the ESS at lambda is >= the target, at 1 % more it is not
    (or lambda is at the top of its range); -inf scores carry no weight."""
    from goalscene.perception.resampling import effective_sample_size, normalized_weights

    rng = np.random.default_rng(3)
    for target in (0.5, 0.2, 0.1):
        lw = rng.normal(size=300) * rng.uniform(1, 500)
        lw[rng.random(300) < 0.2] = -np.inf
        lam = annealed_lambda(lw, target)
        assert effective_sample_size(normalized_weights(lam * lw)) >= target * len(lw) - 1e-9
        assert effective_sample_size(normalized_weights(1.01 * lam * lw)) < target * len(lw)
    assert annealed_lambda(np.full(10, -np.inf), 0.5) == 1.0 and annealed_lambda(np.zeros(10), 0.5) == 1.0


def test_shape_priors_are_a_function_of_the_mesh_and_kept_per_model():
    box = trimesh.creation.box((0.1, 0.06, 0.04))
    a, b = ShapePrior.of(box), ShapePrior.of(trimesh.creation.box((0.1, 0.06, 0.04)))
    assert a is b  # same content: built once
    fresh = ShapePrior(box)
    assert np.array_equal(fresh.points, a.points) and np.array_equal(fresh.probe, a.probe)
    assert ShapePrior.of(trimesh.creation.box((0.1, 0.06, 0.05))) is not a


def test_leave_out_replacement_puts_misplaced_objects_back(scene):
    """One object 6 cm off and turned (leave-one-out), then both (leave-two-out) come back to
    their points; a move is only kept if the scene scores better."""
    _, names, meshes = scene
    gt, score, pf = _hand_scored(scene, 0, 40)
    side = np.cross(pf.plane.normal, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    turn = exp_so3(pf.plane.normal[None] * np.pi / 2)[0]
    wrong = gt.copy()
    wrong[0, :3, 3] += 0.06 * side
    wrong[0, :3, :3] = turn @ wrong[0, :3, :3]
    best = moves.replace(pf, Hypothesis(wrong, score(wrong[None])[0]))
    assert add_s(best.poses[0], gt[0], model_points(meshes[names[0]])) < 0.015
    assert np.array_equal(best.poses[1], gt[1]) or add_s(best.poses[1], gt[1], model_points(meshes[names[1]])) < 0.005
    both = best.poses.copy()
    both[:, :3, 3] += 0.03 * side
    before = float(score(both[None])[0])
    best = moves.replace(pf, Hypothesis(both, before), pairs=True)
    assert best.score > before
    for k, n in enumerate(names):
        assert add_s(best.poses[k], gt[k], model_points(meshes[n])) < 0.015
    truth = Hypothesis(gt, score(gt[None])[0])
    assert moves.replace(pf, truth) is truth  # nothing scores better than the truth: nothing changes


def test_beam_keeps_the_best_distinct_scenes_each_with_a_population_near_it():
    rng = np.random.default_rng(1)
    resample = np.random.default_rng(0)
    places = np.array([[0.0, 0.0, 0.8], [0.05, 0.0, 0.8], [0.0, 0.05, 0.8], [0.1, 0.1, 0.8]])
    cand = np.tile(np.eye(4), (200, 2, 1, 1))
    which = rng.integers(4, size=200)
    cand[:, 0, :3, 3] = places[which] + rng.normal(size=(200, 3)) * 0.002  # 4 tight clusters
    cand[:, 1, :3, 3] = [0.2, 0.0, 0.8]  # the placed object, the same everywhere
    lw = -10.0 * which + rng.normal(size=200) * 0.1  # cluster 0 best, then 1, 2, 3
    lw[:5] = -np.inf
    parent = rng.integers(3, size=200)
    bests, T, sc, src = beam_select(cand, lw, parent, [0, 1], [12, 11, 11], resample, 0.5)
    assert len(bests) == 3 and len(T) == len(sc) == 34
    for g, (b, sl) in enumerate(zip(bests, groups(34, 3))):
        c = int(np.argmax(np.where(which == g, lw, -np.inf)))  # the best member of cluster g
        assert np.array_equal(b.poses, cand[c]) and b.score == lw[c] and src[g] == parent[c]
        assert np.array_equal(T[sl.start], cand[c])  # each population starts with its best
        assert np.all(np.linalg.norm(T[sl, 0, :3, 3] - places[g], axis=1) < 0.02) and np.all(np.isfinite(sc[sl]))
    # two distinct hypotheses for three populations: two populations, split as the filter splits them
    two = np.flatnonzero(which <= 1)
    bests, T, sc, _ = beam_select(cand[two], lw[two], parent[two], [0, 1], [12, 11, 11], resample, 0.5)
    assert len(bests) == 2 and len(T) == 34
    for g, sl in enumerate(groups(34, 2)):
        assert np.array_equal(T[sl.start], bests[g].poses)
        assert np.all(np.linalg.norm(T[sl, 0, :3, 3] - places[g], axis=1) < 0.02)
    one = np.repeat(cand[10:11], 50, axis=0)  # a single hypothesis: one population of all sizes
    bests, T, sc, _ = beam_select(one, np.zeros(50), np.zeros(50, int), [0, 1], [12, 11, 11], resample, 0.5)
    assert len(bests) == 1 and len(T) == 34
    assert [s.stop - s.start for s in groups(10, 3)] == [4, 3, 3] and groups(6, 1) == [slice(0, 6)]


def test_moves_are_kept_in_order_and_stop_at_one_that_moved_an_object(scene):
    """`moves.keep_first_better`: each better scene replaces the best in turn; after one that shifted an
    object by more than 1 cm from where the search began, the later ones (searched from the old
    scene) are not tested; a smaller change does not stop the testing."""
    gt, score, pf = _hand_scored(scene, 0, 4)
    base = gt.copy()
    base[0, :3, 3] += [0.03, 0.0, 0.0]
    near, exact, nudged = gt.copy(), gt.copy(), base.copy()
    near[0, :3, 3] += [0.005, 0.0, 0.0]  # object 0 2.5 cm from base, 5 mm from the truth
    nudged[1, :3, 3] += [0.002, 0.0, 0.0]
    still = np.zeros((2, len(gt)), dtype=bool)  # no ICP: the scenes are scored as they are
    start = Hypothesis(base, score(base[None])[0])
    best, stop = moves.keep_first_better(pf, start, base, np.stack([near, exact]), still)
    assert stop == 0
    np.testing.assert_array_equal(best.poses, near)  # exact, better still, was searched from base: stale
    better = base.copy()
    better[0, :3, 3] -= [0.005, 0.0, 0.0]  # 5 mm: a small change
    best, stop = moves.keep_first_better(pf, start, base, np.stack([better, exact]), still)
    assert stop == 1
    np.testing.assert_array_equal(best.poses, exact)
    truth = Hypothesis(gt, score(gt[None])[0])
    best, stop = moves.keep_first_better(pf, truth, base, np.stack([near, nudged]), still)
    assert stop is None and best is truth  # none better


def test_constraints_rank_an_all_infeasible_part_on_its_own(scene):
    """With parts, a part whose scenes are all infeasible is ranked by its violations (finite),
    while the infeasible scenes of a part with a feasible one get -inf."""
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    pf = ParticleFilter(
        meshes,
        names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1),
        scorer=lambda T: np.zeros(len(T)),
    )
    sunk = gt.copy()
    sunk[0, :3, 3] -= 0.03 * pf.plane.normal
    deeper = gt.copy()
    deeper[0, :3, 3] -= 0.05 * pf.plane.normal
    T = np.stack([gt, sunk, sunk, deeper])
    out = pf.constrained(T, np.zeros(4), [slice(0, 2), slice(2, 4)])
    assert out[0] == 0.0 and out[1] == -np.inf
    assert np.all(np.isfinite(out[2:])) and out[2] > out[3]
    assert np.all(np.isinf(pf.constrained(T, np.zeros(4))[1:]))  # one batch: a feasible scene exists


def test_a_hypothesis_is_a_frozen_copy_and_improves_only_on_a_higher_score():
    T = np.tile(np.eye(4), (2, 1, 1))
    h = Hypothesis(T, -3.0)
    T[0, 0, 3] = 1.0
    assert h.poses[0, 0, 3] == 0.0 and not h.poses.flags.writeable  # a copy, read-only
    with pytest.raises(ValueError):
        h.poses[0, 0, 3] = 1.0
    assert h.improved(T, -3.0) is h and h.improved(T, -4.0) is h
    better = h.improved(T, -2.5)
    assert better.score == -2.5 and better.poses[0, 0, 3] == 1.0
    assert Hypothesis(T, -np.inf).improved(T, -1e300).score == -1e300
