"""Batched scene ICP (perception.icp): both backends against the per-scene reference, and outcomes
on synthetic scenes whose observed points are sampled from the true poses."""

import numpy as np
import pytest
from helpers import ICP_MODELS as MODELS
from helpers import surface_samples as _samples

from goalscene.domain.rotations import exp_so3
from goalscene.perception.icp import SceneICP, icp_reference


def _scene(rng, K, n_model, n_obs, noise=0.0):
    """Models (points, normals, radii), true poses (K, 4, 4) side by side about 0.7 m in front of
    the camera, and the camera-facing points of the posed surfaces (the "observation")."""
    pts, nrm, radii = [], [], []
    T = np.tile(np.eye(4), (K, 1, 1))
    obs = []
    for k in range(K):
        p, n = _samples(MODELS[k], n_model, seed=10 + k)
        pts.append(p), nrm.append(n)
        radii.append(float(np.linalg.norm(MODELS[k].vertices, axis=1).max()))
        T[k, :3, :3] = exp_so3(rng.normal(size=3) * 1.5)
        T[k, :3, 3] = [(k - (K - 1) / 2) * 0.16, 0.02 * rng.normal(), 0.7]
        q, qn = _samples(MODELS[k], n_obs, seed=int(rng.integers(2**31)))
        x, xn = q @ T[k, :3, :3].T + T[k, :3, 3], qn @ T[k, :3, :3].T
        obs.append(x[np.einsum("ij,ij->i", x, xn) < 0])
    obs = np.concatenate(obs)
    obs = obs + noise * rng.normal(size=obs.shape)
    return pts, nrm, radii, obs, T


def _perturb(T, rng, B, trans=0.01, angle=np.pi / 36):  # 5 degrees
    """B copies of T (K, 4, 4), each object moved by `trans` [m] and turned by `angle` [rad] about
    its centre, in random directions."""
    K = len(T)
    out = np.repeat(T[None], B, axis=0)
    for b in range(B):
        for k in range(K):
            axis = rng.normal(size=3)
            d = rng.normal(size=3)
            out[b, k, :3, :3] = exp_so3(axis / np.linalg.norm(axis) * angle) @ T[k, :3, :3]
            out[b, k, :3, 3] += d / np.linalg.norm(d) * trans
    return out


def _errors(Ta, Tb):
    """Translation [m] and rotation [rad] differences, (..., K) each."""
    dt = np.linalg.norm(Ta[..., :3, 3] - Tb[..., :3, 3], axis=-1)
    c = (np.einsum("...ij,...ij->...", Ta[..., :3, :3], Tb[..., :3, :3]) - 1.0) / 2.0
    return dt, np.arccos(np.clip(c, -1.0, 1.0))


@pytest.fixture(scope="module")
def small():
    rng = np.random.default_rng(3)
    pts, nrm, radii, obs, T = _scene(rng, 3, n_model=300, n_obs=250, noise=0.001)
    T0 = _perturb(T, rng, 3)
    ref = icp_reference(pts, nrm, radii, obs, T0, iterations=10)
    return pts, nrm, radii, obs, T, T0, ref


@pytest.mark.parametrize("backend", ["warp", "kdtree"])
def test_matches_reference(small, backend):
    pts, nrm, radii, obs, T, T0, ref = small
    icp = SceneICP(pts, nrm, radii, obs, device="cpu", backend=backend)
    out = icp(T0, iterations=10)
    assert out.shape == T0.shape and out.dtype == np.float64
    moved, _ = _errors(ref, T0)
    assert moved.max() > 0.003  # the reference did move the objects
    dt, dr = _errors(out, ref)
    assert dt.max() < 5e-4 and np.degrees(dr.max()) < 0.3
    np.testing.assert_allclose(out[:, :, 3], T0[:, :, 3])  # bottom rows untouched
    R = out[:, :, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)


