"""The Warp likelihood against a NumPy one computed from independent (open3d) renders."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from helpers import (
    INTRINSICS,
    random_particles,
    reference_likelihood,
    reference_render,
    render_models,
    support_frame,
)

from goalscene.domain.errors import ObservationError, UnknownChoiceError
from goalscene.perception.cpu_launch import MIN_PER_SLICE, cpu_spans
from goalscene.perception.likelihood import LikelihoodParams, SceneLikelihood
from goalscene.perception.models import ModelLibrary


def observation_of(rng, meshes, T_true, T_support):
    """A noisy observation of the scene T_true (1, K, 4, 4): depth with holes (0 and NaN), normals."""
    d, n = reference_render(meshes, T_true, INTRINSICS, T_support)
    d, n = d[0], n[0]
    d = d + rng.normal(0.0, 0.001, d.shape) * (d > 0)
    n = n + rng.normal(0.0, 0.03, n.shape)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    holes = rng.random(d.shape)
    d[holes < 0.07] = 0.0
    d[(holes >= 0.07) & (holes < 0.1)] = np.nan
    return d.astype(np.float32), n.astype(np.float32)


@pytest.fixture(scope="module")
def meshes():
    return render_models()


@pytest.fixture(scope="module")
def library(meshes) -> ModelLibrary:
    return ModelLibrary.from_trimesh(meshes)


def particles_around(rng, T_true, P):
    """P particles: the truth, small perturbations of it, and random scenes."""
    K = T_true.shape[1]
    T = random_particles(rng, P, K)
    T[: P // 2] = T_true[0]
    T[1 : P // 2, :, :3, 3] += rng.normal(0.0, 0.01, (P // 2 - 1, K, 3))
    return T


@pytest.mark.parametrize("strategy", ["roi", "raster"])
@pytest.mark.parametrize("mode", ["robust", "seed"])
@pytest.mark.parametrize("with_support", [True, False])
def test_likelihood_matches_numpy_reference(library, meshes, mode, with_support, strategy) -> None:
    rng = np.random.default_rng(100 + 2 * with_support + (mode == "seed"))
    names = list(library.names)
    ms = [meshes[n] for n in names]
    Ts = support_frame() if with_support else None
    T_true = random_particles(rng, 1, len(names))
    obs_d, obs_n = observation_of(rng, ms, T_true, Ts)
    params = LikelihoodParams(lambda_r=0.7, lambda_1=0.3, lambda_2=0.7, mode=mode)
    P = 10
    T = particles_around(rng, T_true, P)
    lik = SceneLikelihood(library, names, INTRINSICS, 16, params=params, T_camera_support=Ts, strategy=strategy)
    lik.set_observation(obs_d, obs_n)
    got = lik.evaluate(T)
    ref_d, ref_n = reference_render(ms, T, INTRINSICS, Ts)
    d1, d2 = reference_likelihood(obs_d, obs_n, ref_d, ref_n, params)
    lw = -0.7 * (0.3 * d1 + 0.7 * d2)
    assert got.d1.shape == got.d2.shape == got.log_weight.shape == (P,)
    np.testing.assert_allclose(got.log_weight, lw, rtol=1e-3)
    # atol: float32 rendering leaves ~1e-7 m per pixel, which shows in a near-zero seed d1 [m^2]
    np.testing.assert_allclose(got.d1, d1, rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(got.d2, d2, rtol=1e-3)
    np.testing.assert_allclose(got.log_weight, params.log_weight(got.d1, got.d2), rtol=1e-12)
    # scored from the renderer's own (ray-cast) images, the fused kernels must agree far closer
    own_d, own_n = lik.render(T)
    e1, e2 = reference_likelihood(obs_d, obs_n, own_d, own_n, params)
    np.testing.assert_allclose(got.d1, e1, rtol=2e-5, atol=1e-6 if strategy == "roi" else 1e-4)
    np.testing.assert_allclose(got.d2, e2, rtol=2e-5 if strategy == "roi" else 1e-4)
    # and the truth explains its own observation best
    assert np.argmax(got.log_weight) == 0


def _observed_scene(library, meshes, seed: int, P: int):
    """Object names, the support frame, the observation (depth, normals) of a random true scene on
    it, and P particles around that scene (half of them at it)."""
    rng = np.random.default_rng(seed)
    names = list(library.names)
    Ts = support_frame()
    T_true = random_particles(rng, 1, len(names))
    obs = observation_of(rng, [meshes[n] for n in names], T_true, Ts)
    return names, Ts, obs, particles_around(rng, T_true, P)


def test_roi_equals_naive_and_tolerates_fewer_particles(library, meshes) -> None:
    names, Ts, (obs_d, obs_n), T = _observed_scene(library, meshes, 7, 12)
    kw = dict(T_camera_support=Ts, params=LikelihoodParams(mode="robust"))
    roi = SceneLikelihood(library, names, INTRINSICS, 12, **kw)
    naive = SceneLikelihood(library, names, INTRINSICS, 12, strategy="naive", **kw)
    raster = SceneLikelihood(library, names, INTRINSICS, 12, strategy="raster", **kw)
    for lik in (roi, naive, raster):
        lik.set_observation(obs_d, obs_n)
    T[3, 1, 2, 3] = 0.02  # an object through the near plane
    T[4, 0, 2, 3] = -2.0  # one behind the camera
    a, b, c = roi.evaluate(T), naive.evaluate(T), raster.evaluate(T)
    np.testing.assert_allclose(a.d1, b.d1, rtol=1e-4)
    np.testing.assert_allclose(a.d2, b.d2, rtol=1e-4)
    front = np.arange(12) != 3  # the rasterizer drops triangles behind the near plane
    np.testing.assert_allclose(c.d1[front], a.d1[front], rtol=1e-4)
    np.testing.assert_allclose(c.d2[front], a.d2[front], rtol=1e-4)
    raster.evaluate(T[::-1])
    again = raster.evaluate(T[:5])  # the z-buffer is left empty between iterations
    np.testing.assert_allclose(again.log_weight, c.log_weight[:5], rtol=1e-9)
    few = roi.evaluate(T[:5])  # fewer particles than allocated, after more
    np.testing.assert_allclose(few.log_weight, a.log_weight[:5], rtol=1e-6)
    np.testing.assert_allclose(roi.evaluate(T).log_weight, a.log_weight, rtol=1e-6)  # no state leaks


@pytest.mark.parametrize("strategy", ["roi", "raster"])
def test_padded_batches_give_the_unpadded_answers(library, meshes, strategy) -> None:
    """Padding a batch to a graph size (forced here on the CPU) changes no particle's score, and
    leaves the raster z-buffer empty for the next batch."""
    names, Ts, (obs_d, obs_n), T = _observed_scene(library, meshes, 9, 12)
    liks = [
        SceneLikelihood(library, names, INTRINSICS, 24, T_camera_support=Ts, strategy=strategy, pad_batches=pad)
        for pad in (False, True)
    ]
    for lik in liks:
        lik.set_observation(obs_d, obs_n)
    for P in (12, 3, 7):
        plain, padded = (lik.evaluate(T[:P]).log_weight for lik in liks)
        assert padded.shape == (P,)
        np.testing.assert_allclose(padded, plain, rtol=1e-9)


def test_the_cpu_scoring_pass_split_over_threads_gives_the_same_scores(library, meshes) -> None:
    """The "roi" pass launched in slices from several threads (uneven slices, one slice for a
    small batch) gives every particle exactly the score of one launch."""
    names, Ts, (obs_d, obs_n), T = _observed_scene(library, meshes, 11, 22)
    liks = [SceneLikelihood(library, names, INTRINSICS, 22, T_camera_support=Ts, cpu_threads=n) for n in (1, 3)]
    for lik in liks:
        lik.set_observation(obs_d, obs_n)
    for P in (22, 5):
        one, split = (lik.evaluate(T[:P]) for lik in liks)
        np.testing.assert_array_equal(split.d1, one.d1)
        np.testing.assert_array_equal(split.d2, one.d2)
    assert cpu_spans(22, 3) == [(0, 7), (7, 14), (14, 22)]


@pytest.mark.parametrize("n,threads", [(0, 2), (3, 8), (9, 2), (40, 2), (41, 3), (100, 16)])
def test_cpu_spans_cover_the_batch_in_order(n, threads) -> None:
    spans = cpu_spans(n, threads)
    assert spans[0][0] == 0 and spans[-1][1] == n
    assert all(a[1] == b[0] for a, b in zip(spans, spans[1:]))
    assert 1 <= len(spans) <= threads
    assert len(spans) == 1 or min(hi - lo for lo, hi in spans) >= MIN_PER_SLICE


def test_observation_changes_the_score(library, meshes) -> None:
    rng = np.random.default_rng(8)
    names = list(library.names)
    T_true = random_particles(rng, 1, len(names))
    obs_d, obs_n = observation_of(rng, [meshes[n] for n in names], T_true, None)
    lik = SceneLikelihood(library, names, INTRINSICS, 4)
    lik.set_observation(obs_d, obs_n)
    first = lik.evaluate(T_true).log_weight
    lik.set_observation(np.where(np.isfinite(obs_d), obs_d + 0.05, 0.0), obs_n)  # 5 cm farther away
    assert lik.evaluate(T_true).log_weight[0] < first[0]


@pytest.mark.parametrize("strategy", ["roi", "raster", "naive"])
def test_a_reading_in_front_costs_the_occlusion_one_behind_the_full_term(library, meshes, strategy) -> None:
    """The truth against its observation moved 5 cm nearer (every object pixel occluded by
    something unmodelled) or 5 cm farther (every one seen past): nearer costs `occlusion` in each
    term, farther the full depth term (the normals still agree), and `occlusion` 1 is the
    symmetric truncation."""
    names = list(library.names)
    rng = np.random.default_rng(11)
    T_true = random_particles(rng, 1, len(names))
    obs_d, obs_n = observation_of(rng, [meshes[n] for n in names], T_true, None)  # objects only
    on = np.isfinite(obs_d) & (obs_d > 0)
    n_obj = int(on.sum())
    assert n_obj > 1000
    for occlusion in (0.25, 1.0):
        lik = SceneLikelihood(
            library, names, INTRINSICS, 2, params=LikelihoodParams(occlusion=occlusion), strategy=strategy
        )
        lik.set_observation(np.where(on, obs_d - 0.05, 0.0).astype(np.float32), obs_n)
        nearer = lik.evaluate(T_true)
        lik.set_observation(np.where(on, obs_d + 0.05, 0.0).astype(np.float32), obs_n)
        farther = lik.evaluate(T_true)
        # rtol: the few edge pixels the independent render and the kernel's disagree on
        np.testing.assert_allclose(nearer.d1[0], occlusion * n_obj, rtol=0.03)
        np.testing.assert_allclose(nearer.d2[0], occlusion * n_obj, rtol=0.03)
        np.testing.assert_allclose(farther.d1[0], n_obj, rtol=0.03)
        assert farther.d2[0] < 0.2 * n_obj
    with pytest.raises(ValueError, match="occlusion"):
        LikelihoodParams(occlusion=1.5)


def test_bad_inputs(library) -> None:
    names = list(library.names)
    with pytest.raises(ValueError, match="sum to 1"):
        LikelihoodParams(lambda_1=0.5, lambda_2=0.6)
    with pytest.raises(UnknownChoiceError, match="valid: robust, seed"):
        LikelihoodParams(mode="pure")
    with pytest.raises(UnknownChoiceError, match="valid: naive, raster, roi"):
        SceneLikelihood(library, names, INTRINSICS, 2, strategy="fast")
    lik = SceneLikelihood(library, names, INTRINSICS, 2)
    with pytest.raises(ObservationError, match="set_observation"):
        lik.evaluate(np.tile(np.eye(4), (1, 3, 1, 1)))
    with pytest.raises(ObservationError, match="no valid pixel"):
        lik.set_observation(np.full((120, 160), np.nan, dtype=np.float32), np.zeros((120, 160, 3)))
    with pytest.raises(ObservationError, match="160x120"):
        lik.set_observation(np.ones((10, 10), dtype=np.float32), np.zeros((10, 10, 3)))
    lik.set_observation(np.ones((120, 160), dtype=np.float32), np.zeros((120, 160, 3)))
    with pytest.raises(ValueError, match="max_particles=2"):
        lik.evaluate(np.tile(np.eye(4), (3, 3, 1, 1)))
    with pytest.raises(ValueError, match=r"\(P, 3, 4, 4\)"):
        lik.evaluate(np.tile(np.eye(4), (1, 2, 1, 1)))


def test_the_default_likelihood_is_robust_and_weighs_depth_and_normals_alike(library, meshes) -> None:
    """With the defaults, an observed pixel the scene cannot explain costs at most one
    pixel-equivalent in each term however wrong it is (robust truncation), and the log-likelihood
    is minus the mean of the two terms: the observation 5 cm and 50 cm farther away costs the
    same, every observed pixel's depth term saturated, and no more than their count."""
    rng = np.random.default_rng(8)
    names = list(library.names)
    T_true = random_particles(rng, 1, len(names))
    obs_d, obs_n = observation_of(rng, [meshes[n] for n in names], T_true, None)
    lik = SceneLikelihood(library, names, INTRINSICS, 4)
    valid = np.isfinite(obs_d) & (obs_d > 0)
    observed = int(valid.sum())
    costs = []
    for shift in (0.05, 0.5):
        lik.set_observation(np.where(valid, obs_d + shift, 0.0), obs_n)
        r = lik.evaluate(T_true)
        assert r.d1[0] == pytest.approx(observed) and r.d2[0] <= observed
        np.testing.assert_allclose(r.log_weight, -(r.d1 + r.d2) / 2, rtol=1e-12)
        costs.append(r.log_weight[0])
    assert costs[0] == pytest.approx(costs[1])


