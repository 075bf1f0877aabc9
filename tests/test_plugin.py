"""The perception plugin registry and the ground-truth plugin."""

import numpy as np
import pytest

from goalscene.domain.errors import PerceptionError, SceneFormatError, UnknownChoiceError, UnknownObjectError
from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception.frames import Frame
from goalscene.perception.plugin import (
    GroundTruthEstimator,
    PoseEstimator,
    available_estimators,
    estimate_from_dict,
    estimate_to_dict,
    load_estimator,
    world_camera,
)


def _table_frame(T_world_camera=None):
    """A camera 0.6 m above a table, looking straight down, one object 3 cm above the table."""
    k = CameraIntrinsics(60.0, 60.0, 31.5, 23.5, 64, 48)
    depth = np.full((48, 64), 0.6, np.float32)
    gt = {"a": Pose.from_xyz_rpy([0.01, 0.02, 0.57], [0.1, 0.2, 0.3]), "b": Pose.from_xyz_rpy([-0.05, 0, 0.55])}
    return Frame(depth, k, T_world_camera, gt, {})


def test_both_plugins_are_discovered_by_entry_point():
    eps = available_estimators()
    assert {"particle-filter", "ground-truth"} <= set(eps)
    assert eps["ground-truth"].load() is GroundTruthEstimator
    from goalscene.perception.filter import ParticleFilterEstimator

    assert eps["particle-filter"].load() is ParticleFilterEstimator
    assert isinstance(load_estimator("particle-filter", particles=10, iterations=2), PoseEstimator)


def test_unknown_estimator_lists_the_choices():
    with pytest.raises(UnknownChoiceError, match="ground-truth, particle-filter"):
        load_estimator("nope")


def test_ground_truth_plugin_returns_the_frame_truth_in_both_frames():
    T_wc = Pose.from_xyz_rpy([0.3, 0.0, 1.0], [np.pi, 0, 0.4])
    f = _table_frame(T_wc)
    est = load_estimator("ground-truth").estimate(f, ["b", "a"], np.random.default_rng(0))
    assert [o.name for o in est.objects] == ["b", "a"]
    a = est.get("a")
    assert a.T_camera_object.isclose(f.ground_truth["a"])
    assert a.T_world_object.isclose(T_wc @ f.ground_truth["a"])
    assert est.estimator == "ground-truth"


def test_world_on_the_support_plane_when_the_camera_pose_is_unknown():
    f = _table_frame()
    T_wc = world_camera(f, np.random.default_rng(0))
    # camera 0.6 m above the table, looking down (its z axis along world -z)
    assert np.isclose(T_wc.translation[2], 0.6, atol=1e-3)
    assert np.allclose(T_wc.rotation[:, 2], [0, 0, -1], atol=1e-3)
    est = GroundTruthEstimator().estimate(f, ["a"], np.random.default_rng(0))
    assert np.isclose(est.objects[0].T_world_object.translation[2], 0.03, atol=1e-3)


def test_bad_requests():
    f = _table_frame()
    g = GroundTruthEstimator()
    with pytest.raises(UnknownObjectError, match="valid: a, b"):
        g.estimate(f, ["c"], np.random.default_rng(0))
    with pytest.raises(PerceptionError):
        g.estimate(f, [], np.random.default_rng(0))
    with pytest.raises(PerceptionError):
        g.estimate(f, ["a", "a"], np.random.default_rng(0))


def test_estimate_json_round_trip():
    f = _table_frame(Pose.from_xyz_rpy([0, 0, 1.0], [np.pi, 0, 0]))
    est = GroundTruthEstimator().estimate(f, ["a", "b"], np.random.default_rng(0))
    back = estimate_from_dict(estimate_to_dict(est))
    assert back.T_world_camera.isclose(est.T_world_camera)
    for o, p in zip(est.objects, back.objects):
        assert o.name == p.name and o.T_world_object.isclose(p.T_world_object)


