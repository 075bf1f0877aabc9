"""Triangle meshes of every `Geometry`, made in memory: the one function that every stage calls.

Renderers, collision checking, the simulated world and grounding all need a shape as triangles;
`geometry_mesh` makes them for the primitives (box, cylinder, sphere), loads mesh files, and builds
the open containers (walls and floor, open at +z). Every mesh is in the geometry's model frame [m],
centred on its bounding box like the primitives (problems/README.md).
"""

from __future__ import annotations

import functools

import numpy as np

from goalscene.domain.errors import InputFileError, SceneFormatError
from goalscene.domain.types import Geometry, ShapeKind

CYLINDER_SECTIONS = 32  # facets around a cylinder or an open cylinder's wall


def is_container(geometry: Geometry) -> bool:
    """Whether `geometry` is an open container whose interior can hold objects."""
    return geometry.kind in (ShapeKind.OPEN_BOX, ShapeKind.OPEN_CYLINDER)


def geometry_mesh(geometry: Geometry):
    """The trimesh.Trimesh [m] of `geometry` in its model frame (a copy: the caller may move it).

    Containers are their walls and floor: an open_box is five boxes (floor and four walls), an
    open_cylinder an annulus on a disc; their interior (where contents go) is empty. A mesh file is
    read once per process. Raises InputFileError / SceneFormatError for a missing or
    unreadable mesh file.
    """
    return _mesh(geometry).copy()


def geometry_bounds(geometry: Geometry) -> np.ndarray:
    """The (2, 3) [min, max] corners [m] of `geometry`'s axis-aligned box in its model frame (a copy).

    The same as `geometry_mesh(geometry).bounds`, but without trimesh (nor SciPy), which is what the
    goal-scene cross-check needs: a primitive's come from its size, and a mesh file that
    domain.meshio can read is not loaded as a triangle mesh. Any other file goes through trimesh,
    so it fails with `geometry_mesh`'s errors.
    """
    return _bounds(geometry).copy()


@functools.lru_cache(maxsize=128)
def _bounds(geometry: Geometry) -> np.ndarray:
    size = geometry.size
    if geometry.kind in (ShapeKind.BOX, ShapeKind.OPEN_BOX):  # the primitives' boxes, as their meshes have them
        half = np.array(size[:3]) / 2
    elif geometry.kind in (ShapeKind.CYLINDER, ShapeKind.OPEN_CYLINDER):
        half = np.array([size[0], size[0], size[1] / 2])
    elif geometry.kind is ShapeKind.SPHERE:
        half = np.full(3, size[0])
    else:
        half = None
    if half is not None:
        return np.array([-half, half])
    if geometry.kind is ShapeKind.MESH:
        vertices = _mesh_file_vertices(geometry)
        if vertices is not None:
            return np.array([vertices.min(axis=0), vertices.max(axis=0)])
    return np.asarray(_mesh(geometry).bounds, dtype=float)


def _mesh_file_vertices(geometry: Geometry) -> np.ndarray | None:
    """The vertices [m] of a mesh file's triangles read without trimesh, or None where it needs trimesh."""
    from goalscene.domain.meshio import read_vertices

    path = geometry.mesh
    if path is None or not path.is_file():
        raise InputFileError(f"mesh not found: {path}")
    try:
        return read_vertices(path)
    except OSError:
        return None  # unreadable: trimesh reports it as it always has


@functools.lru_cache(maxsize=128)
def _mesh(geometry: Geometry):
    import trimesh

    k, s = geometry.kind, geometry.size
    if k is ShapeKind.BOX:
        return trimesh.creation.box(extents=s)
    if k is ShapeKind.CYLINDER:
        return trimesh.creation.cylinder(radius=s[0], height=s[1], sections=CYLINDER_SECTIONS)
    if k is ShapeKind.SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=s[0])
    if k is ShapeKind.OPEN_BOX:
        return _open_box(*s)
    if k is ShapeKind.OPEN_CYLINDER:
        return _open_cylinder(*s)
    return _mesh_file(geometry)


def open_box_parts(x: float, y: float, z: float, wall: float) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    """The five solid boxes of an open box of outer extents (x, y, z) [m] and `wall` thickness,
    centred, open at +z: (full extents, centre) each, the floor first, then the four walls."""
    parts: list[tuple[tuple[float, ...], tuple[float, ...]]] = [((x, y, wall), (0.0, 0.0, (wall - z) / 2))]
    for sx in (-1, 1):
        parts.append(((wall, y, z - wall), (sx * (x - wall) / 2, 0.0, wall / 2)))
    for sy in (-1, 1):
        parts.append(((x - 2 * wall, wall, z - wall), (0.0, sy * (y - wall) / 2, wall / 2)))
    return parts


def _open_box(x: float, y: float, z: float, wall: float):
    """Floor and four walls of an open box, outer extents (x, y, z) [m], centred (`open_box_parts`)."""
    import trimesh

    boxes = [trimesh.creation.box(extents=e, transform=_translation(c)) for e, c in open_box_parts(x, y, z, wall)]
    return trimesh.util.concatenate(boxes)


def _open_cylinder(radius: float, height: float, wall: float):
    """A cylindrical wall and floor, outer radius and height [m], centred, axis z."""
    import trimesh

    floor = trimesh.creation.cylinder(
        radius=radius, height=wall, sections=CYLINDER_SECTIONS, transform=_translation((0, 0, (wall - height) / 2))
    )
    ring = trimesh.creation.annulus(
        r_min=radius - wall,
        r_max=radius,
        height=height - wall,
        sections=CYLINDER_SECTIONS,
        transform=_translation((0, 0, wall / 2)),
    )
    return trimesh.util.concatenate([floor, ring])


def _translation(xyz) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = xyz
    return m


def _mesh_file(geometry: Geometry):
    import trimesh

    path = geometry.mesh
    if path is None or not path.is_file():
        raise InputFileError(f"mesh not found: {path}")
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for a broken file
        raise SceneFormatError(f"{path}: not a readable mesh ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneFormatError(f"{path}: not a readable mesh (no triangles)")
    return mesh
