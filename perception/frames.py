"""Recorded depth frames: the goalscene frame folder and BOP scenes, read and written.

Frame folder (one recorded view), e.g. ``data/ycbv/000001`` (vendored in the repository)::

    FRAME/
      frame.json      required
      depth.png       16-bit grayscale PNG, metres = value * depth_scale, 0 = no reading
      (or depth.npy)  float32 (H, W) in metres, 0 or NaN = no reading

``frame.json`` fields:

- ``width``, ``height`` (int, pixels; must match the depth image), required;
- ``intrinsics``: ``{fx, fy, cx, cy}`` (pixels), required;
- ``depth_scale`` (float, metres per PNG unit), required when the depth is a PNG;
- ``depth`` (str, optional): the depth file name relative to the folder (default: ``depth.png``,
  else ``depth.npy``);
- ``T_world_camera`` (4x4 list, optional): the camera pose in the robot base frame, where known;
- ``objects`` (list, optional): ``{name, mesh, T_camera_object}`` for each object with ground truth;
  ``mesh`` is relative to the frame folder (metres, model frame of the pose); ``T_camera_object``
  (4x4) may be omitted for an object whose model is known but whose pose is not.

BOP scenes (https://bop.felk.cvut.cz) are read by `goalscene.perception.bop` (`read_bop_frame`
here forwards to it): poses in metres, models in millimetres on disk (`Frame.model_scales`), the
visible fraction and border cut of each object in `Frame.object_info`.

Rotations, field checks and JSON reading: `perception.frame_fields` (rotations within
`ROTATION_TOLERANCE` of orthonormal are projected onto SO(3), with a `RotationProjectedWarning`).
Meshes of a frame's objects: `perception.frame_meshes.load_meshes`; safe writes:
`domain.fileio`. Those names, and the 16-bit PNG codec (`perception.png16`), are importable from
here too.

Errors: a missing file raises `InputFileError`; a bad field `SceneFormatError` naming the field;
a depth with no valid pixel `ObservationError`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from goalscene.domain.errors import InputFileError, ObservationError, SceneFormatError
from goalscene.domain.fileio import atomic_write, make_folder
from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception.frame_fields import (
    ROTATION_NOTE,
    ROTATION_TOLERANCE,
    RotationProjectedWarning,
    check_intrinsics,
    get_field,
    get_number,
    get_pose,
    load_json,
    note_projected,
)
from goalscene.perception.frame_meshes import load_meshes
from goalscene.perception.png16 import read_png16, write_png16

__all__ = [
    "ROTATION_NOTE",
    "ROTATION_TOLERANCE",
    "Frame",
    "ObjectInfo",
    "RotationProjectedWarning",
    "atomic_write",
    "check_outputs",
    "load_frame",
    "load_meshes",
    "make_folder",
    "read_bop_frame",
    "read_frame",
    "read_png16",
    "write_frame",
    "write_png16",
]


@dataclass(frozen=True)
class ObjectInfo:
    """What a dataset says of one object instance in one image, besides its pose.

    visible_fraction: the share of the object's silhouette not occluded (BOP ``visib_fract``),
    or None where unknown; truncated: its silhouette reaches past the image border (BOP
    ``bbox_obj`` beyond the image); visible_pixels: BOP ``px_count_visib`` (None where unknown).
    """

    visible_fraction: float | None = None
    truncated: bool = False
    visible_pixels: int | None = None


@dataclass(frozen=True, eq=False)
class Frame:
    """One depth view: `depth` (H, W) float32 [m] (0 = no reading), the camera, what is known.

    `ground_truth` maps object name to T_camera_object; `model_paths` maps object name to its mesh
    file, `model_scales` to the factor that brings that mesh into metres (1 unless BOP);
    `object_info` what the dataset says of an object's visibility (where it says anything);
    `input_files` the files it was read from (besides its meshes), which no output may replace.
    """

    depth: np.ndarray
    intrinsics: CameraIntrinsics
    T_world_camera: Pose | None = None
    ground_truth: dict[str, Pose] = field(default_factory=dict)
    model_paths: dict[str, Path] = field(default_factory=dict)
    model_scales: dict[str, float] = field(default_factory=dict)
    source: str = ""
    object_info: dict[str, ObjectInfo] = field(default_factory=dict)
    input_files: tuple[Path, ...] = ()

    def __post_init__(self) -> None:
        d = np.array(self.depth, dtype=np.float32, copy=True)
        if d.ndim != 2 or d.shape != (self.intrinsics.height, self.intrinsics.width):
            raise ObservationError(
                f"depth of shape {d.shape} does not match the intrinsics "
                f"({self.intrinsics.height}, {self.intrinsics.width})"
            )
        d[~np.isfinite(d) | (d < 0)] = 0.0
        if not np.any(d > 0):
            raise ObservationError(f"the depth image {self.source or ''} has no valid pixel".replace("  ", " "))
        d.setflags(write=False)
        object.__setattr__(self, "depth", d)

    @property
    def names(self) -> tuple[str, ...]:
        """Every object this frame knows (ground truth or model)."""
        return tuple(dict.fromkeys([*self.model_paths, *self.ground_truth]))

    def mesh_scale(self, name: str) -> float:
        return float(self.model_scales.get(name, 1.0))


# --- frame folder -----------------------------------------------------------------------------


def read_frame(folder: str | os.PathLike) -> Frame:
    """Read a frame folder (see the module docstring) into a `Frame`."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputFileError(f"frame folder {folder} does not exist")
    meta_path = folder / "frame.json"
    if not meta_path.is_file():
        raise InputFileError(f"{meta_path} is missing")
    meta = load_json(meta_path)
    where = str(meta_path)
    if not isinstance(meta, dict):
        raise SceneFormatError(f"{where}: the top level must be an object")
    width = get_field(meta, "width", where)
    height = get_field(meta, "height", where)
    for key, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise SceneFormatError(f"{where}: field '{key}' must be a positive integer, got {v!r}")
    intr = get_field(meta, "intrinsics", where)
    iw = f"{where}: intrinsics"
    intrinsics = CameraIntrinsics(
        get_number(intr, "fx", iw),
        get_number(intr, "fy", iw),
        get_number(intr, "cx", iw, False),
        get_number(intr, "cy", iw, False),
        width,
        height,
    )
    check_intrinsics(intrinsics, iw)

    if "depth" in meta:
        name = meta["depth"]
        if not isinstance(name, str):
            raise SceneFormatError(f"{where}: field 'depth' must be a file name")
        depth_path = folder / name
    else:
        depth_path = folder / "depth.png"
        if not depth_path.exists() and (folder / "depth.npy").exists():
            depth_path = folder / "depth.npy"
    if not depth_path.is_file():
        raise InputFileError(f"depth image {depth_path} is missing")
    if depth_path.suffix == ".npy":
        try:
            depth = np.load(depth_path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise SceneFormatError(f"{depth_path}: not a readable .npy array ({exc})") from None
        if not (np.issubdtype(depth.dtype, np.integer) or np.issubdtype(depth.dtype, np.floating)):
            raise SceneFormatError(f"{depth_path}: depth must be real numbers [m], not {depth.dtype}")
        depth = np.asarray(depth, dtype=np.float32)
    else:
        scale = get_number(meta, "depth_scale", where)
        depth = read_png16(depth_path).astype(np.float32) * np.float32(scale)
    if depth.shape != (height, width):
        raise SceneFormatError(
            f"{where}: width/height {width}x{height} do not match the depth image {depth.shape[::-1]}"
        )

    projected: list[float] = []
    T_world_camera = None
    if meta.get("T_world_camera") is not None:
        T_world_camera = get_pose(meta["T_world_camera"], where, "T_world_camera", projected)

    gt: dict[str, Pose] = {}
    models: dict[str, Path] = {}
    objects = meta.get("objects", [])
    if not isinstance(objects, list):
        raise SceneFormatError(f"{where}: field 'objects' must be a list")
    for i, obj in enumerate(objects):
        ow = f"{where}: objects[{i}]"
        name = get_field(obj, "name", ow)
        if not isinstance(name, str) or not name:
            raise SceneFormatError(f"{ow}: field 'name' must be a non-empty string")
        if name in gt or name in models:
            raise SceneFormatError(f"{ow}: duplicate object name {name!r}")
        if obj.get("mesh") is not None:
            if not isinstance(obj["mesh"], str):
                raise SceneFormatError(f"{ow}: field 'mesh' must be a path")
            models[name] = (folder / obj["mesh"]).resolve()
        if obj.get("T_camera_object") is not None:
            gt[name] = get_pose(obj["T_camera_object"], ow, "T_camera_object", projected)
    note_projected(where, len(projected), max(projected, default=0.0))
    return Frame(
        depth, intrinsics, T_world_camera, gt, models, {}, source=str(folder), input_files=(meta_path, depth_path)
    )


def write_frame(frame: Frame, folder: str | os.PathLike, *, depth_scale: float | None = 0.0001) -> Path:
    """Write `frame` as a frame folder; a 16-bit PNG at `depth_scale` [m/unit], or .npy if None.

    Model paths are stored relative to the folder where possible. Returns the folder.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    k = frame.intrinsics
    meta: dict = {
        "width": k.width,
        "height": k.height,
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
    }
    if depth_scale is None:
        meta["depth"] = "depth.npy"
        atomic_write(folder / "depth.npy", lambda p: np.save(p.open("wb"), frame.depth.astype(np.float32)))
    else:
        meta["depth"] = "depth.png"
        meta["depth_scale"] = float(depth_scale)
        units = np.round(frame.depth / depth_scale)
        if units.max() > 65535:
            raise ObservationError(f"depth up to {frame.depth.max():.2f} m overflows 16 bits at scale {depth_scale}")
        atomic_write(folder / "depth.png", lambda p: write_png16(p, units.astype(np.uint16)))
    if frame.T_world_camera is not None:
        meta["T_world_camera"] = frame.T_world_camera.to_list()
    objects = []
    for name in frame.names:
        entry: dict = {"name": name}
        if name in frame.model_paths:
            p = Path(frame.model_paths[name]).resolve()
            entry["mesh"] = os.path.relpath(p, folder.resolve())
        if name in frame.ground_truth:
            entry["T_camera_object"] = frame.ground_truth[name].to_list()
        objects.append(entry)
    meta["objects"] = objects
    atomic_write(folder / "frame.json", lambda p: p.write_text(json.dumps(meta, indent=2)))
    return folder


# --- BOP --------------------------------------------------------------------------------------


def read_bop_frame(
    scene_dir: str | os.PathLike, image_id: int, *, models_dir: str | os.PathLike | None = None
) -> Frame:
    """Image `image_id` of a BOP scene folder; see `goalscene.perception.bop.read_bop_frame`."""
    from goalscene.perception.bop import read_bop_frame as read

    return read(scene_dir, image_id, models_dir=models_dir)


def load_frame(spec: str | os.PathLike) -> Frame:
    """A frame from a path: a frame folder, or ``BOP_SCENE_DIR:IMAGE_ID`` / a BOP scene (first image)."""
    s = str(spec)
    p = Path(s)
    if p.is_dir() and (p / "frame.json").exists():
        return read_frame(p)
    head, _, tail = s.rpartition(":")
    if head and tail.isdigit() and Path(head).is_dir():
        return read_bop_frame(head, int(tail))
    if p.is_dir() and (p / "scene_camera.json").exists():
        from goalscene.perception.bop import BopScene

        scene = BopScene.open(p)
        return scene.frame(min(scene.image_ids, default=0))
    return read_frame(p)


def check_outputs(frame: Frame, *outputs: str | os.PathLike, option: str = "--out") -> None:
    """A UsageError (exit 2) if writing any of `outputs` would replace a file `frame` was read from
    (its frame.json, depth image or a mesh): a run never overwrites its own input."""
    from goalscene.domain.fileio import check_not_inputs

    check_not_inputs(outputs, (*frame.input_files, *frame.model_paths.values()), option)
