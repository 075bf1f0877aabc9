"""The BOP reader on data as it comes: rounded rotations, visibility info, targets, depth scales."""

import json
import warnings

import numpy as np
import pytest

from goalscene.cli import main
from goalscene.domain.errors import SceneFormatError
from goalscene.domain.types import Pose
from goalscene.perception import bop
from goalscene.perception.frames import ROTATION_TOLERANCE, RotationProjectedWarning, write_png16

K = [500.0, 0, 4.0, 0, 510.0, 3.0, 0, 0, 1]


def _rounded(R: np.ndarray, off: float) -> np.ndarray:
    """R with its entries perturbed so that R R^T is about `off` from the identity (a rounded file)."""
    D = np.zeros((3, 3))
    D[0, 0], D[1, 2] = off / 2, -off / 3
    return R + D @ R


def _scene(tmp_path, entries, *, depth_scale=1.0, info=None, units=None):
    scene = tmp_path / "lmo" / "test" / "000002"
    (scene / "depth").mkdir(parents=True, exist_ok=True)
    if units is None:
        units = np.full((6, 8), 700, np.uint16)
    write_png16(scene / "depth" / "000000.png", units)
    (scene / "scene_camera.json").write_text(json.dumps({"0": {"cam_K": K, "depth_scale": depth_scale}}))
    (scene / "scene_gt.json").write_text(json.dumps({"0": entries}))
    if info is not None:
        (scene / "scene_gt_info.json").write_text(json.dumps({"0": info}))
    return scene


def _entry(R, t=(10.0, -20.0, 700.0), obj_id=1):
    return {"obj_id": obj_id, "cam_R_m2c": np.asarray(R).ravel().tolist(), "cam_t_m2c": list(t)}


def test_the_lmo_rounding_case_is_projected_with_one_note(tmp_path):
    R = Pose.from_xyz_rpy([0, 0, 0], [0.4, -0.3, 1.2]).rotation
    bad = _rounded(R, 2e-3)
    off = np.abs(bad @ bad.T - np.eye(3)).max()
    assert 1e-3 < off < ROTATION_TOLERANCE  # the size LM-O's files show
    scene = _scene(tmp_path, [_entry(bad), _entry(bad, obj_id=5)])
    with pytest.warns(RotationProjectedWarning, match=r"2 rotation\(s\)") as notes:
        f = bop.read_bop_frame(scene, 0)
    assert len(notes) == 1  # one note for the file, not one per pose
    got = f.ground_truth["obj_000001"].rotation
    assert np.allclose(got @ got.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(got), 1.0)
    assert np.abs(got - R).max() < 2e-3  # the nearest rotation: back near the unrounded one
    assert np.allclose(f.ground_truth["obj_000005"].translation, [0.01, -0.02, 0.7])


def test_exact_rotations_give_no_note(tmp_path):
    scene = _scene(tmp_path, [_entry(np.eye(3))])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bop.read_bop_frame(scene, 0)


def test_a_depth_image_of_a_size_no_camera_file_gives_is_noted_once_per_scene(tmp_path, capsys):
    scene = _scene(tmp_path, [_entry(np.eye(3))])  # 8x6 depth
    dataset = scene.parent.parent
    (dataset / "camera_uw.json").write_text(json.dumps({"width": 640, "height": 480}))
    (dataset / "camera_broken.json").write_text("{")  # a cross-check only: an unreadable one adds nothing
    opened = bop.BopScene.open(scene)
    assert opened.sizes == {(640, 480)}
    with pytest.warns(bop.ImageSizeWarning, match=r"000000\.png: a 8x6 depth image, but .* give 640x480") as notes:
        opened.frame(0)
        opened.frame(0)
    assert len(notes) == 1
    out = ["--out", str(tmp_path / "e.json")]
    rc = main(["perceive", f"{scene}:0", "--objects", "obj_000001", "--estimator", "ground-truth", "--quiet", *out])
    assert "goalscene: note: " in capsys.readouterr().err and rc == 3  # the note, then: no model file
    (dataset / "camera_cmu.json").write_text(json.dumps({"width": 8, "height": 6}))  # a second sensor's size
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bop.read_bop_frame(scene, 0)


def test_a_rotation_beyond_the_tolerance_is_a_one_line_error(tmp_path, capsys):
    R = Pose.from_xyz_rpy([0, 0, 0], [0.4, -0.3, 1.2]).rotation
    scene = _scene(tmp_path, [_entry(_rounded(R, 5e-2))])
    with pytest.raises(SceneFormatError, match="cam_R_m2c") as exc:
        bop.read_bop_frame(scene, 0)
    assert "\n" not in str(exc.value) and "scene_gt.json[0][0]" in str(exc.value)
    rc = main(["perceive", f"{scene}:0", "--objects", "obj_000001", "--out", str(tmp_path / "x.json")])
    err = capsys.readouterr().err
    assert rc == 5 and err.count("\n") == 1 and "Traceback" not in err
    mirror = np.diag([1.0, 1.0, -1.0])  # orthonormal, but a reflection
    scene = _scene(tmp_path, [_entry(mirror)])
    with pytest.raises(SceneFormatError, match="det"):
        bop.read_bop_frame(scene, 0)


