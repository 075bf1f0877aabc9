"""BOP datasets (https://bop.felk.cvut.cz) in and out: scenes read as they come, results as the
BOP challenge CSV.

Layout read::

    DATASET/
      models/obj_NNNNNN.ply          millimetres
      test_targets_bop19.json        optional: [{scene_id, im_id, obj_id, inst_count}, ...]
      SPLIT/SSSSSS/                  e.g. test/000048
        scene_camera.json            {im_id: {cam_K (9), depth_scale [mm per unit]}}
        scene_gt.json                optional: {im_id: [{obj_id, cam_R_m2c (9), cam_t_m2c [mm]}]}
        scene_gt_info.json           optional: {im_id: [{visib_fract, px_count_visib, bbox_obj}]}
        depth/IIIIII.png             16-bit, depth [mm] = value * depth_scale

The depth scale is read per image (1 for a Kinect v1 in mm, 0.1 for YCB-Video in 0.1 mm); a zero
is a missing reading (Kinect v1 holes stay holes). A dataset's camera files (``camera.json``,
``camera_<sensor>.json`` beside models/) give the image sizes of its sensors; a depth image of a
size none gives is read with an `ImageSizeWarning` (one per scene), since the intrinsics may then
not be its own. Rotations as `frame_fields.ROTATION_TOLERANCE` says: rounded ones are projected
onto SO(3) with one `RotationProjectedWarning` per scene file.
Objects are named ``obj_NNNNNN`` and, for further instances of an object in one image,
``obj_NNNNNN_1``, ``obj_NNNNNN_2`` (in the order of scene_gt.json).

Results (the BOP challenge CSV) and a whole split's evaluation: `goalscene.perception.bop_eval`.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from goalscene.domain.errors import InputFileError, SceneFormatError
from goalscene.domain.sidecar_fields import bounded
from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception.frame_fields import (
    ImageSizeWarning,
    check_intrinsics,
    checked_rotation,
    get_field,
    get_number,
    load_json,
    note_projected,
)
from goalscene.perception.frames import Frame, ObjectInfo
from goalscene.perception.png16 import read_png16

TARGETS_FILE = "test_targets_bop19.json"
_NAME = re.compile(r"^obj_(\d+)(?:_(\d+))?$")


def object_name(obj_id: int, instance: int = 0) -> str:
    """``obj_NNNNNN`` for the first instance of `obj_id` in an image, ``obj_NNNNNN_i`` after."""
    base = f"obj_{int(obj_id):06d}"
    return base if instance == 0 else f"{base}_{instance}"


def object_id(name: str) -> int:
    """The BOP obj_id of a name made by `object_name` (SceneFormatError otherwise)."""
    m = _NAME.match(name)
    if m is None:
        raise SceneFormatError(f"object name {name!r} is not a BOP name (obj_NNNNNN[_i])")
    return int(m.group(1))


@dataclass
class BopScene:
    """One BOP scene folder, its JSON files read once; `frame(im_id)` builds each image's Frame."""

    scene_dir: Path
    models_dir: Path
    cameras: dict = field(repr=False)
    poses: dict[int, list[tuple[int, Pose]]] = field(repr=False)  # im_id -> [(obj_id, T_camera_object)]
    info: dict[int, list[dict]] = field(repr=False)
    sizes: frozenset[tuple[int, int]] = frozenset()  # (width, height) the dataset's camera files give; none: unknown
    _noted: set[tuple[int, int]] = field(default_factory=set, repr=False)

    @classmethod
    def open(cls, scene_dir: str | os.PathLike, models_dir: str | os.PathLike | None = None) -> BopScene:
        scene_dir = Path(scene_dir)
        if not scene_dir.is_dir():
            raise InputFileError(f"BOP scene folder {scene_dir} does not exist")
        cams = load_json(scene_dir / "scene_camera.json")
        if not isinstance(cams, dict):
            raise SceneFormatError(f"{scene_dir / 'scene_camera.json'}: the top level must be an object")
        models = Path(models_dir) if models_dir is not None else scene_dir.parent.parent / "models"
        poses = _read_scene_gt(scene_dir / "scene_gt.json")
        info: dict[int, list[dict]] = {}
        info_path = scene_dir / "scene_gt_info.json"
        if info_path.is_file():
            raw = load_json(info_path)
            if not isinstance(raw, dict) or not all(isinstance(v, list) for v in raw.values()):
                raise SceneFormatError(f"{info_path}: must map image ids to lists")
            info = {image_key(k, info_path): v for k, v in raw.items()}
        for k in cams:
            image_key(k, scene_dir / "scene_camera.json")
        return cls(scene_dir, models, cams, poses, info, camera_sizes(scene_dir.parent.parent))

    @property
    def image_ids(self) -> list[int]:
        return sorted(int(k) for k in self.cameras)

    def frame(self, image_id: int) -> Frame:
        """Image `image_id` as a Frame: depth [m], intrinsics, ground truth, model paths, info."""
        key = str(int(image_id))
        cw = f"{self.scene_dir / 'scene_camera.json'}"
        if key not in self.cameras:
            raise SceneFormatError(f"{cw}: no entry for image {key}")
        cam = self.cameras[key]
        try:
            K = np.array(get_field(cam, "cam_K", f"{cw}[{key}]"), dtype=np.float64)
        except (TypeError, ValueError):
            K = np.zeros(0)
        if K.size != 9 or not np.all(np.isfinite(K)):
            raise SceneFormatError(f"{cw}[{key}]: field 'cam_K' must be 9 finite numbers")
        K = K.reshape(3, 3)
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise SceneFormatError(f"{cw}[{key}]: field 'cam_K' needs positive focal lengths, got {K[0, 0]}, {K[1, 1]}")
        scale_mm = get_number(cam, "depth_scale", f"{cw}[{key}]")
        depth_path = self.scene_dir / "depth" / f"{int(image_id):06d}.png"
        if not depth_path.is_file():
            raise InputFileError(f"depth image {depth_path} is missing")
        depth = read_png16(depth_path).astype(np.float32) * np.float32(scale_mm / 1000.0)
        h, w = depth.shape
        if self.sizes and (w, h) not in self.sizes and (w, h) not in self._noted:
            self._noted.add((w, h))
            given = ", ".join(f"{a}x{b}" for a, b in sorted(self.sizes))
            warnings.warn(
                f"{depth_path}: a {w}x{h} depth image, but the dataset's camera files give {given}: "
                f"its intrinsics (scene_camera.json) may not be its own",
                ImageSizeWarning,
                stacklevel=2,
            )
        intrinsics = check_intrinsics(
            CameraIntrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), w, h), f"{cw}[{key}]"
        )
        gt: dict[str, Pose] = {}
        paths: dict[str, Path] = {}
        infos: dict[str, ObjectInfo] = {}
        entries = self.info.get(int(image_id), [])
        counts: dict[int, int] = {}
        for i, (obj_id, T) in enumerate(self.poses.get(int(image_id), [])):
            name = object_name(obj_id, counts.get(obj_id, 0))
            counts[obj_id] = counts.get(obj_id, 0) + 1
            gt[name] = T
            paths[name] = self.models_dir / f"{object_name(obj_id)}.ply"
            if i < len(entries):
                infos[name] = _object_info(entries[i], w, h, f"{self.scene_dir / 'scene_gt_info.json'}[{key}][{i}]")
        scales = dict.fromkeys(paths, 0.001)
        files = (self.scene_dir / "scene_camera.json", self.scene_dir / "scene_gt.json", depth_path)
        return Frame(
            depth,
            intrinsics,
            None,
            gt,
            paths,
            scales,
            source=f"{self.scene_dir}#{key}",
            object_info=infos,
            input_files=(*files, self.scene_dir / "scene_gt_info.json"),
        )

    def with_models(self, frame: Frame, targets: dict[int, int]) -> Frame:
        """`frame` with a model path for every target instance (obj_id -> count) it lacks (a split
        without ground truth names its objects only in the targets file)."""
        paths, scales = dict(frame.model_paths), dict(frame.model_scales)
        for obj_id, n in targets.items():
            for i in range(n):
                name = object_name(obj_id, i)
                if name not in paths:
                    paths[name] = self.models_dir / f"{object_name(obj_id)}.ply"
                    scales[name] = 0.001
        return Frame(
            frame.depth,
            frame.intrinsics,
            frame.T_world_camera,
            dict(frame.ground_truth),
            paths,
            scales,
            frame.source,
            dict(frame.object_info),
            frame.input_files,
        )