@pytest.mark.parametrize("strategy", ["roi", "raster"])
@pytest.mark.parametrize("stride", [2, 3])
def test_pixel_stride_scores_the_grid_only(library, meshes, stride, strategy) -> None:
    rng = np.random.default_rng(20 + stride)
    names = list(library.names)
    Ts = support_frame()
    T_true = random_particles(rng, 1, len(names))
    obs_d, obs_n = observation_of(rng, [meshes[n] for n in names], T_true, Ts)
    params = LikelihoodParams(mode="robust")
    T = particles_around(rng, T_true, 6)
    roi = SceneLikelihood(
        library, names, INTRINSICS, 6, T_camera_support=Ts, params=params, pixel_stride=stride, strategy=strategy
    )
    naive = SceneLikelihood(
        library, names, INTRINSICS, 6, T_camera_support=Ts, params=params, pixel_stride=stride, strategy="naive"
    )
    for lik in (roi, naive):
        lik.set_observation(obs_d, obs_n)
    a, b = roi.evaluate(T), naive.evaluate(T)
    own_d, own_n = roi.render(T)
    grid = np.zeros(obs_d.shape, bool)
    grid[::stride, ::stride] = True
    e1, e2 = reference_likelihood(np.where(grid, obs_d, 0.0), obs_n, own_d, own_n, params)
    np.testing.assert_allclose(a.d1, e1, rtol=2e-5 if strategy == "roi" else 1e-4)
    np.testing.assert_allclose(a.d2, e2, rtol=2e-5 if strategy == "roi" else 1e-4)
    np.testing.assert_allclose(b.d1, e1, rtol=2e-5)
    np.testing.assert_allclose(b.d2, e2, rtol=2e-5)


