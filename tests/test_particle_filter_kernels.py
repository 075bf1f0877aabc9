"""The Warp constraint kernel against the NumPy reference, on random scenes around the truth."""

import numpy as np
import pytest

from perception.frames import load_meshes
from perception.particle_filter import FilterParams, ParticleFilter, exp_so3
from perception.synthetic import PRIMESENSE, synthetic_frame


@pytest.fixture(scope="module")
def pf(tmp_path_factory):
    f = synthetic_frame(np.random.default_rng(11), tmp_path_factory.mktemp("pfk"), n_objects=3,
                        intrinsics=PRIMESENSE.scaled(0.5))
    names = list(f.ground_truth)
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    return ParticleFilter(load_meshes(f, names), names, f, np.random.default_rng(0),
                          FilterParams(particles=4, iterations=1), scorer=lambda T: np.zeros(len(T))), gt


def _random_scenes(gt, rng, P=400):
    T = np.repeat(gt[None], P, axis=0)
    K = len(gt)
    T[:, :, :3, :3] = exp_so3(rng.normal(size=(P * K, 3)) * 0.6).reshape(P, K, 3, 3) @ T[:, :, :3, :3]
    T[:, :, :3, 3] += rng.normal(size=(P, K, 3)) * 0.04
    T[: P // 4, 1, :3, 3] = T[: P // 4, 0, :3, 3] + rng.normal(size=(P // 4, 3)) * 0.02  # interpenetrating
    T[P // 4 : P // 3, 2, :3, 3] += [1.0, 0.0, 0.0]  # out of view
    return T


@pytest.mark.parametrize("active,staged", [((True, True, True), False), ((True, False, True), False),
                                           ((True, True, True), True)])
def test_constraint_kernel_matches_the_numpy_reference(pf, active, staged):
    """staged: the CUDA path's host staging buffers and copies, exercised on the CPU device."""
    pf, gt = pf
    T = _random_scenes(gt, np.random.default_rng(5))
    pf._active = list(active)
    pf.constraint_kernel.staged = staged
    fast, ref = pf.violation(T[:150]), pf.violation_reference(T[:150])  # a smaller batch first: buffers grow
    fast, ref = np.concatenate([fast, pf.violation(T[150:])]), np.concatenate([ref, pf.violation_reference(T[150:])])
    pf._active, pf.constraint_kernel.staged = [True] * 3, False
    # every kind of outcome occurs: feasible, penetration depths, and the 1.0 of out-of-view/hidden
    assert np.mean(ref == 0) > 0.05 and np.mean((ref > 0) & (ref < 0.9)) > 0.05 and np.mean(ref > 0.9) > 0.05
    # float32 on the device against float64: a rounding tie may flip a voxel or a probe, nothing more
    close = np.abs(fast - ref) < 2e-4
    assert close.mean() > 0.98, np.abs(fast - ref).max()