def camera_sizes(dataset_dir: Path) -> frozenset[tuple[int, int]]:
    """The (width, height) of every camera file of a BOP dataset (``camera*.json`` in `dataset_dir`).
    A file that is unreadable or gives no size adds none: it is a cross-check, not an input."""
    sizes = set()
    for path in sorted(dataset_dir.glob("camera*.json")):
        try:
            data = load_json(path)
        except (InputFileError, SceneFormatError):
            continue
        if isinstance(data, dict):
            w, h = data.get("width"), data.get("height")
            if isinstance(w, int) and isinstance(h, int) and not isinstance(w, bool) and not isinstance(h, bool):
                sizes.add((w, h))
    return frozenset(sizes)


def image_key(key: str, path: Path | str) -> int:
    """A BOP file's image id key ("12") as an int; SceneFormatError naming `path` if it is not one."""
    try:
        value = int(key)
    except ValueError:
        raise SceneFormatError(f"{path}: image id {key!r} is not an integer") from None
    if value < 0:
        raise SceneFormatError(f"{path}: image id {key!r} is negative")
    return value


def _read_scene_gt(path: Path) -> dict[int, list[tuple[int, Pose]]]:
    """scene_gt.json as im_id -> [(obj_id, T_camera_object [m])]; {} where the file is absent.
    Rotations within tolerance are projected onto SO(3), with one note for the file."""
    if not path.exists():
        return {}
    raw = load_json(path)
    if not isinstance(raw, dict):
        raise SceneFormatError(f"{path}: must map image ids to lists of object poses")
    out: dict[int, list[tuple[int, Pose]]] = {}
    errors: list[float] = []
    for key, entries in raw.items():
        if not isinstance(entries, list):
            raise SceneFormatError(f"{path}[{key}]: must be a list of object poses")
        poses = []
        for i, e in enumerate(entries):
            ew = f"{path}[{key}][{i}]"
            obj_id = get_field(e, "obj_id", ew)
            if isinstance(obj_id, bool) or not isinstance(obj_id, int) or obj_id < 0:
                raise SceneFormatError(f"{ew}: field 'obj_id' must be a non-negative integer, got {obj_id!r}")
            try:
                R = np.array(get_field(e, "cam_R_m2c", ew), dtype=np.float64)
                t = np.array(get_field(e, "cam_t_m2c", ew), dtype=np.float64)
            except (TypeError, ValueError):
                raise SceneFormatError(f"{ew}: 'cam_R_m2c' and 'cam_t_m2c' must be lists of numbers") from None
            if R.size != 9 or t.size != 3 or not np.all(np.isfinite(t)):
                raise SceneFormatError(f"{ew}: 'cam_R_m2c' needs 9 numbers and 'cam_t_m2c' 3 finite ones")
            bounded(tuple((t.reshape(3) / 1000.0).tolist()), f"{ew}: 'cam_t_m2c' [m]")
            R, err = checked_rotation(R.reshape(3, 3), ew, "cam_R_m2c")
            if err > 1e-9:
                errors.append(err)
            poses.append((obj_id, Pose.from_rt(R, t.reshape(3) / 1000.0)))
        out[image_key(key, path)] = poses
    note_projected(str(path), len(errors), max(errors, default=0.0))
    return out


