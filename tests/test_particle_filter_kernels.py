"""The Warp constraint kernel against the NumPy reference, on random scenes around the truth; the
estimator without open3d. (The ICP kernels are tested against their reference in test_icp.py.)"""

import numpy as np
import pytest

from goalscene.domain.rotations import exp_so3
from goalscene.perception.filter import PARK, FilterParams, ParticleFilter, parked
from goalscene.perception.frames import load_meshes
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame


@pytest.fixture(scope="module")
def pf(tmp_path_factory):
    f = synthetic_frame(
        np.random.default_rng(11), tmp_path_factory.mktemp("pfk"), n_objects=3, intrinsics=PRIMESENSE.scaled(0.5)
    )
    names = list(f.ground_truth)
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    return ParticleFilter(
        load_meshes(f, names),
        names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1),
        scorer=lambda T: np.zeros(len(T)),
    ), gt


def _random_scenes(gt, rng, P=400):
    T = np.repeat(gt[None], P, axis=0)
    K = len(gt)
    scale = np.where(np.arange(P) % 6 == 5, 0.1, 1.0)[:, None, None]  # a sixth near the truth: mostly feasible
    T[:, :, :3, :3] = (
        exp_so3((rng.normal(size=(P, K, 3)) * 0.6 * scale).reshape(-1, 3)).reshape(P, K, 3, 3) @ T[:, :, :3, :3]
    )
    T[:, :, :3, 3] += rng.normal(size=(P, K, 3)) * 0.04 * scale
    T[: P // 4, 1, :3, 3] = T[: P // 4, 0, :3, 3] + rng.normal(size=(P // 4, 3)) * 0.02  # interpenetrating
    T[P // 4 : P // 3, 2, :3, 3] += [1.0, 0.0, 0.0]  # out of view
    return T


@pytest.mark.parametrize("park,staged", [(False, False), (True, False), (True, True)])
def test_constraint_kernel_matches_the_numpy_reference(pf, park, staged):
    """park: some scenes with an object parked out of view (exempt from every constraint, its
    own and the others' against it); staged: the CUDA path's host staging buffers and copies,
    exercised on the CPU device."""
    pf, gt = pf
    T = _random_scenes(gt, np.random.default_rng(5))
    if park:
        T[::3, 1, 0, 3] += PARK
        T[1::7, 0, 0, 3] += PARK
        assert parked(T).any(axis=1).mean() > 0.3
    pf.constraint_kernel.staged = staged
    fast, ref = pf.violation(T[:150]), pf.violation_reference(T[:150])  # a smaller batch first: buffers grow
    fast, ref = np.concatenate([fast, pf.violation(T[150:])]), np.concatenate([ref, pf.violation_reference(T[150:])])
    pf.constraint_kernel.staged = False
    # every kind of outcome occurs: feasible, penetration depths, and the 1.0 of out-of-view/hidden
    assert np.mean(ref == 0) > 0.05 and np.mean((ref > 0) & (ref < 0.9)) > 0.05 and np.mean(ref > 0.9) > 0.05
    # float32 on the device against float64: a rounding tie may flip a voxel or a probe, nothing more
    close = np.abs(fast - ref) < 2e-4
    assert close.mean() > 0.98, np.abs(fast - ref).max()
    if park:  # a parked object is exempt: the same scenes with it parked elsewhere score the same
        moved = T.copy()
        moved[:, :, 1, 3] += 3.0 * parked(T)
        np.testing.assert_array_equal(pf.violation(moved), fast)


def test_the_estimator_runs_with_only_numpy_scipy_warp_and_trimesh():
    """The GPU machine has no open3d (nor the robot libraries): plane, normals, constraints and ICP
    must all take their NumPy/SciPy/Warp paths there."""
    import subprocess
    import sys
    from pathlib import Path

    code = """
import sys
for m in ("open3d", "pinocchio", "ompl", "coal", "fcl", "matplotlib", "tqdm", "PIL"):
    sys.modules[m] = None
import numpy as np
from goalscene.perception.frames import read_frame
from goalscene.perception.filter import ParticleFilterEstimator
f = read_frame(sys.argv[1])
out = ParticleFilterEstimator(particles=16, iterations=6, refine_top=1).estimate(f, sorted(f.ground_truth), np.random.default_rng(0))
assert np.isfinite(out.score)
print("ok")
"""
    from helpers import YCBV_FRAME

    out = subprocess.run(
        [sys.executable, "-c", code, str(YCBV_FRAME)],
        cwd=Path(__file__).resolve().parents[1],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


@pytest.mark.parametrize("case", ["void", "seen-past"])
@pytest.mark.parametrize("min_observed", [0.0, 0.2])
def test_an_object_the_observation_does_not_bear_out_is_infeasible(pf, case, min_observed):
    """Object 0 where the sensor returned almost nothing ("void": its readings dropped to a sparse
    1 in 16, as in a far void with a few noisy returns) or where it saw past the object
    ("seen-past": the object pulled 30 % nearer the camera, the table's readings now behind it).
    Either way every probe on a reading escapes hiding, so the visibility test passes, and only
    the observed fraction tells it from a view of the object; kernel and reference agree."""
    import dataclasses

    from goalscene.perception.filter.constraints import observed_fraction

    pf, gt = pf
    f, k = pf.frame, pf.frame.intrinsics
    T = gt.copy()
    depth = f.depth
    if case == "void":
        c = gt[0, :3, 3]
        r = pf.priors[0].radius * k.fx / c[2]
        u, v = k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy
        vv, uu = np.mgrid[: k.height, : k.width]
        hole = (np.hypot(uu - u, vv - v) < 1.5 * r) & ((uu % 4 != 0) | (vv % 4 != 0))
        depth = np.where(hole, 0.0, f.depth)
    else:
        T[0, :3, 3] *= 0.7
    params = FilterParams(particles=4, iterations=1, min_observed=min_observed)
    seen = ParticleFilter(
        load_meshes(f, pf.names),
        pf.names,
        dataclasses.replace(f, depth=depth),
        np.random.default_rng(0),
        params,
        scorer=lambda T: np.zeros(len(T)),
    )
    assert observed_fraction(seen.priors[0], k, depth, T[:1])[0] < 0.1
    assert observed_fraction(pf.priors[0], k, f.depth, gt[:1])[0] > 0.5
    fast, ref = seen.violation(T[None]), seen.violation_reference(T[None])
    np.testing.assert_allclose(fast, ref, atol=2e-4)
    assert (ref[0] == 1.0) == (min_observed > 0)
    assert seen.violation_reference(gt[None])[0] == (1.0 if case == "void" and min_observed else 0.0)


def test_far_depth_is_the_farthest_reading_of_each_3x3_neighbourhood_and_only_adds_visibility(pf):
    from goalscene.perception.filter.constraints import far_depth, visible_fraction

    rng = np.random.default_rng(2)
    d = rng.uniform(0.5, 2.0, size=(7, 9)).astype(np.float32) * (rng.random((7, 9)) > 0.3)
    pad = np.pad(d, 1, mode="edge")
    brute = np.array([[pad[i : i + 3, j : j + 3].max() for j in range(9)] for i in range(7)])
    np.testing.assert_array_equal(far_depth(d), brute)
    pf, gt = pf
    T = _random_scenes(gt, np.random.default_rng(4), P=120)[:, 0]
    f = pf.frame
    raw = visible_fraction(pf.priors[0], f.intrinsics, f.depth, T)
    wide = visible_fraction(pf.priors[0], f.intrinsics, f.depth, T, far_depth(f.depth))
    assert np.all(wide >= raw) and np.any(wide > raw)  # only ever more seen, never a new hidden


def test_the_kernel_reads_visibility_on_the_farthest_reading_as_the_reference_does(pf):
    """Object 0 alone (the others parked) at poses that are more visible by `far_depth` than by the
    raw depth: with `min_visible` between the two, kernel and reference both keep the pose; just
    above the wider one, both reject it (so the kernel reads the same neighbourhood, not the raw
    depth)."""
    from goalscene.perception.filter.constraints import far_depth, visible_fraction

    pf, gt = pf
    f = pf.frame
    T = _random_scenes(gt, np.random.default_rng(8), P=400)
    T[:, 1:, 0, 3] += PARK
    raw = visible_fraction(pf.priors[0], f.intrinsics, f.depth, T[:, 0])
    wide = visible_fraction(pf.priors[0], f.intrinsics, f.depth, T[:, 0], far_depth(f.depth))
    free = ParticleFilter(
        load_meshes(f, pf.names),
        pf.names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1, min_visible=0.0, min_observed=0.0),
        scorer=lambda T: np.zeros(len(T)),
    )
    ok = (free.violation_reference(T) == 0) & (wide > raw + 0.02)
    assert ok.sum() >= 3
    i = np.flatnonzero(ok)[:3]
    for level, feasible in ((0.5 * (raw[i] + wide[i]), True), (wide[i] + 0.01, False)):
        for n, m in zip(i, level):
            cut = ParticleFilter(
                load_meshes(f, pf.names),
                pf.names,
                f,
                np.random.default_rng(0),
                FilterParams(particles=4, iterations=1, min_visible=float(m), min_observed=0.0),
                scorer=lambda T: np.zeros(len(T)),
            )
            fast, ref = cut.violation(T[n : n + 1])[0], cut.violation_reference(T[n : n + 1])[0]
            assert (fast == 0, ref == 0) == (feasible, feasible)


def test_the_filters_occlusion_cost_reaches_its_likelihood(pf):
    """`FilterParams.occlusion` is the likelihood's (None: `LikelihoodParams`'s default): an object
    pushed back behind the readings of its place is hidden by them, which costs less at the
    default than at 1, where it costs what seeing past it does."""
    from goalscene.perception.likelihood import LikelihoodParams

    pf, gt = pf
    f = pf.frame
    made = {
        o: ParticleFilter(
            load_meshes(f, pf.names),
            pf.names,
            f,
            np.random.default_rng(0),
            FilterParams(particles=4, iterations=1, occlusion=o),
        )
        for o in (None, 1.0)
    }
    assert made[None].scorer.likelihood.params.occlusion == LikelihoodParams().occlusion < 1.0
    assert made[1.0].scorer.likelihood.params.occlusion == 1.0
    behind = gt.copy()
    behind[0, :3, 3] *= 1.15
    loss = {o: float(m.scorer(gt[None])[0] - m.scorer(behind[None])[0]) for o, m in made.items()}
    assert 0 < loss[None] < 0.6 * loss[1.0]
    with pytest.raises(ValueError, match="occlusion"):
        FilterParams(occlusion=1.5)


def test_by_default_an_object_wholly_hidden_behind_the_readings_is_feasible(pf):
    """Issue 16 §5: a true object can hide wholly behind something unmodelled (a distractor, a
    sensor's shadow). With the readings over object 0's place moved 10 cm nearer, its true pose
    is feasible at the default `min_visible` (0) and rejected by a bound of 0.1, kernel and
    reference alike."""
    from dataclasses import replace

    from scipy.ndimage import binary_dilation

    from goalscene.perception.filter.constraints import _probe_readings

    pf, gt = pf
    f = pf.frame
    r = _probe_readings(pf.priors[0], f.intrinsics, f.depth, gt[None, 0])
    place = np.zeros(f.depth.shape, bool)
    place[r.v[0][r.in_view[0]], r.u[0][r.in_view[0]]] = True
    place = binary_dilation(place, iterations=2) & (f.depth > 0)
    hidden = replace(f, depth=np.where(place, f.depth - 0.1, f.depth).astype(f.depth.dtype))
    for min_visible, feasible in ((None, True), (0.1, False)):
        extra = {} if min_visible is None else {"min_visible": min_visible}
        cut = ParticleFilter(
            load_meshes(hidden, pf.names),
            pf.names,
            hidden,
            np.random.default_rng(0),
            FilterParams(particles=4, iterations=1, **extra),
            scorer=lambda T: np.zeros(len(T)),
            plane=pf.plane,
        )
        assert (cut.violation(gt[None])[0] == 0) == feasible
        assert (cut.violation_reference(gt[None])[0] == 0) == feasible
