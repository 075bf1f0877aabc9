"""The assignment move (`moves.assignment`): objects sitting at each other's places in a cycle go
back to their own places in one move, and a scene that is right stays as it is. The filter scores
with a hand-made cost (each object's pose error to the truth), so the right answer is known."""

import numpy as np
import pytest
from helpers import pose_cost

from goalscene.perception.filter import FilterParams, Hypothesis, ParticleFilter, moves
from goalscene.perception.frames import load_meshes
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """Three objects side by side, the filter scoring each scene by its pose error to the truth."""
    f = synthetic_frame(
        np.random.default_rng(11), tmp_path_factory.mktemp("assign"), n_objects=3, intrinsics=PRIMESENSE.scaled(0.5)
    )
    names = list(f.ground_truth)
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    score = pose_cost(gt, rotation_scale=0.5, weight=1.0)
    params = FilterParams(particles=50, iterations=1, constraints=False)
    return gt, score, ParticleFilter(load_meshes(f, names), names, f, np.random.default_rng(0), params, scorer=score)


def test_a_cycle_of_misplaced_objects_goes_back_in_one_move(three):
    gt, score, pf = three
    cycle = gt.copy()
    for k in range(3):  # object k where object k + 1 is, orientations kept
        cycle[k, :3, 3] = gt[(k + 1) % 3, :3, 3]
    before = float(score(cycle[None])[0])
    best = moves.assignment(pf, Hypothesis(cycle, before))
    assert best.score > before
    off = [np.linalg.norm(cycle[k, :3, 3] - gt[k, :3, 3]) for k in range(3)]
    assert min(off) > 0.06  # each starts 7-10 cm from its place
    for k in range(3):  # back at its own points (the fits' 10 ICP iterations: within 2.5 cm)
        assert np.linalg.norm(best.poses[k, :3, 3] - gt[k, :3, 3]) < 0.025


def test_a_right_scene_stays_as_it_is(three):
    gt, score, pf = three
    right = moves.assignment(pf, Hypothesis(gt, float(score(gt[None])[0])))
    np.testing.assert_array_equal(right.poses, gt)
