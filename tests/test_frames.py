"""Frame folder and BOP readers: round trips and each kind of bad input."""

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import YCBV_FRAME as YCBV

from goalscene.domain.errors import InputFileError, ObservationError, SceneFormatError
from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception import frames as fr


def _frame(rng, h=24, w=32):
    depth = rng.uniform(0.4, 1.2, size=(h, w)).astype(np.float32)
    depth[3, 4] = 0.0
    k = CameraIntrinsics(40.0, 41.0, w / 2, h / 2, w, h)
    gt = {"a": Pose.from_xyz_rpy([0.1, -0.02, 0.7], [0.3, -0.2, 1.0]), "b": Pose.from_xyz_rpy([0, 0, 0.5])}
    return fr.Frame(depth, k, Pose.from_xyz_rpy([1, 0, 1.2], [0, 0.5, 0]), gt, {"a": Path("/tmp/a.obj")})


def test_png16_codec_round_trip_without_pillow(tmp_path, monkeypatch):
    img = np.random.default_rng(0).integers(0, 65536, size=(17, 23)).astype(np.uint16)
    fr.write_png16(tmp_path / "x.png", img)
    assert np.array_equal(fr.read_png16(tmp_path / "x.png"), img)
    monkeypatch.setitem(__import__("sys").modules, "PIL", None)
    assert np.array_equal(fr.read_png16(tmp_path / "x.png"), img)


@pytest.mark.parametrize("scale", [0.0001, None])
def test_frame_round_trip(tmp_path, scale):
    f = _frame(np.random.default_rng(1))
    fr.write_frame(f, tmp_path / "f", depth_scale=scale)
    g = fr.read_frame(tmp_path / "f")
    tol = 0.5e-4 + 1e-7 if scale else 0.0
    assert np.max(np.abs(g.depth - f.depth)) <= tol
    assert g.depth[3, 4] == 0.0
    assert g.intrinsics.fx == 40.0 and g.intrinsics.width == 32
    assert g.T_world_camera.isclose(f.T_world_camera)
    assert set(g.ground_truth) == {"a", "b"} and g.ground_truth["a"].isclose(f.ground_truth["a"])
    assert g.model_paths["a"] == Path("/tmp/a.obj").resolve()


def test_reads_the_ycbv_frame():
    f = fr.read_frame(YCBV)
    assert f.depth.shape == (480, 640) and f.T_world_camera is None
    assert set(f.ground_truth) == {"009_gelatin_box", "025_mug", "061_foam_brick"}
    assert 0.8 < np.mean(f.depth > 0) < 0.95
    assert all(p.is_file() for p in f.model_paths.values())


def _write(tmp_path, meta, depth=None):
    d = tmp_path / "bad"
    d.mkdir(exist_ok=True)
    (d / "frame.json").write_text(json.dumps(meta) if isinstance(meta, dict) else meta)
    if depth is not None:
        np.save(d / "depth.npy", depth)
    return d


GOOD = {"width": 4, "height": 3, "intrinsics": {"fx": 5, "fy": 5, "cx": 2, "cy": 1.5}, "depth": "depth.npy"}