def _object_info(entry, width: int, height: int, where: str) -> ObjectInfo:
    """An ObjectInfo from one scene_gt_info.json entry (fields absent stay unknown)."""
    if not isinstance(entry, dict):
        raise SceneFormatError(f"{where}: must be an object")
    vis = entry.get("visib_fract")
    if vis is not None and (isinstance(vis, bool) or not isinstance(vis, (int, float)) or not 0 <= vis <= 1):
        raise SceneFormatError(f"{where}: field 'visib_fract' must be a number in [0, 1], got {vis!r}")
    px = entry.get("px_count_visib")
    if px is not None and (isinstance(px, bool) or not isinstance(px, (int, float)) or not 0 <= px < 2**31):
        raise SceneFormatError(f"{where}: field 'px_count_visib' must be a pixel count, got {px!r}")
    truncated = False
    bbox = entry.get("bbox_obj")
    if bbox is not None:
        if (
            not isinstance(bbox, list)
            or len(bbox) != 4
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in bbox)
        ):
            raise SceneFormatError(f"{where}: field 'bbox_obj' must be [x, y, w, h], numbers")
        x, y, bw, bh = bbox
        truncated = bool(bw > 0 and bh > 0 and (x < 0 or y < 0 or x + bw > width or y + bh > height))
    return ObjectInfo(None if vis is None else float(vis), truncated, None if px is None else int(px))


def read_bop_frame(
    scene_dir: str | os.PathLike, image_id: int, *, models_dir: str | os.PathLike | None = None
) -> Frame:
    """Image `image_id` of a BOP scene folder (``.../test/000048``) as a Frame; `models_dir`
    defaults to ``models`` two folders above the scene."""
    return BopScene.open(scene_dir, models_dir).frame(image_id)