def test_split_lanes_match_reference(small):
    """Several threads per observed point (atomic-min keys) and per (scene, object) sum (atomic
    adds), as on a GPU, give the reference's answer too."""
    pts, nrm, radii, obs, T, T0, ref = small
    out = SceneICP(pts, nrm, radii, obs, device="cpu", backend="warp", lanes=3, nearest_lanes=4)(T0, iterations=10)
    dt, dr = _errors(out, ref)
    assert dt.max() < 5e-4 and np.degrees(dr.max()) < 0.3


def test_single_scene_shape(small):
    pts, nrm, radii, obs, T, T0, ref = small
    icp = SceneICP(pts, nrm, radii, obs, device="cpu", backend="warp")
    one = icp(T0[1], iterations=10)
    assert one.shape == (3, 4, 4)
    dt, dr = _errors(one, ref[1])
    assert dt.max() < 5e-4 and np.degrees(dr.max()) < 0.3


@pytest.fixture(scope="module")
def dense():
    rng = np.random.default_rng(7)
    pts, nrm, radii, obs, T = _scene(rng, 3, n_model=1200, n_obs=2500)
    return pts, nrm, radii, obs, T, _perturb(T, rng, 2)


@pytest.mark.parametrize("backend", ["warp", "kdtree"])
def test_recovers_known_perturbation(dense, backend):
    pts, nrm, radii, obs, T, T0 = dense
    before_t, _ = _errors(T0, T)
    assert before_t.min() > 0.009
    out = SceneICP(pts, nrm, radii, obs, device="cpu", backend=backend)(T0, iterations=30)
    dt, dr = _errors(out, T)
    assert dt.max() < 1e-3
    boxes = [0, 2]  # full pose observable
    assert np.degrees(dr[:, boxes].max()) < 0.5
    axis = out[:, 1, :3, 2] @ T[1, :3, 2]  # the cylinder's axis (model z)
    assert np.degrees(np.arccos(np.clip(axis, -1, 1)).max()) < 0.5


@pytest.mark.parametrize("backend", ["warp", "kdtree"])
def test_unmovable_objects_stay(small, backend):
    pts, nrm, radii, obs, T, T0, ref = small
    out = SceneICP(pts, nrm, radii, obs, device="cpu", backend=backend)(T0, iterations=10, movable=[1])
    np.testing.assert_array_equal(out[:, [0, 2]], T0[:, [0, 2]])
    moved, _ = _errors(out[:, 1], T0[:, 1])
    assert moved.min() > 1e-3
    want = icp_reference(pts, nrm, radii, obs, T0, iterations=10, movable=[1])
    dt, dr = _errors(out, want)
    assert dt.max() < 5e-4 and np.degrees(dr.max()) < 0.3


@pytest.mark.parametrize("backend", ["warp", "kdtree"])
def test_scene_without_nearby_points_unchanged(small, backend):
    pts, nrm, radii, obs, T, T0, ref = small
    far = T0[:2].copy()
    far[1, :, :3, 3] += [0.0, 0.5, 0.0]  # scene 1: every object half a metre off its points
    out = SceneICP(pts, nrm, radii, obs, device="cpu", backend=backend)(far, iterations=10)
    np.testing.assert_array_equal(out[1], far[1])
    assert _errors(out[0], far[0])[0].max() > 1e-3  # scene 0 of the same batch did move
    # 9 observed points (< 10) near the objects: unchanged, as in the reference
    few = obs[np.argsort(np.linalg.norm(obs - T[0, :3, 3], axis=1))[:9]]
    out = SceneICP(pts, nrm, radii, few, device="cpu", backend=backend)(T0, iterations=10)
    np.testing.assert_array_equal(out, T0)
    np.testing.assert_array_equal(icp_reference(pts, nrm, radii, few, T0, iterations=10), T0)


def test_batch_larger_after_smaller(small):
    """Buffers grow: a batch of 3 after a batch of 1 gives the same answers as alone."""
    pts, nrm, radii, obs, T, T0, ref = small
    icp = SceneICP(pts, nrm, radii, obs, device="cpu", backend="warp")
    first = icp(T0[:1], iterations=10)
    both = icp(T0, iterations=10)
    np.testing.assert_allclose(both[:1], first, atol=1e-9)
    dt, _ = _errors(both, ref)
    assert dt.max() < 5e-4