@pytest.mark.parametrize(
    "change, field",
    [
        ({"width": None}, "width"),
        ({"width": 5}, "width"),
        ({"intrinsics": {"fx": 5, "fy": 5, "cx": 2}}, "cy"),
        ({"intrinsics": {"fx": -1, "fy": 5, "cx": 2, "cy": 1}}, "fx"),
        ({"T_world_camera": [[1, 0], [0, 1]]}, r"T_world_camera' must be a 4x4 rigid transform \(got \[\[1, 0\]"),
        ({"T_world_camera": [[1, 0, 0, 0]] * 3 + [[1]]}, r"T_world_camera' must be .* \(got \[\[1, 0, 0, 0\]"),
        ({"T_world_camera": np.diag([1, 1, 1, 2]).tolist()}, "T_world_camera' .*last row"),
        ({"T_world_camera": [[1, 0, 0, 1e300], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "beyond the 100 m"),
        ({"objects": [{"name": "x", "T_camera_object": np.diag([2, 1, 1, 1]).tolist()}]}, "T_camera_object"),
        ({"objects": [{"mesh": "x.obj"}]}, "name"),
        ({"objects": {"name": "x"}}, "objects"),
    ],
)
def test_bad_fields_name_the_field(tmp_path, change, field):
    meta = {**GOOD, **change}
    meta = {k: v for k, v in meta.items() if v is not None}
    d = _write(tmp_path, meta, np.ones((3, 4), np.float32))
    with pytest.raises(SceneFormatError, match=field):
        fr.read_frame(d)


def test_missing_files_and_bad_depth(tmp_path):
    with pytest.raises(InputFileError):
        fr.read_frame(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputFileError, match="frame.json"):
        fr.read_frame(tmp_path / "empty")
    d = _write(tmp_path, GOOD)
    with pytest.raises(InputFileError, match="depth"):
        fr.read_frame(d)
    d = _write(tmp_path, "{not json")
    with pytest.raises(SceneFormatError, match="JSON"):
        fr.read_frame(d)
    d = _write(tmp_path, GOOD, np.full((3, 4), np.nan, np.float32))
    with pytest.raises(ObservationError):
        fr.read_frame(d)
    d = _write(tmp_path, {**GOOD, "depth": "depth.png"})
    (d / "depth.png").write_bytes(b"garbage")
    with pytest.raises(SceneFormatError, match="depth_scale"):
        fr.read_frame(d)
    d = _write(tmp_path, {**GOOD, "depth": "depth.png", "depth_scale": 0.001})
    with pytest.raises(SceneFormatError, match="PNG"):
        fr.read_frame(d)


def test_bop_scene(tmp_path):
    rng = np.random.default_rng(2)
    scene = tmp_path / "ds" / "test" / "000048"
    (scene / "depth").mkdir(parents=True)
    depth_units = rng.integers(4000, 9000, size=(6, 8)).astype(np.uint16)
    fr.write_png16(scene / "depth" / "000003.png", depth_units)
    K = [500.0, 0, 4.0, 0, 510.0, 3.0, 0, 0, 1]
    (scene / "scene_camera.json").write_text(json.dumps({"3": {"cam_K": K, "depth_scale": 0.1}}))
    R = Pose.from_xyz_rpy([0, 0, 0], [0.1, 0.2, 0.3]).rotation
    gt = [
        {"obj_id": 5, "cam_R_m2c": R.ravel().tolist(), "cam_t_m2c": [10.0, -20.0, 700.0]},
        {"obj_id": 5, "cam_R_m2c": np.eye(3).ravel().tolist(), "cam_t_m2c": [0, 0, 800.0]},
    ]
    (scene / "scene_gt.json").write_text(json.dumps({"3": gt}))
    f = fr.load_frame(f"{scene}:3")
    assert np.allclose(f.depth, depth_units * 0.0001, atol=1e-6)
    assert f.intrinsics.fy == 510.0 and f.intrinsics.cx == 4.0
    assert set(f.ground_truth) == {"obj_000005", "obj_000005_1"}
    assert np.allclose(f.ground_truth["obj_000005"].translation, [0.01, -0.02, 0.7])
    assert np.allclose(f.ground_truth["obj_000005"].rotation, R)
    assert f.model_paths["obj_000005"] == tmp_path / "ds" / "models" / "obj_000005.ply"
    assert f.mesh_scale("obj_000005") == 0.001
    with pytest.raises(SceneFormatError, match="image 4"):
        fr.read_bop_frame(scene, 4)
    with pytest.raises(InputFileError):
        fr.read_bop_frame(tmp_path / "none", 0)


def test_load_meshes_reads_each_file_once_and_again_when_it_changes(tmp_path, monkeypatch):
    import os

    import trimesh

    from goalscene.domain.errors import UnknownObjectError

    path = tmp_path / "box.obj"
    trimesh.creation.box((0.1, 0.2, 0.3)).export(path)
    f = fr.Frame(
        np.ones((4, 4), np.float32),
        CameraIntrinsics(4.0, 4.0, 2.0, 2.0, 4, 4),
        model_paths={"a": path, "b": path, "gone": tmp_path / "gone.obj", "bad": tmp_path / "bad.obj"},
        model_scales={"b": 0.5},
    )
    (tmp_path / "bad.obj").write_bytes(b"\x00garbage")
    reads = []
    real_load = trimesh.load
    monkeypatch.setattr(trimesh, "load", lambda *a, **k: reads.append(a[0]) or real_load(*a, **k))
    m = fr.load_meshes(f, ["a", "b"])
    assert len(reads) == 1  # one file, parsed once
    assert np.allclose(m["a"].extents, [0.1, 0.2, 0.3]) and np.allclose(m["b"].extents, [0.05, 0.1, 0.15])
    m["a"].apply_scale(10.0)  # a caller's change stays with its copy
    assert np.allclose(fr.load_meshes(f, ["a"])["a"].extents, [0.1, 0.2, 0.3]) and len(reads) == 1
    trimesh.creation.box((0.4, 0.4, 0.4)).export(path)
    os.utime(path, ns=(1, 1))  # a new version of the file, even within the clock's resolution
    assert np.allclose(fr.load_meshes(f, ["a"])["a"].extents, [0.4, 0.4, 0.4]) and len(reads) == 2
    with pytest.raises(InputFileError, match="gone"):
        fr.load_meshes(f, ["gone"])
    with pytest.raises(SceneFormatError, match="bad.obj"):
        fr.load_meshes(f, ["bad"])
    with pytest.raises(UnknownObjectError, match="nothing"):
        fr.load_meshes(f, ["nothing"])