def write_bop_scene(
    dataset_dir: str | os.PathLike,
    scene_id: int,
    frames: Sequence[Frame],
    obj_ids: dict[str, int],
    *,
    split: str = "test",
    depth_scale: float = 0.1,
) -> Path:
    """Write `frames` as images 0, 1, ... of BOP scene `scene_id` (the layout `BopScene` reads):
    depth PNGs in units of `depth_scale` [mm], poses [mm], the visible fraction and pixel count
    where `Frame.object_info` has them (not the border cut: BOP says it by ``bbox_obj``, the whole
    silhouette's box, which a Frame does not hold), and each object's model (scaled to mm) once into
    ``DATASET/models`` as ``obj_NNNNNN.ply``; `obj_ids` maps the frames' object names to BOP ids."""
    from goalscene.perception.frame_meshes import load_meshes
    from goalscene.perception.png16 import write_png16

    root = Path(dataset_dir)
    scene = root / split / f"{int(scene_id):06d}"
    (scene / "depth").mkdir(parents=True, exist_ok=True)
    (root / "models").mkdir(parents=True, exist_ok=True)
    cams, gts, infos = {}, {}, {}
    for im, f in enumerate(frames):
        for name in f.ground_truth:
            path = root / "models" / f"{object_name(obj_ids[name])}.ply"
            if not path.exists():
                mesh = load_meshes(f, [name])[name]
                mesh.apply_scale(1000.0)
                mesh.export(path)
        units = np.round(f.depth * (1000.0 / depth_scale))
        if units.max() > 65535:
            raise SceneFormatError(f"depth up to {f.depth.max():.2f} m overflows 16 bits at {depth_scale} mm per unit")
        write_png16(scene / "depth" / f"{im:06d}.png", units.astype(np.uint16))
        k = f.intrinsics
        cams[str(im)] = {"cam_K": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0], "depth_scale": depth_scale}
        gts[str(im)] = [
            {
                "obj_id": obj_ids[n],
                "cam_R_m2c": T.rotation.ravel().tolist(),
                "cam_t_m2c": (T.translation * 1000.0).tolist(),
            }
            for n, T in f.ground_truth.items()
        ]
        infos[str(im)] = [_info_entry(f.object_info.get(n)) for n in f.ground_truth]
    for name, data in (("scene_camera", cams), ("scene_gt", gts), ("scene_gt_info", infos)):
        (scene / f"{name}.json").write_text(json.dumps(data))
    return scene


def _info_entry(info: ObjectInfo | None) -> dict:
    if info is None:
        return {}
    out: dict = {}
    if info.visible_fraction is not None:
        out["visib_fract"] = info.visible_fraction
    if info.visible_pixels is not None:
        out["px_count_visib"] = info.visible_pixels
    return out


# --- targets ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImageTargets:
    """The objects to estimate in one image: obj_id -> instance count."""

    scene_id: int
    im_id: int
    objects: dict[int, int]


def read_targets(path: str | os.PathLike) -> list[ImageTargets]:
    """A BOP targets file (``test_targets_bop19.json``) grouped by image, in file order."""
    path = Path(path)
    raw = load_json(path)
    if not isinstance(raw, list) or not raw:
        raise SceneFormatError(f"{path}: must be a non-empty list of targets")
    grouped: dict[tuple[int, int], dict[int, int]] = {}
    for i, t in enumerate(raw):
        tw = f"{path}[{i}]"
        vals = []
        for key in ("scene_id", "im_id", "obj_id", "inst_count"):
            v = get_field(t, key, tw)
            least = 1 if key == "inst_count" else 0
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                kind = "a positive" if least else "a non-negative"
                raise SceneFormatError(f"{tw}: field '{key}' must be {kind} integer, got {v!r}")
            vals.append(v)
        s, im, obj, n = vals
        objs = grouped.setdefault((s, im), {})
        objs[obj] = objs.get(obj, 0) + n
    return [ImageTargets(s, im, objs) for (s, im), objs in grouped.items()]


def target_names(objects: dict[int, int]) -> list[str]:
    """The object names to estimate for targets obj_id -> instance count."""
    return [object_name(obj_id, i) for obj_id, n in objects.items() for i in range(n)]


def split_dir(dataset_dir: str | os.PathLike, split: str) -> Path:
    d = Path(dataset_dir) / split
    if not d.is_dir():
        raise InputFileError(f"BOP split folder {d} does not exist")
    return d


def dataset_targets(
    dataset_dir: str | os.PathLike, split: str, targets: str | os.PathLike | None = None
) -> list[ImageTargets]:
    """What to estimate in a BOP split: the targets file given, else the dataset's
    ``test_targets_bop19.json`` where present, else every ground-truth object of every image."""
    dataset_dir = Path(dataset_dir)
    sdir = split_dir(dataset_dir, split)
    if targets is not None:
        return read_targets(targets)
    if (dataset_dir / TARGETS_FILE).is_file():
        return read_targets(dataset_dir / TARGETS_FILE)
    out = []
    for scene in sorted(p for p in sdir.iterdir() if p.is_dir() and p.name.isdigit()):
        poses = _read_scene_gt(scene / "scene_gt.json")
        for im_id in sorted(poses):
            objs: dict[int, int] = {}
            for obj_id, _ in poses[im_id]:
                objs[obj_id] = objs.get(obj_id, 0) + 1
            if objs:
                out.append(ImageTargets(int(scene.name), im_id, objs))
    return out