def test_unknown_backend():
    from goalscene.domain.errors import UnknownChoiceError

    p, n = _samples(MODELS[0], 50, seed=0)
    with pytest.raises(UnknownChoiceError, match="kdtree"):
        SceneICP([p], [n], [0.1], p, backend="octree")


def _cuda_count() -> int:
    import warp as wp

    return wp.get_cuda_device_count()


@pytest.mark.skipif(_cuda_count() == 0, reason="no CUDA device")
@pytest.mark.parametrize("use_graph", [True, False])
def test_cuda_matches_reference(small, use_graph):
    """The default GPU path (CUDA graph replay included: a second call with another `movable`
    mask reuses the graph and must honour the new mask)."""
    pts, nrm, radii, obs, T, T0, ref = small
    icp = SceneICP(pts, nrm, radii, obs, device="cuda:0", use_graph=use_graph)
    assert icp.backend == "warp"
    out = icp(T0, iterations=10)
    dt, dr = _errors(out, ref)
    assert dt.max() < 5e-4 and np.degrees(dr.max()) < 0.3
    again = icp(T0, iterations=10, movable=[1])
    np.testing.assert_array_equal(again[:, [0, 2]], T0[:, [0, 2]])
    want = icp_reference(pts, nrm, radii, obs, T0, iterations=10, movable=[1])
    assert _errors(again, want)[0].max() < 5e-4
    # per-scene masks through the same (padded) graph, and a smaller batch after it
    mask = np.array([[True, False, False], [False, True, True], [False, False, False]])
    masked = icp(T0, iterations=10, movable=mask)
    for b in range(3):
        want = icp_reference(pts, nrm, radii, obs, T0[b], iterations=10, movable=list(np.flatnonzero(mask[b])))
        assert _errors(masked[b], want)[0].max() < 5e-4
        np.testing.assert_array_equal(masked[b, ~mask[b]], T0[b, ~mask[b]])
    assert _errors(icp(T0[:2], iterations=10)[:2], ref[:2])[0].max() < 5e-4


def test_padded_batches_give_the_unpadded_answers(small):
    """Padding a batch (as CUDA graphs do, here forced on the CPU) changes no scene's answer,
    whatever the batch sizes before it."""
    pts, nrm, radii, obs, T, T0, ref = small
    plain = SceneICP(pts, nrm, radii, obs, device="cpu", backend="warp", pad_batches=False)
    padded = SceneICP(pts, nrm, radii, obs, device="cpu", backend="warp", pad_batches=True)
    for B in (3, 1, 2):
        np.testing.assert_allclose(padded(T0[:B], iterations=10), plain(T0[:B], iterations=10), atol=1e-12)
    assert padded.capacity >= 16 > plain.capacity


@pytest.mark.parametrize("backend", ["warp", "kdtree"])
def test_per_scene_movable_masks(small, backend):
    """A (B, K) mask moves each scene's own objects: the answer of each scene called alone with
    its indices; a scene with nothing movable stays."""
    pts, nrm, radii, obs, T, T0, ref = small
    icp = SceneICP(pts, nrm, radii, obs, device="cpu", backend=backend)
    mask = np.array([[True, False, False], [False, True, True], [False, False, False]])
    out = icp(T0, iterations=10, movable=mask)
    for b in range(3):
        want = icp(T0[b], iterations=10, movable=list(np.flatnonzero(mask[b])))
        np.testing.assert_allclose(out[b], want, atol=1e-12)
        np.testing.assert_array_equal(out[b, ~mask[b]], T0[b, ~mask[b]])
    assert _errors(out[0, :1], T0[0, :1])[0].max() > 1e-4  # the movable ones did move
    with pytest.raises(ValueError, match="mask"):
        icp(T0, movable=mask[:2])
