"""The sidecar's fields (`<name>.scene.toml`, format: problems/README.md), each checked as read.

Sub-tables, known keys, finite number lists, poses (`xyz`, `rpy`), geometries (a mesh, a
primitive or an open container), pose symbols' slots (with an optional footprint `size`) and
hand-picked grasp rows; every bad field is a SceneFormatError naming it (`where`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from goalscene.domain.errors import InputFileError, SceneFormatError
from goalscene.domain.types import Geometry, Pose, ShapeKind


def sub_table(data: Mapping, key: str, where: str) -> dict:
    """The table `data[key]` ({} where absent); SceneFormatError if it is not a table."""
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise SceneFormatError(f"{where}: field '{key}' must be a table")
    return value


def check_keys(entry: Mapping, allowed: set[str], where: str) -> None:
    """SceneFormatError naming the first key of `entry` not in `allowed`, and the valid ones."""
    for key in entry:
        if key not in allowed:
            raise SceneFormatError(f"{where}: field '{key}' is unknown; valid: {', '.join(sorted(allowed))}")


def finite_floats(value, n: int, where: str) -> tuple[float, ...]:
    """`value` as `n` finite floats; SceneFormatError unless it is a list of exactly that."""
    if (
        not isinstance(value, list)
        or len(value) != n
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        or not np.all(np.isfinite(value))
    ):
        raise SceneFormatError(f"{where}: expected a list of {n} finite numbers, got {value!r}")
    return tuple(float(v) for v in value)


MAX_SIZE = 100.0  # [m] the largest size or coordinate a scene may give (beyond it, numbers overflow)


def bounded(values: tuple[float, ...], where: str) -> tuple[float, ...]:
    """`values` unless one is beyond +-MAX_SIZE (SceneFormatError)."""
    if max(abs(v) for v in values) > MAX_SIZE:
        raise SceneFormatError(f"{where}: {list(values)} goes beyond the {MAX_SIZE:g} m a scene may span")
    return values


def pose_entry(entry: Mapping, where: str) -> Pose:
    """The pose of an entry with `xyz` [m] (required) and `rpy` [rad] (default zeros)."""
    if "xyz" not in entry:
        raise SceneFormatError(f"{where}: field 'xyz' is missing")
    xyz = bounded(finite_floats(entry["xyz"], 3, f"{where}.xyz"), f"{where}.xyz")
    rpy = finite_floats(entry.get("rpy", [0.0, 0.0, 0.0]), 3, f"{where}.rpy")
    if max(abs(a) for a in rpy) > 2 * math.pi + 1e-6:
        raise SceneFormatError(
            f"{where}.rpy: {list(rpy)} is in radians (at most 2 pi = 6.283); these look like degrees"
        )
    return Pose.from_xyz_rpy(xyz, rpy)


_SHAPES = {"box": 3, "cylinder": 2, "sphere": 1}
# containers: their fields, in the order of Geometry.size (outer extents or radius/height, wall)
_CONTAINERS = {"open_box": {"outer": 3, "wall": 1}, "open_cylinder": {"radius": 1, "height": 1, "wall": 1}}


def container_entry(kind: str, value, where: str) -> Geometry:
    """An open container from `open_box = {outer = [x, y, z], wall = t}` or
    `open_cylinder = {radius = r, height = h, wall = t}` [m]."""
    fields = _CONTAINERS[kind]
    if not isinstance(value, dict):
        raise SceneFormatError(f"{where}.{kind}: expected a table with {', '.join(fields)}")
    check_keys(value, set(fields), f"{where}.{kind}")
    size: list[float] = []
    for key, n in fields.items():
        if key not in value:
            raise SceneFormatError(f"{where}.{kind}: field '{key}' is missing")
        raw = value[key] if n > 1 else [value[key]]
        size += bounded(finite_floats(raw, n, f"{where}.{kind}.{key}"), f"{where}.{kind}.{key}")
    try:
        return Geometry(ShapeKind(kind), tuple(size))
    except ValueError as exc:
        raise SceneFormatError(f"{where}.{kind}: {exc}") from None


def geometry_entry(entry: Mapping, base: Path, where: str) -> Geometry:
    """A geometry from exactly one of `mesh` (a path relative to `base`), a primitive, a container."""
    check_keys(entry, {"mesh", *_SHAPES, *_CONTAINERS}, where)
    if len(entry) != 1:
        raise SceneFormatError(f"{where}: give exactly one of mesh, {', '.join([*_SHAPES, *_CONTAINERS])}")
    ((kind, value),) = entry.items()
    if kind in _CONTAINERS:
        return container_entry(kind, value, where)
    if kind == "mesh":
        if not isinstance(value, str):
            raise SceneFormatError(f"{where}.mesh: expected a path string, got {value!r}")
        mesh = (base / value).resolve()
        if not mesh.is_file():
            raise InputFileError(f"{where}.mesh: no such mesh file {mesh}")  # a missing file, exit 3
        return Geometry(ShapeKind.MESH, (), mesh)
    size = bounded(finite_floats(value, _SHAPES[kind], f"{where}.{kind}"), f"{where}.{kind}")
    if min(size) <= 0:
        raise SceneFormatError(f"{where}.{kind}: sizes must be positive, got {list(size)}")
    return Geometry(kind, size)


def grasp_rows(value, where: str) -> tuple[tuple[float, ...], ...]:
    """Hand-picked grasp points: a list of [x, y, z, ax, ay, az, width] (the pair's midpoint and
    closing axis in the model frame, the width between the contacts [m])."""
    if not isinstance(value, list) or not value:
        raise SceneFormatError(f"{where}: expected a list of [x, y, z, ax, ay, az, width] rows")
    rows = []
    for k, row in enumerate(value):
        r = finite_floats(row, 7, f"{where}[{k}]")
        if np.linalg.norm(r[3:6]) < 1e-9 or r[6] <= 0:
            raise SceneFormatError(f"{where}[{k}]: the axis must be non-zero and the width positive, got {list(r)}")
        rows.append(r)
    return tuple(rows)


def slot_entries(table: Mapping, where: str) -> tuple[dict[str, Pose], dict[str, tuple[float, float]]]:
    """Pose symbol -> slot frame, and -> its declared footprint `size = [x, y]` [m] where given."""
    poses: dict[str, Pose] = {}
    sizes: dict[str, tuple[float, float]] = {}
    for name, entry in table.items():
        at = f"{where}: pose.{name}"
        if not isinstance(entry, dict):
            raise SceneFormatError(f"{at} must be a table")
        check_keys(entry, {"xyz", "rpy", "size"}, at)
        poses[name] = pose_entry(entry, at)
        if "size" in entry:
            x, y = bounded(finite_floats(entry["size"], 2, f"{at}.size"), f"{at}.size")
            if min(x, y) <= 0:
                raise SceneFormatError(f"{at}.size: sizes must be positive, got {[x, y]}")
            sizes[name] = (x, y)
    return poses, sizes
