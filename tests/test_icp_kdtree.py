"""The CPU ICP backend (perception.icp_kdtree: model-frame KD-trees, objects that stay searched once
per call) against the per-scene definition `icp_reference`: the same poses to 1e-9 m and 1e-7 rad
on seeded scenes, near the truth and in the multi-start's rough orientations (where the nearest
sample often faces away, so every fallback of the search runs)."""

import numpy as np
import pytest
from helpers import ICP_MODELS as MODELS
from helpers import surface_samples as _samples

from bench.icp import perturb as _near  # B copies, each object 1 cm and 5 degrees off
from bench.icp import rough as _rough  # B copies, one object per scene turned at random
from goalscene.domain.rotations import exp_so3
from goalscene.perception import icp_kdtree
from goalscene.perception.icp import SceneICP, icp_reference


@pytest.fixture(scope="module")
def scene():
    """Three models side by side (the middle one 9 cm from each neighbour, so their reaches
    overlap), their true poses (3, 4, 4) and the camera-facing points of the posed surfaces."""
    rng = np.random.default_rng(11)
    pts, nrm, radii, obs = [], [], [], []
    T = np.tile(np.eye(4), (3, 1, 1))
    for k, mesh in enumerate(MODELS):
        p, n = _samples(mesh, 400, seed=20 + k)
        pts.append(p), nrm.append(n)
        radii.append(float(np.linalg.norm(mesh.vertices, axis=1).max()))
        T[k, :3, :3] = exp_so3(rng.normal(size=3))
        T[k, :3, 3] = [(k - 1) * 0.09, 0.01 * rng.normal(), 0.7]
        q, qn = _samples(mesh, 500, seed=30 + k)
        x, xn = q @ T[k, :3, :3].T + T[k, :3, 3], qn @ T[k, :3, :3].T
        obs.append(x[np.einsum("ij,ij->i", x, xn) < 0])
    obs = np.concatenate(obs)
    return pts, nrm, radii, obs + 0.001 * rng.normal(size=obs.shape), T


def _reference(scene, T0, iterations, mask=None):
    pts, nrm, radii, obs, _ = scene
    if mask is None:
        return icp_reference(pts, nrm, radii, obs, T0, iterations=iterations)
    return np.stack(
        [
            icp_reference(pts, nrm, radii, obs, T0[b], iterations=iterations, movable=np.flatnonzero(mask[b]))
            for b in range(len(T0))
        ]
    )


def _assert_same(out, ref, T0):
    assert np.linalg.norm(ref[..., :3, 3] - T0[..., :3, 3], axis=-1).max() > 0.003  # the reference moved
    dt = np.linalg.norm(out[..., :3, 3] - ref[..., :3, 3], axis=-1)
    dR = np.abs(out[..., :3, :3] - ref[..., :3, :3])
    assert dt.max() < 1e-9 and dR.max() < 1e-7


def test_near_the_truth_all_movable(scene):
    pts, nrm, radii, obs, T = scene
    T0 = _near(T, np.random.default_rng(0), 4)
    out = SceneICP(pts, nrm, radii, obs, device="cpu", backend="kdtree")(T0, iterations=20)
    _assert_same(out, _reference(scene, T0, 20), T0)


@pytest.mark.parametrize("brute_force", [20000, 0])
def test_rough_fits_of_one_object(scene, brute_force, monkeypatch):
    """One movable object per scene in random orientations; the facing samples of a pose searched
    by brute force (the default for few queries) or by a KD-tree of them (brute_force 0)."""
    monkeypatch.setattr(icp_kdtree, "BRUTE_FORCE", brute_force)
    pts, nrm, radii, obs, T = scene
    T0, mask = _rough(T, np.random.default_rng(1), 12)
    calls = []
    search = icp_kdtree.KDTreeICP._nearest_facing

    def counted(self, k, q, u, group, dmax, workers):
        d, j = self._query(k, q, 1, dmax, workers)
        calls.append(int((np.isfinite(d) & ~self._facing(k, np.where(np.isfinite(d), j, -1), u)).sum()))
        return search(self, k, q, u, group, dmax, workers)

    monkeypatch.setattr(icp_kdtree.KDTreeICP, "_nearest_facing", counted)
    out = SceneICP(pts, nrm, radii, obs, device="cpu", backend="kdtree")(T0, iterations=10, movable=mask)
    assert sum(calls) > 100  # many nearest samples faced away: the fallbacks ran
    _assert_same(out, _reference(scene, T0, 10, mask), T0)
    np.testing.assert_array_equal(out[~mask], T0[~mask])