def test_raster_culls_closed_models_only_and_leaves_its_buffer_empty(meshes) -> None:
    """Back faces are culled for closed models (all three test models are) and not for an open one,
    which still scores like roi; after each iteration the self-clearing z-buffer is empty again, also
    after the observation changes between iterations."""
    import trimesh

    from goalscene.perception.raster_triangles import cull_side, face_planes

    assert [cull_side(m) for m in meshes.values()] == [1, 1, 1]
    inverted = meshes["box"].copy()
    inverted.invert()
    assert cull_side(inverted) == -1
    bowl = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    bowl.update_faces(bowl.triangles_center[:, 2] < 0.02)  # open at the top: a bowl
    bowl.remove_unreferenced_vertices()
    assert cull_side(bowl) == 0
    fp = face_planes(bowl.vertices, bowl.faces)  # the planes hold their triangles' vertices
    for i in range(3):
        np.testing.assert_allclose(
            np.einsum("ij,ij->i", fp[:, :3], bowl.vertices[bowl.faces[:, i]]), fp[:, 3], atol=1e-6
        )
    np.testing.assert_allclose(fp[:, :3], bowl.face_normals, atol=1e-5)

    rng = np.random.default_rng(31)
    lib = ModelLibrary.from_trimesh({"bowl": bowl, "inverted": inverted, "mug": meshes["mug"]})
    names = list(lib.names)
    Ts = support_frame()
    T_true = random_particles(rng, 1, 3)
    obs_d, obs_n = observation_of(rng, [bowl, inverted, meshes["mug"]], T_true, Ts)
    kw = dict(T_camera_support=Ts, params=LikelihoodParams(mode="robust"))
    roi = SceneLikelihood(lib, names, INTRINSICS, 8, **kw)
    fast = SceneLikelihood(lib, names, INTRINSICS, 8, strategy="raster", **kw)
    assert fast.cull_sides == (0, -1, 1) and roi.cull_sides == ()
    for lik in (roi, fast):
        lik.set_observation(obs_d, obs_n)
    T = particles_around(rng, T_true, 8)
    a, b = roi.evaluate(T), fast.evaluate(T)
    np.testing.assert_allclose(b.d1, a.d1, rtol=1e-4)
    np.testing.assert_allclose(b.d2, a.d2, rtol=1e-4)
    assert fast.zbuffer_is_clear()
    fast.set_observation(np.where(np.isfinite(obs_d), obs_d, 0.0)[::-1].copy(), obs_n[::-1].copy())
    fast.evaluate(T[:3])
    assert fast.zbuffer_is_clear()


