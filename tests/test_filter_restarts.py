"""Restarts (`FilterParams.restarts`): the search and the joint filter run again from scratch and
the best-scoring run goes on; one restart is the filter as it was."""

import numpy as np
import pytest
from helpers import pose_cost

from goalscene.perception.filter import FilterParams, ParticleFilter
from goalscene.perception.frames import load_meshes
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    f = synthetic_frame(
        np.random.default_rng(3), tmp_path_factory.mktemp("restarts"), n_objects=2, intrinsics=PRIMESENSE.scaled(0.25)
    )
    names = list(f.ground_truth)
    gt = np.stack([f.ground_truth[n].matrix for n in names])

    return f, names, load_meshes(f, names), pose_cost(gt, rotation_scale=1.0, weight=1.0)


def _run(frame, restarts: int):
    f, names, meshes, score = frame
    params = FilterParams(particles=16, iterations=6, refine_top=0, restarts=restarts, exchange=False, replace=False)
    return ParticleFilter(meshes, names, f, np.random.default_rng(1), params, scorer=score).run()


def test_the_best_of_the_restarts_goes_on_and_one_restart_is_the_filter_as_before(frame):
    one, two = _run(frame, 1), _run(frame, 2)
    assert len(two.trace) > len(one.trace)  # the second run's iterations are traced too
    assert two.trace[: len(one.trace)] == one.trace  # the first run is the single run itself
    assert two.score >= one.score
    # no traced iteration of either run beats the result (the trace holds each iteration's best; the
    # global moves after the last chunk may raise the result above it, refinement being off here)
    assert two.score >= max(two.trace) - 1e-9
    np.testing.assert_array_equal(_run(frame, 1).T_camera_objects, one.T_camera_objects)


def test_restarts_must_be_at_least_one():
    with pytest.raises(ValueError, match="restarts"):
        FilterParams(restarts=0)