def test_parked_and_unmovable_objects(scene):
    """An object parked 50 m away and a scene with nothing movable stay exactly; the others match."""
    pts, nrm, radii, obs, T = scene
    T0 = _near(T, np.random.default_rng(2), 3)
    T0[1, 2, 0, 3] += 50.0
    mask = np.array([[True, True, False], [True, False, False], [False, False, False]])
    out = SceneICP(pts, nrm, radii, obs, device="cpu", backend="kdtree")(T0, iterations=10, movable=mask)
    np.testing.assert_array_equal(out[~mask], T0[~mask])
    _assert_same(out[:2], _reference(scene, T0, 10, mask)[:2], T0[:2])


def test_workers_give_the_same_answer(scene, monkeypatch):
    monkeypatch.setattr(icp_kdtree, "PARALLEL_QUERIES", 1)  # every query threaded
    pts, nrm, radii, obs, T = scene
    T0 = _near(T, np.random.default_rng(3), 2)
    one = SceneICP(pts, nrm, radii, obs, backend="kdtree", workers=1)(T0, iterations=10)
    every = SceneICP(pts, nrm, radii, obs, backend="kdtree", workers=-1)(T0, iterations=10)
    np.testing.assert_array_equal(one, every)


def test_scene_spans_are_runs_of_whole_scenes(monkeypatch):
    monkeypatch.setattr(icp_kdtree, "MIN_SPAN", 3)
    pb = np.repeat(np.arange(6), [5, 1, 4, 4, 2, 3])  # 19 pairs of 6 scenes
    for threads in (1, 2, 3, 4, 8):
        spans = icp_kdtree.scene_spans(pb, threads)
        assert spans[0][0] == 0 and spans[-1][1] == len(pb) and len(spans) <= threads
        assert all(a < b == c for (a, b), (c, _) in zip(spans, spans[1:] + [(spans[-1][1], 0)]))
        assert all(a == 0 or pb[a - 1] != pb[a] for a, _ in spans)  # no scene split between two runs
    assert icp_kdtree.scene_spans(pb, 2) == [(0, 6), (6, 19)]  # the cut at pair 9 moves back to its scene's start
    assert icp_kdtree.scene_spans(pb, 4) == [(0, 6), (6, 14), (14, 19)]  # two cuts in scene 0 and 2: one each
    assert icp_kdtree.scene_spans(pb[:5], 4) == [(0, 5)]  # one scene: one run
    assert icp_kdtree.scene_spans(pb, 8) == icp_kdtree.scene_spans(pb, 6)  # at most n // MIN_SPAN runs
    assert icp_kdtree.scene_spans(np.zeros(0, int), 4) == []


def test_threads_give_the_same_answer_bit_for_bit(scene, monkeypatch):
    """The pairs split over threads in runs of whole scenes (every fallback of the search runs in
    the rough fits): the same poses as one thread, to the last bit."""
    monkeypatch.setattr(icp_kdtree, "MIN_SPAN", 1)
    pts, nrm, radii, obs, T = scene
    T0, mask = _rough(T, np.random.default_rng(4), 9)
    runs = []
    split = icp_kdtree.scene_spans

    def spans(pb, threads):
        runs.append(len(split(pb, threads)))
        return split(pb, threads)

    monkeypatch.setattr(icp_kdtree, "scene_spans", spans)
    one = icp_kdtree.KDTreeICP(pts, nrm, radii, obs, threads=1)(T0.copy(), 10, 0.02, mask)
    three = icp_kdtree.KDTreeICP(pts, nrm, radii, obs, threads=3)(T0.copy(), 10, 0.02, mask)
    assert max(runs) == 3  # the search did go over three threads
    np.testing.assert_array_equal(one, three)