def test_visible_fraction_border_cut_and_kinect_depth_as_data(tmp_path):
    units = np.full((6, 8), 812, np.uint16)
    units[2:4, 3:6] = 0  # Kinect v1 holes
    info = [
        {"visib_fract": 0.25, "px_count_visib": 9, "bbox_obj": [-3, 1, 6, 4]},  # cut by the left border
        {"visib_fract": 1.0, "px_count_visib": 30, "bbox_obj": [1, 1, 5, 4]},
    ]
    scene = _scene(tmp_path, [_entry(np.eye(3)), _entry(np.eye(3), obj_id=1)], depth_scale=1.0, info=info, units=units)
    f = bop.read_bop_frame(scene, 0)
    assert f.depth[0, 0] == pytest.approx(0.812) and np.all(f.depth[2:4, 3:6] == 0)  # 1 mm units, holes kept
    a, b = f.object_info["obj_000001"], f.object_info["obj_000001_1"]
    assert a.visible_fraction == 0.25 and a.truncated and a.visible_pixels == 9
    assert b.visible_fraction == 1.0 and not b.truncated
    assert f.model_paths["obj_000001_1"] == f.model_paths["obj_000001"]  # two instances, one model
    # YCB-Video stores 0.1 mm per unit
    (scene / "scene_camera.json").write_text(json.dumps({"0": {"cam_K": K, "depth_scale": 0.1}}))
    assert bop.read_bop_frame(scene, 0).depth[0, 0] == pytest.approx(0.0812)


def test_targets_file_grouped_by_image_and_the_default_targets(tmp_path):
    scene = _scene(tmp_path, [_entry(np.eye(3)), _entry(np.eye(3), obj_id=1), _entry(np.eye(3), obj_id=8)])
    dataset = scene.parent.parent
    assert [(t.scene_id, t.im_id, t.objects) for t in bop.dataset_targets(dataset, "test")] == [(2, 0, {1: 2, 8: 1})]
    targets = [
        {"scene_id": 2, "im_id": 0, "obj_id": 8, "inst_count": 1},
        {"scene_id": 2, "im_id": 0, "obj_id": 1, "inst_count": 1},
    ]
    (dataset / bop.TARGETS_FILE).write_text(json.dumps(targets))
    got = bop.dataset_targets(dataset, "test")
    assert len(got) == 1 and got[0].objects == {8: 1, 1: 1}
    assert bop.target_names(got[0].objects) == ["obj_000008", "obj_000001"]
    (tmp_path / "bad.json").write_text(json.dumps([{"scene_id": 2, "im_id": 0, "obj_id": -1, "inst_count": 1}]))
    with pytest.raises(SceneFormatError, match="obj_id"):
        bop.read_targets(tmp_path / "bad.json")


def test_object_names_round_trip():
    assert bop.object_name(12) == "obj_000012" and bop.object_name(12, 2) == "obj_000012_2"
    assert bop.object_id("obj_000012_2") == 12
    with pytest.raises(SceneFormatError, match="BOP name"):
        bop.object_id("mug")


def test_write_bop_scene_round_trips_through_the_reader(tmp_path):
    from goalscene.perception.frames import ObjectInfo
    from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame

    f = synthetic_frame(np.random.default_rng(4), tmp_path / "m", n_objects=2, intrinsics=PRIMESENSE.scaled(0.25))
    names = list(f.ground_truth)
    f = type(f)(
        f.depth,
        f.intrinsics,
        None,
        f.ground_truth,
        f.model_paths,
        {},
        object_info={names[0]: ObjectInfo(0.4, False, 77)},
    )
    scene = bop.write_bop_scene(tmp_path / "ds", 3, [f], {names[0]: 7, names[1]: 2}, depth_scale=0.1)
    g = bop.read_bop_frame(scene, 0)
    assert np.max(np.abs(g.depth - f.depth)) <= 0.5e-4 + 1e-7  # 0.1 mm units
    assert vars(g.intrinsics) == vars(f.intrinsics)
    for name, bop_name in ((names[0], "obj_000007"), (names[1], "obj_000002")):
        assert g.ground_truth[bop_name].isclose(f.ground_truth[name], atol=1e-9)
        from goalscene.perception.frames import load_meshes

        a, b = load_meshes(f, [name])[name], load_meshes(g, [bop_name])[bop_name]  # mm on disk, metres read
        assert np.allclose(a.vertices, b.vertices, atol=1e-6)
    assert g.object_info["obj_000007"] == ObjectInfo(0.4, False, 77)
    assert g.object_info["obj_000002"] == ObjectInfo()