def test_gpu_path_needs_no_open3d_pinocchio_or_ompl() -> None:
    """The GPU machine has only numpy, scipy, warp and trimesh: the whole path must run there."""
    import subprocess
    import sys
    from pathlib import Path

    code = """
import sys
for m in ("open3d", "pinocchio", "ompl", "coal", "fcl"):
    sys.modules[m] = None  # importing any of them now fails
import numpy as np, trimesh
from goalscene.domain.types import CameraIntrinsics
from goalscene.perception.models import ModelLibrary
from goalscene.perception.likelihood import SceneLikelihood
from goalscene.perception.observation import image_normals
k = CameraIntrinsics(60.0, 60.0, 19.5, 14.5, 40, 30)
lib = ModelLibrary.from_trimesh({"b": trimesh.creation.box((0.1, 0.1, 0.1))})
T = np.tile(np.eye(4), (2, 1, 1, 1)); T[:, 0, 2, 3] = [0.5, 0.6]
lik = SceneLikelihood(lib, ["b"], k, 2)
d = lik.render(T[:1])[0][0]
lik.set_observation(d, image_normals(d, k))
lw = lik.evaluate(T).log_weight
assert lw[0] > lw[1], lw
print("ok")
"""
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


def _cuda_count() -> int:
    return wp.get_cuda_device_count()


