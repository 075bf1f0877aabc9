"""The final refinement's turns (`turns.turn_polish`): the yaws about the support's normal against
SciPy's rotations and the flips upside down, boxes a quarter turn off in an otherwise true
synthetic scene turned back, one object a round, parked objects left alone, and the real frame's
mug stood on its rim turned upright, each scored by the Warp CPU likelihood."""

import numpy as np
import pytest
from helpers import YCBV_FRAME
from scipy.spatial.transform import Rotation

from goalscene.perception.filter import FilterParams, Hypothesis, ParticleFilter
from goalscene.perception.filter.params import PARK
from goalscene.perception.filter.turns import turn_polish, turn_rotations, yaw_rotations
from goalscene.perception.frames import load_meshes, read_frame
from goalscene.perception.metrics import add_s, model_points
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame


def test_the_yaws_are_the_turns_about_the_normal_a_full_turn_apart():
    n = np.array([0.2, -0.5, 0.8])
    n /= np.linalg.norm(n)
    R = yaw_rotations(n, 12)
    assert R.shape == (11, 3, 3)
    want = Rotation.from_rotvec(np.radians(30.0 * np.arange(1, 12))[:, None] * n).as_matrix()
    np.testing.assert_allclose(R, want, atol=1e-12)
    assert yaw_rotations(n, 1).shape == (0, 3, 3)
    np.testing.assert_array_equal(turn_rotations(n, 12, False), R)
    both = turn_rotations(n, 12, True)
    assert both.shape == (23, 3, 3)
    np.testing.assert_allclose(both[:11], R)
    flips = both[11:]
    np.testing.assert_allclose(flips @ n, np.tile(-n, (12, 1)), atol=1e-12)  # upside down
    np.testing.assert_allclose(flips @ flips.transpose(0, 2, 1), np.tile(np.eye(3), (12, 1, 1)), atol=1e-12)
    assert np.allclose(np.linalg.det(flips), 1.0)
    axes = [Rotation.from_matrix(F).as_rotvec() for F in flips]  # half turns about level axes 15 deg apart
    assert np.allclose(np.linalg.norm(axes, axis=1), np.pi) and np.allclose(np.dot(axes, n), 0.0, atol=1e-9)


@pytest.fixture(scope="module")
def boxes(tmp_path_factory):
    """A box (6.4 x 10.5 cm), a cylinder and a box (6.2 x 9.3 cm) of a seeded synthetic frame; the
    truth, the filter and each object's ADD-S to the truth [m]."""
    f = synthetic_frame(
        np.random.default_rng(2), tmp_path_factory.mktemp("turns"), n_objects=3, intrinsics=PRIMESENSE.scaled(0.5)
    )
    names = list(f.ground_truth)
    assert names[0].startswith("box") and names[2].startswith("box")
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    meshes = load_meshes(f, names)
    pf = ParticleFilter(meshes, names, f, np.random.default_rng(0), FilterParams(particles=40, iterations=1))
    points = [model_points(meshes[n]) for n in names]

    def errors(T: np.ndarray) -> np.ndarray:
        return np.array([add_s(T[k], gt[k], points[k]) for k in range(len(names))])

    return gt, pf, errors


def _quarter_turned(pf: ParticleFilter, gt: np.ndarray, objects) -> Hypothesis:
    T = gt.copy()
    R = yaw_rotations(pf.plane.normal, 4)[0]
    for k in objects:
        T[k, :3, :3] = R @ gt[k, :3, :3]
    return Hypothesis(T, pf.score(T[None])[0])


def test_a_box_a_quarter_turn_off_is_turned_back(boxes):
    gt, pf, errors = boxes
    off = _quarter_turned(pf, gt, [2])
    assert errors(off.poses)[2] > 0.015 and off.score < pf.score(gt[None])[0] - 50
    out = turn_polish(pf, off, 12, flips=False)
    assert np.all(errors(out.poses) < 0.002)
    assert out.score > off.score
    assert turn_polish(pf, off, 1, flips=False) is off  # off: the scene as it was
    truth = Hypothesis(gt, pf.score(gt[None])[0])
    kept = turn_polish(pf, truth, 12, flips=False)  # from the truth: no turn for the worse (the likelihood's best
    assert kept.score >= truth.score and np.all(errors(kept.poses) < 0.01)  # lies 6 mm off it)


def test_each_round_keeps_one_objects_turn(boxes):
    gt, pf, errors = boxes
    off = _quarter_turned(pf, gt, [0, 2])
    before = errors(off.poses)
    assert np.all(before[[0, 2]] > 0.015)
    one = errors(turn_polish(pf, off, 12, flips=False, rounds=1).poses)
    assert np.sum(one[[0, 2]] < 0.005) == 1  # one box back, the other as it was
    assert np.isclose(one[[0, 2]].max(), before[[0, 2]].max(), atol=1e-3)
    assert np.all(errors(turn_polish(pf, off, 12, flips=False, rounds=2).poses) < 0.005)


def test_a_parked_object_is_not_turned(boxes, monkeypatch):
    """Out of view it explains nothing whichever way it faces: no turn of it is fitted or scored."""
    gt, pf, errors = boxes
    off = _quarter_turned(pf, gt, [2])
    T = off.poses.copy()
    T[0, :3, 3] = [PARK, 0.0, 1.0]
    parked = Hypothesis(T, pf.score(T[None])[0])
    fits, icp = [], pf.coarse_icp

    def recorded(cand, **kw):
        fits.append(kw["movable"])
        return icp(cand, **kw)

    monkeypatch.setattr(pf, "coarse_icp", recorded)
    out = turn_polish(pf, parked, 12, flips=False)
    assert fits and not any(m[:, 0].any() for m in fits)  # no turn of the parked object
    np.testing.assert_array_equal(out.poses[0], T[0])
    assert errors(out.poses)[2] < 0.002


def test_the_real_mug_stood_on_its_rim_is_turned_upright_by_the_flips():
    """YCB-Video 000001, the true scene with the mug upside down: ADD-S, lenient with a mug's flip,
    calls it 8 mm off; the yaws alone leave it upside down, the flips stand it upright again."""
    f = read_frame(YCBV_FRAME)
    names = list(f.ground_truth)
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    pf = ParticleFilter(load_meshes(f, names), names, f, np.random.default_rng(0), FilterParams(particles=40))
    k = names.index("025_mug")
    T = gt.copy()
    T[k, :3, :3] = turn_rotations(pf.plane.normal, 12, True)[11] @ gt[k, :3, :3]
    rim = Hypothesis(T, pf.score(T[None])[0])
    yaws = turn_polish(pf, rim, 12, flips=False)
    assert np.dot(yaws.poses[k, :3, 2], gt[k, :3, 2]) < -0.9  # its axis still points down
    upright = turn_polish(pf, rim, 12, flips=True)
    assert np.dot(upright.poses[k, :3, 2], gt[k, :3, 2]) > 0.99
    assert upright.score > max(yaws.score, pf.score(gt[None])[0])


@pytest.mark.parametrize("bad", [-1, 361])
def test_turns_out_of_range_are_refused(bad):
    with pytest.raises(ValueError, match="turns must be in"):
        FilterParams(turns=bad)
