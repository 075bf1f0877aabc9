"""The triangles the raster likelihood strategy reads (`perception.likelihood`, strategy "raster").

Every object's triangles concatenated into one list with the slot (object index) of each, each
face's plane (unit normal and offset, model frame) from which the nearest face's exact depth is
recovered, and each object's back-face culling side (only closed, consistently wound models may be
culled). NumPy and trimesh only; the host class uploads them to the device.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from goalscene.perception.models import ModelLibrary


@dataclass(frozen=True, eq=False)
class RasterTriangles:
    """points (V, 3) float32 [m] model frame; triangles (F, 3) int32 into `points`; slot (F,) int32
    the object of each face; face_planes (F, 4) float32 (`face_planes`); cull (K,) int32 (`cull_side`)."""

    points: np.ndarray
    triangles: np.ndarray
    slot: np.ndarray
    face_planes: np.ndarray
    cull: np.ndarray


def cull_side(mesh) -> int:
    """+1 if the trimesh `mesh` is closed with outward faces (back faces may be culled), -1 if closed
    with inward ones, 0 if not closed or not consistently wound (never cull)."""
    if not (mesh.is_watertight and mesh.is_winding_consistent):
        return 0
    v = float(mesh.volume)
    return 1 if v > 0 else (-1 if v < 0 else 0)


def face_planes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 4) float32 per face: its unit normal n (right-handed winding) and offset w = n . a [m] in
    the model frame, so its plane is n . x = w; zeros for a degenerate face."""
    v = np.asarray(vertices, dtype=np.float64)
    a, b, c = (v[faces[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(ln > 0, n / np.where(ln > 0, ln, 1.0), 0.0)
    return np.hstack([n, np.einsum("ij,ij->i", n, a)[:, None]]).astype(np.float32)


def raster_triangles(models: ModelLibrary, object_names: Sequence[str]) -> RasterTriangles:
    """The triangles of the objects `object_names` (slots 0..K-1, in this order) of `models`."""
    pts, tris, slot, base = [], [], [], 0
    for k, name in enumerate(object_names):
        v, f = models.vertices(name), models.faces(name)
        pts.append(v)
        tris.append(f + base)
        slot.append(np.full(len(f), k, dtype=np.int32))
        base += len(v)
    return RasterTriangles(
        points=np.concatenate(pts),
        triangles=np.concatenate(tris).astype(np.int32),
        slot=np.concatenate(slot),
        face_planes=np.concatenate([face_planes(models.vertices(n), models.faces(n)) for n in object_names]),
        cull=np.array([cull_side(models.mesh(n)) for n in object_names], dtype=np.int32),
    )
