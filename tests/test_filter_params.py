"""Device-dependent filter defaults (FilterParams.for_device) and the budget knobs they set: the
multi-start's yaws per face (Proposals.canonical) and the fits per move step (moves.best_of_steps)."""

import numpy as np
import pytest
import trimesh

from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception.filter import ParticleFilterEstimator, moves
from goalscene.perception.filter.foreground import Foreground
from goalscene.perception.filter.params import DEVICE_DEFAULTS, FilterParams
from goalscene.perception.filter.proposals import Proposals
from goalscene.perception.filter.shapes import ShapePrior
from goalscene.perception.support import SupportPlane


def test_defaults_follow_the_device():
    cpu, gpu = FilterParams.for_device("cpu"), FilterParams.for_device("cuda:1")
    assert (gpu.particles, gpu.iterations) == (100, 60)
    for key, value in DEVICE_DEFAULTS["cpu"].items():
        assert getattr(cpu, key) == value
    assert cpu.particles * cpu.iterations < gpu.particles * gpu.iterations
    assert FilterParams.for_device("cuda").start_yaws == FilterParams().start_yaws  # unset fields: the class's


def test_options_override_the_device_defaults_and_none_is_ignored():
    p = FilterParams.for_device("cpu", particles=12, iterations=None, start_yaws=3)
    assert (p.particles, p.iterations, p.start_yaws) == (12, DEVICE_DEFAULTS["cpu"]["iterations"], 3)
    with pytest.raises(ValueError, match="start_yaws"):
        FilterParams.for_device("cpu", start_yaws=0)


def test_the_estimator_takes_its_devices_defaults():
    est = ParticleFilterEstimator(device="cpu", particles=10)
    assert est.params == FilterParams.for_device("cpu", particles=10)
    assert est.params.start_yaws == DEVICE_DEFAULTS["cpu"]["start_yaws"]


def _proposals(params: FilterParams, max_depth: float | None = None) -> Proposals:
    box = trimesh.creation.box(extents=(0.06, 0.04, 0.10))
    prior = ShapePrior.of(box, "cpu")
    plane = SupportPlane(np.array([0.0, -1.0, 0.0]), 0.1, 1.0, Pose(np.eye(4)))  # y = 0.1 m below the camera
    cells = np.array([[0.0, 0.05, 0.7], [0.01, 0.06, 0.7], [0.0, 0.07, 0.71]])
    fg = Foreground(points=cells, cells=cells, labels=np.zeros(len(cells), dtype=int), centres=cells[:1])
    K = CameraIntrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    return Proposals(params, [prior], plane, K, fg, np.random.default_rng(0), max_depth)


def test_uniform_proposals_stay_within_the_frames_depth():
    """Rays grazing the plane (just below the horizon here) meet it tens of metres out: without a
    bound, uniform positions land there (x past 0.5 PARK reads as parked: exempt, invisible)."""
    from goalscene.perception.filter.params import parked

    params = FilterParams(data_fraction=0.0, resting_fraction=0.0)
    free = _proposals(params).draw(0, 4000)
    assert free[:, 2, 3].max() > 10.0
    bounded = _proposals(params, max_depth=1.5).draw(0, 4000)
    assert bounded[:, 2, 3].max() <= 1.5 and bounded[:, 2, 3].min() >= 0.2
    assert not parked(bounded[:, None]).any()


@pytest.mark.parametrize("yaws", [1, 2, 3])
def test_canonical_poses_per_yaw(yaws):
    """Each box face down at `start_yaws` turns: 6 * yaws poses over low cells (none stacked), five
    times that with a shift (each also shifted four ways)."""
    prop = _proposals(FilterParams(start_yaws=yaws))
    T = prop.canonical(0, prop.foreground.cells)
    assert T.shape == (6 * yaws, 4, 4)
    assert prop.canonical(0, prop.foreground.cells, yaws=2).shape == (12, 4, 4)  # an explicit count wins
    assert prop.canonical(0, prop.foreground.cells, shift=0.5).shape == (5 * 6 * yaws, 4, 4)


@pytest.mark.parametrize("fraction", [0.25, 1.0])
def test_shifted_poses_move_along_the_level_axes_by_the_half_extent(fraction):
    """`Proposals.shifted`: each pose moved both ways along its two most level model axes, within
    the plane, by the given fraction of the box's half extent along that axis; turned alike."""
    prop = _proposals(FilterParams(start_yaws=1))
    T = prop.canonical(0, prop.foreground.cells)
    out = prop.shifted(0, T, fraction).reshape(6, 4, 4, 4)
    nrm, half = prop.plane.normal, np.array([0.03, 0.02, 0.05])  # the 6 x 4 x 10 cm box
    for pose, moved in zip(T, out):
        assert np.allclose(moved[:, :3, :3], pose[:3, :3])  # turned alike
        step = moved[:, :3, 3] - pose[:3, 3]
        assert np.allclose(step @ nrm, 0.0, atol=1e-9)  # within the plane: still resting
        assert np.allclose(step[:2], -step[2:])  # both ways
        level = np.argsort(np.abs(pose[:3, :3].T @ nrm))[:2]  # the model axes most nearly level
        for i, s in zip(level, step[:2]):
            assert np.linalg.norm(s) == pytest.approx(fraction * half[i], rel=1e-6)
            assert abs(s @ pose[:3, i]) == pytest.approx(np.linalg.norm(s), rel=1e-6)  # along that axis
    with pytest.raises(ValueError, match="start_shift"):
        FilterParams(start_shift=1.5)


class _FakeFilter:
    """What best_of_steps uses of a ParticleFilter: params, priors, score and icp (recorded)."""

    def __init__(self, params: FilterParams) -> None:
        self.params, self.priors, self.fitted = params, [None, None], []

    def score(self, T, parts=None):
        return -np.abs(T[:, 0, 0, 3])  # the nearer object 0 is to x = 0, the better

    def icp(self, T, iterations=None, movable=None):
        self.fitted.append(len(T))
        return T


@pytest.mark.parametrize("fits", [1, 2, 3])
def test_a_move_step_fits_its_move_fits_best(fits):
    pf = _FakeFilter(FilterParams(move_fits=fits))
    cand = np.tile(np.eye(4), (10, 2, 1, 1))
    cand[:, 0, 0, 3] = np.linspace(0.5, -0.4, 10)
    out = moves.best_of_steps(pf, [moves.Step(cand, 0, True), moves.Step(cand, 1, False)])
    assert pf.fitted == [fits]  # one ICP call for the fitted step's `fits` best
    assert out[0][0, 0, 3] == out[1][0, 0, 3] == pytest.approx(-0.0)


def test_the_command_lines_help_quotes_the_device_defaults():
    """The options' help names the defaults without importing the filter (kept in step here)."""
    import argparse

    from goalscene.perception.cmd_options import add_estimator_options

    parser = argparse.ArgumentParser()
    add_estimator_options(parser)
    helps = {a.dest: a.help for a in parser._actions}
    for key in ("particles", "iterations"):
        cpu, cuda = DEVICE_DEFAULTS["cpu"][key], DEVICE_DEFAULTS["cuda"][key]
        assert f"{cpu} on the CPU, {cuda} on CUDA" in helps[key]
