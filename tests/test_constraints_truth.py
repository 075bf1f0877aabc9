"""The filter's default constraints keep every near-truth hypothesis that the surface probes alone
kept (the constraints before the interior probes): seeded perturbations of a synthetic frame's
ground truth, as the filter's late diffusion makes (a few mm, a few degrees) and with one object
re-placed near its truth, are accepted exactly where priors without interior probes accept them;
with the interior probes between objects (opt-in), the deep reading only ever rejects more."""

from __future__ import annotations

import numpy as np
import pytest

from goalscene.domain.rotations import exp_so3
from goalscene.perception.filter.constraints import ConstraintKernel, violation_reference
from goalscene.perception.filter.shapes import ShapePrior
from goalscene.perception.frames import load_meshes
from goalscene.perception.support import fit_support_plane
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame

TOL = 0.01  # [m] the filter's default penetration tolerance


def _perturbed(gt: np.ndarray, rng: np.random.Generator, n: int, replace: float) -> np.ndarray:
    """n scenes (n, K, 4, 4) around the truth gt (K, 4, 4): every object moved by 3 mm and turned
    by 3 degrees (per axis, normal), and with `replace` [m] one object a scene re-placed that much
    (normal per axis) from its truth, turned about its own z at random."""
    K = len(gt)
    T = np.repeat(gt[None], n, axis=0)
    T[:, :, :3, :3] = exp_so3(rng.normal(size=(n * K, 3)) * np.deg2rad(3.0)).reshape(n, K, 3, 3) @ T[:, :, :3, :3]
    T[:, :, :3, 3] += rng.normal(size=(n, K, 3)) * 0.003
    if replace:
        k = rng.integers(K, size=n)
        yaw = np.zeros((n, 3))
        yaw[:, 2] = rng.uniform(-np.pi, np.pi, n)
        T[np.arange(n), k, :3, :3] = T[np.arange(n), k, :3, :3] @ exp_so3(yaw)
        T[np.arange(n), k, :3, 3] += rng.normal(size=(n, 3)) * replace
    return T


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    frame = synthetic_frame(
        np.random.default_rng(3), tmp_path_factory.mktemp("truth"), n_objects=4, intrinsics=PRIMESENSE.scaled(0.5)
    )
    names = list(frame.ground_truth)
    meshes = load_meshes(frame, names)
    plane = fit_support_plane(frame.depth, frame.intrinsics, np.random.default_rng(0))
    gt = np.stack([frame.ground_truth[n].matrix for n in names])
    return frame, plane, meshes, names, gt


@pytest.mark.parametrize("replace", [0.0, 0.01, 0.03])
def test_near_truth_hypotheses_are_kept_as_by_the_surface_probes_alone(scene, replace):
    frame, plane, meshes, names, gt = scene
    priors = [ShapePrior(meshes[n]) for n in names]
    surface = [ShapePrior(meshes[n], n_interior=0) for n in names]  # the constraints before the interior probes
    T = np.concatenate([gt[None], _perturbed(gt, np.random.default_rng(7), 150, replace)])
    active = np.ones(T.shape[:2], bool)

    def kernel(p, interior=False):
        return ConstraintKernel(p, plane, frame, 0.1, penetration=TOL, table=0.02, interior=interior)(T, active)

    before = violation_reference(surface, plane, frame, T, 0.1, TOL, 0.02)
    default = kernel(priors)
    assert before[0] == 0.0 and 0 < np.sum(before <= 0.0) < len(T)  # the truth is kept, and not every scene
    np.testing.assert_array_equal(default <= 0.0, before <= 0.0)  # the default keeps exactly the same ones
    np.testing.assert_allclose(default, before, atol=1e-4)
    deep = kernel(priors, interior=True)
    np.testing.assert_allclose(
        deep, violation_reference(priors, plane, frame, T, 0.1, TOL, 0.02, interior=True), atol=1e-4
    )
    assert np.all(deep >= before - 1e-4)  # the deep reading only ever adds to the surface one