@pytest.mark.parametrize(
    "field,value,words",
    [
        ("T_world_object", float("nan"), "finite"),
        ("T_camera_object", float("inf"), "finite"),
        ("T_world_object", "scale", "orthonormal"),
    ],
)
def test_estimate_with_a_non_rigid_pose_is_a_scene_format_error(field, value, words):
    f = _table_frame(Pose.from_xyz_rpy([0, 0, 1.0], [np.pi, 0, 0]))
    d = estimate_to_dict(GroundTruthEstimator().estimate(f, ["a", "b"], np.random.default_rng(0)))
    m = np.array(d["objects"][1][field])
    if value == "scale":
        m[:3, :3] *= 2.0
    else:
        m[0, 3] = value
    d["objects"][1][field] = m.tolist()
    with pytest.raises(SceneFormatError, match=rf"^est\.json: object 'b' {field}: not a rigid transform .*{words}"):
        estimate_from_dict(d, source="est.json")


@pytest.mark.parametrize(
    "shift,turn,words",
    [(0.005, 0.0, r"off by 5\.0 mm, 0\.00 deg"), (0.0, 0.01, r"off by 0\.0 mm, 0\.57 deg"), (2e-4, 2e-4, None)],
)
def test_an_estimate_whose_two_poses_disagree_is_a_scene_format_error(shift, turn, words):
    f = _table_frame(Pose.from_xyz_rpy([0, 0, 1.0], [np.pi, 0, 0]))
    d = estimate_to_dict(GroundTruthEstimator().estimate(f, ["a", "b"], np.random.default_rng(0)))
    T = Pose(d["objects"][1]["T_camera_object"]) @ Pose.from_xyz_rpy([shift, 0, 0], [0, 0, turn])
    d["objects"][1]["T_camera_object"] = T.to_list()
    if words is None:  # within CHAIN_TOLERANCE: rounding in a hand-edited file
        assert estimate_from_dict(d, source="est.json").objects[1].name == "b"
        return
    with pytest.raises(SceneFormatError, match=rf"^est\.json: object 'b': T_world_object is not .*{words}"):
        estimate_from_dict(d, source="est.json")


@pytest.mark.parametrize(
    "value,words",
    [
        ("abc", r"not a rigid transform \(expected an array of shape \(4, 4\) of numbers, got 'abc'\)"),
        ([[1, 0, 0, 0]] * 3 + [[0, 0, 1]], r"not a rigid transform \(expected an array .* of numbers, got \[\["),
        ([[1e308, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], r"not a rigid transform .*orthonormal"),
        (
            [[1, 0, 0, 1e300], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            r"translation: \[1e\+300, 0\.0, 0\.0\] goes beyond the 100 m",
        ),
    ],
)
def test_an_estimate_pose_that_is_no_matrix_or_beyond_any_scene_is_one_line(value, words, recwarn):
    f = _table_frame(Pose.from_xyz_rpy([0, 0, 1.0], [np.pi, 0, 0]))
    d = estimate_to_dict(GroundTruthEstimator().estimate(f, ["a", "b"], np.random.default_rng(0)))
    d["objects"][0]["T_camera_object"] = value
    with pytest.raises(SceneFormatError, match=rf"^est\.json: object 'a' T_camera_object:? {words}"):
        estimate_from_dict(d, source="est.json")
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]  # no overflow warnings printed


@pytest.mark.parametrize(
    "edit,words",
    [
        (lambda d: d.update(trace=3), "field 'trace' must be a list of numbers, got 3"),
        (lambda d: d.update(trace=[0.5, "x"]), "an entry of field 'trace' must be a finite number, got 'x'"),
        (lambda d: d.update(score="high"), "field 'score' must be a finite number, got 'high'"),
        (lambda d: d.update(estimator=5), "field 'estimator' must be a string, got 5"),
        (
            lambda d: d["objects"][1].update(spread_rotation=[1] * 1000),
            "object 'b' field 'spread_rotation' .*\\.\\.\\.$",
        ),
    ],
)
def test_a_bad_estimate_field_is_named_in_its_message(edit, words):
    f = _table_frame(Pose.from_xyz_rpy([0, 0, 1.0], [np.pi, 0, 0]))
    d = estimate_to_dict(GroundTruthEstimator().estimate(f, ["a", "b"], np.random.default_rng(0)))
    edit(d)
    with pytest.raises(SceneFormatError, match=rf"^est\.json: {words}") as err:
        estimate_from_dict(d, source="est.json")
    assert len(str(err.value)) < 200