@pytest.mark.skipif(_cuda_count() == 0, reason="no CUDA device")
@pytest.mark.parametrize("strategy", ["roi", "raster"])
def test_cuda_graphs_with_padded_batches_match_the_cpu(library, meshes, strategy) -> None:
    """On a GPU (CUDA graphs, batches padded to a few sizes): the CPU's scores, for batch sizes
    that share a graph and sizes that do not, in any order. The observation is the CPU renderer's
    view of a random scene (GPU machines may lack open3d, the independent renderer)."""
    rng = np.random.default_rng(10)
    names, Ts = list(library.names), support_frame()
    T_true = random_particles(rng, 1, len(names))
    T = particles_around(rng, T_true, 40)
    cpu = SceneLikelihood(library, names, INTRINSICS, 40, T_camera_support=Ts, strategy=strategy)
    depth, normals = cpu.render(T_true)
    obs_d, obs_n = depth[0], normals[0]
    gpu = SceneLikelihood(library, names, INTRINSICS, 40, T_camera_support=Ts, strategy=strategy, device="cuda:0")
    assert gpu.pad_batches and gpu.use_graph
    for lik in (cpu, gpu):
        lik.set_observation(obs_d, obs_n)
    for P in (40, 17, 20, 3, 33):
        # The GPU's fused multiply-adds round each float32 residual differently: a near-zero
        # log-weight (a hypothesis at the truth) came out -6.6e-4 against -3.3e-3 (atol, a hundredth
        # of one pixel's worst cost), and a -650.5 one 0.22 apart (3e-4: rtol) on an H100 and an H200.
        # Hypotheses differ by tens to hundreds, so this still catches a wrong pixel or a wrong batch row.
        np.testing.assert_allclose(gpu.evaluate(T[:P]).log_weight, cpu.evaluate(T[:P]).log_weight, rtol=1e-3, atol=1e-2)


def test_a_forked_child_gets_its_own_launch_pool() -> None:
    """The pool's threads do not survive a fork: a child scoring on the CPU makes its own."""
    import os

    from goalscene.perception.cpu_launch import cpu_pool

    parent = cpu_pool(2)
    assert parent.submit(lambda: 1).result() == 1 and cpu_pool(2) is parent
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: a fresh pool that runs work; it never returns into pytest
        ok = False
        try:
            ok = cpu_pool(2) is not parent and cpu_pool(2).submit(lambda: 2).result(timeout=10) == 2
        finally:
            os.write(write, b"1" if ok else b"0")
            os._exit(0)
    os.close(write)
    got = os.read(read, 1)
    os.waitpid(pid, 0)
    assert got == b"1"
