"""What the filter needs of each object model beyond rendering (`ShapePrior`), kept per model."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np
from scipy.spatial import cKDTree

from goalscene.domain.types import Pose, Scene, ShapeKind


class ShapePrior:
    """What the filter needs of one model beyond rendering: surface samples with normals, hull
    vertices (exact lowest point), box-face axes (resting orientations), an exact signed-distance
    grid (a conservative penetration depth: `signed_distance`), and the solid probes (`solid`,
    `solid_depth`) that the constraints test against other shapes: the surface probes (depth 0)
    and up to `n_interior` grid nodes spread over the interior, each with its exact depth.

    Why interior probes: two look-alikes overlapping deeply (two 5 cm blocks 5 mm apart) have every
    surface point of one within 5 mm of the other's surface, so surface probes alone read 5 mm.
    A point x at depth r_b inside b and r_a inside a is the centre of two balls, one in each
    object, that overlap by r_a + r_b; no translation of b shorter than that separates them. So
    r_b(x) - sdf_a(x) at any point x is a lower bound on the penetration depth (the shortest
    translation that separates a and b), for x inside a or not, and it reads 45 mm there.

    A function of the mesh alone (its samples are seeded by the mesh's content), so `of` can keep
    one per model for every frame that shows it."""

    _cache: ClassVar[dict] = {}

    @classmethod
    def of(cls, mesh, device: str = "cpu") -> ShapePrior:
        """The prior of `mesh`, built once per process, mesh content and device (at most 64 kept)."""
        key = (mesh_key(mesh), device)
        if key not in cls._cache:
            if len(cls._cache) >= 64:
                cls._cache.pop(next(iter(cls._cache)))
            cls._cache[key] = cls(mesh, device=device)
        return cls._cache[key]

    def __init__(
        self,
        mesh,
        rng: np.random.Generator | None = None,
        n_samples: int = 1500,
        sdf_cells: int = 40,
        device: str = "cpu",
        n_interior: int = 32,
    ) -> None:
        import trimesh

        rng = np.random.default_rng(int(mesh_key(mesh)[:12], 16)) if rng is None else rng
        pts, face = trimesh.sample.sample_surface(mesh, n_samples, seed=int(rng.integers(2**31)))
        self.points = np.asarray(pts, dtype=np.float64)
        self.normals = np.asarray(mesh.face_normals[face], dtype=np.float64)
        self.hull = np.asarray(mesh.convex_hull.vertices, dtype=np.float64)
        self.radius = float(np.linalg.norm(mesh.vertices, axis=1).max())
        obb = mesh.bounding_box_oriented.primitive
        R = np.asarray(obb.transform)[:3, :3]
        self.face_axes = np.concatenate([R.T, -R.T])  # (6, 3) model-frame directions to point down
        pick = rng.choice(len(self.points), min(200, len(self.points)), replace=False)
        self.probe, self.probe_normals = self.points[pick], self.normals[pick]
        self._sdf_grid(mesh, sdf_cells, device)
        interior, depth = interior_nodes(self.sdf, self.sdf_origin, self.sdf_pitch, n_interior)
        self.solid = np.concatenate([self.probe, interior])  # (S, 3) model frame [m]
        self.solid_depth = np.concatenate([np.zeros(len(self.probe)), depth])  # (S,) [m] inside the model

    def _sdf_grid(self, mesh, cells: int, device: str, pad: int = 2) -> None:
        """The exact signed distances (< 0 inside, by the winding number) at the nodes of a grid
        over the mesh's bounds and `pad` nodes beyond, `cells` cells across its longest extent
        (one Warp launch on `device`, the filter's own: a GPU machine may have no CPU kernel compiler;
        `kernels.constraints.grid_signed_distance`)."""
        import warp as wp

        from goalscene.perception.kernels.constraints import grid_signed_distance

        lo, hi = np.asarray(mesh.bounds, dtype=np.float64)
        pitch = float(np.max(hi - lo)) / cells
        shape = (np.ceil((hi - lo) / pitch).astype(np.int64) + 1 + 2 * pad).astype(np.int32)
        origin = lo - pad * pitch
        wp.init()
        wmesh = wp.Mesh(
            points=wp.array(np.asarray(mesh.vertices, np.float32), dtype=wp.vec3, device=device),
            indices=wp.array(np.asarray(mesh.faces, np.int32).ravel(), dtype=wp.int32, device=device),
            support_winding_number=True,
        )
        out = wp.zeros(int(np.prod(shape)), dtype=float, device=device)
        reach = float(np.linalg.norm(shape * pitch))
        wp.launch(
            grid_signed_distance,
            dim=len(out),
            inputs=[wmesh.id, wp.vec3(*origin.astype(np.float32)), pitch, wp.vec3i(*shape), reach],
            outputs=[out],
            device=device,
        )
        self.sdf_pitch = pitch
        self.sdf_origin = origin.astype(np.float32).astype(np.float64)  # node (0, 0, 0), as the kernel has it
        self.sdf = out.numpy().reshape(tuple(shape)).astype(np.float64)

    def heights(self, R: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Heights (n, H) of the hull vertices along `direction` (3,) (camera frame) with the model
        turned by R (n, 3, 3): hull @ (R^T direction), one direction per pose instead of every
        vertex turned."""
        return np.einsum("nji,j->ni", R, direction) @ self.hull.T

    @cached_property
    def tree(self) -> cKDTree:
        """A KD-tree of the surface samples, model frame; built once."""
        return cKDTree(self.points)

    def signed_distance(self, points_model: np.ndarray, reach: np.ndarray | float = np.inf) -> np.ndarray:
        """An upper bound [m] on the signed distance (< 0 inside) of model-frame points (..., 3):
        the least over the 8 grid nodes c of a point's cell of sdf(c) + |x - c| (a signed distance
        is 1-Lipschitz and the nodes' values are exact), so a penetration depth read from it is
        never deeper than the true one (at most sqrt(3) pitches shallower); where the cell's first
        node lies more than 2 pitches outside (surely outside: one read, not eight), that node's
        bound alone. Beyond the grid, a point is at least 2 pitches + its excess over the grid
        away, and where `reach` (...) [m] (how deep the caller's probe lies in its own object) is
        no more, a bound of at least `reach` is enough: |x| + `radius`; else (by default) the
        nearest cell's first node's bound. The NumPy twin of `kernels.constraints.sdf_bound`."""
        x = np.asarray(points_model, dtype=np.float64)
        shape = np.array(self.sdf.shape)
        g = (x - self.sdf_origin) / self.sdf_pitch
        cell = np.floor(g).astype(np.int64)
        beyond = ~np.all((cell >= 0) & (cell < shape - 1), axis=-1)
        cell = np.clip(cell, 0, shape - 2)

        def bound(node: np.ndarray) -> np.ndarray:
            at = self.sdf_origin + self.sdf_pitch * node
            return self.sdf[node[..., 0], node[..., 1], node[..., 2]] + np.linalg.norm(x - at, axis=-1)

        first = bound(cell)
        best = first
        for c in np.ndindex(2, 2, 2):
            best = np.minimum(best, bound(cell + np.array(c)))
        near = ~beyond & (self.sdf[cell[..., 0], cell[..., 1], cell[..., 2]] <= 2 * self.sdf_pitch)  # else outside
        excess = np.maximum(np.maximum(-g, g - (shape - 1)).max(axis=-1), 0.0)
        cheap = beyond & (np.asarray(reach) <= self.sdf_pitch * (2.0 + excess))
        return np.where(near, best, np.where(cheap, np.linalg.norm(x, axis=-1) + self.radius, first))


def interior_nodes(
    sdf: np.ndarray, origin: np.ndarray, pitch: float, n: int, core: float = 0.25
) -> tuple[np.ndarray, np.ndarray]:
    """Up to n nodes (n, 3) [m] of a signed-distance grid (`sdf` (X, Y, Z) [m], node (0, 0, 0) at
    `origin`, spacing `pitch`) spread over the object's interior, with their depths (n,) [m]
    (-sdf): farthest-point sampling from the deepest node over the core, the nodes at least `core`
    of the deepest node's depth inside (the shallower ones add little to the surface probes).
    Empty for a grid with no node inside."""
    idx = np.argwhere(sdf < 0)
    if len(idx) == 0 or n <= 0:
        return np.zeros((0, 3)), np.zeros(0)
    depth = -sdf[tuple(idx.T)]
    keep = depth >= core * depth.max()
    idx, depth = idx[keep], depth[keep]
    x = origin + pitch * idx
    pick = [int(np.argmax(depth))]
    gap = np.linalg.norm(x - x[pick[0]], axis=1)
    while len(pick) < min(n, len(x)):
        pick.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.linalg.norm(x - x[pick[-1]], axis=1))
    return x[pick], depth[pick]


def mesh_key(mesh) -> str:
    """A hex digest of a mesh's vertices and faces."""
    import hashlib

    h = hashlib.sha1(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


BOX, RING, SPHERE = 0, 1, 2  # the kinds of `StaticSolids` primitives


@dataclass(frozen=True, eq=False)
class StaticSolids:
    """The known static parts (table, shelf, bin) as exact solid primitives, camera frame, for the
    constraints: primitive s maps camera-frame points into its own frame by `R` (S, 3, 3), `t`
    (S, 3) (q = R x + t) and is, by `kind` (S,) and `size` (S, 3) [m]: BOX a centred box of half
    extents size; RING a solid of revolution about z whose section is |rho - size[0]| <= size[1],
    |z| <= size[2] (a cylinder has size[0] = 0, an open cylinder's wall is an annulus); SPHERE a
    ball of radius size[0]. Each lies within the part's triangle mesh (a cylinder's radius is its
    polygon's inscribed one), so a depth read from them is never deeper than the mesh's."""

    R: np.ndarray
    t: np.ndarray
    kind: np.ndarray
    size: np.ndarray

    def __len__(self) -> int:
        return len(self.kind)

    def signed_distance(self, x_camera: np.ndarray) -> np.ndarray:
        """Exact signed distances (..., S) [m] (< 0 inside) of camera-frame points (..., 3) to each
        primitive. The NumPy twin of `kernels.constraints.solid_distance`."""
        x = np.asarray(x_camera, dtype=np.float64)
        out = np.empty(x.shape[:-1] + (len(self),))
        for s in range(len(self)):
            q = x @ self.R[s].T + self.t[s]
            h = self.size[s]
            if self.kind[s] == SPHERE:
                out[..., s] = np.linalg.norm(q, axis=-1) - h[0]
                continue
            if self.kind[s] == RING:
                e = np.stack([np.abs(np.hypot(q[..., 0], q[..., 1]) - h[0]) - h[1], np.abs(q[..., 2]) - h[2]], -1)
            else:
                e = np.abs(q) - h
            out[..., s] = np.linalg.norm(np.maximum(e, 0.0), axis=-1) + np.minimum(e.max(axis=-1), 0.0)
        return out


def static_solids(parts: Scene, T_world_camera: Pose | None) -> StaticSolids:
    """`StaticSolids` of the static `parts` (world frame) seen from a camera at `T_world_camera`
    (ObservationError if there are parts but no camera pose): a box is one BOX, an open box its
    floor and four walls, a cylinder one RING, an open cylinder a RING floor and an annulus, a
    sphere a SPHERE (radius: its icosphere's inscribed one); a mesh part has no exact primitive and
    is left out (its render still counts)."""
    from goalscene.domain.shapes import CYLINDER_SECTIONS, geometry_mesh, open_box_parts

    if parts.objects and T_world_camera is None:
        from goalscene.domain.errors import ObservationError

        raise ObservationError("the static scene parts need the frame's T_world_camera (the camera pose)")
    T_camera_world = np.eye(4) if T_world_camera is None else T_world_camera.inverse().matrix
    shrink = np.cos(np.pi / CYLINDER_SECTIONS)  # a polygon's inscribed radius over its vertices'
    T, kind, size = [], [], []

    def add(T_world_part: np.ndarray, k: int, s: tuple[float, ...]) -> None:
        T.append(np.linalg.inv(T_camera_world @ T_world_part))
        kind.append(k)
        size.append(s)

    for obj in parts.objects:
        g, Tw = obj.geometry, obj.T_world_object.matrix
        k, s = g.kind, g.size
        if k is ShapeKind.BOX:
            add(Tw, BOX, tuple(0.5 * v for v in s))
        elif k is ShapeKind.OPEN_BOX:
            for ext, centre in open_box_parts(*s):
                add(Tw @ _shift(centre), BOX, tuple(0.5 * v for v in ext))
        elif k is ShapeKind.CYLINDER:
            add(Tw, RING, (0.0, s[0] * shrink, 0.5 * s[1]))
        elif k is ShapeKind.OPEN_CYLINDER:
            r, h, w = s
            add(Tw @ _shift((0.0, 0.0, (w - h) / 2)), RING, (0.0, r * shrink, 0.5 * w))
            add(
                Tw @ _shift((0.0, 0.0, w / 2)),
                RING,
                (0.5 * (r - w + r * shrink), 0.5 * (r * shrink - r + w), 0.5 * (h - w)),
            )
        elif k is ShapeKind.SPHERE:
            mesh = geometry_mesh(g)
            inscribed = float(np.abs(np.einsum("fi,fi->f", mesh.face_normals, mesh.triangles[:, 0])).min())
            add(Tw, SPHERE, (inscribed, 0.0, 0.0))
    T_pc = np.array(T).reshape(-1, 4, 4)
    return StaticSolids(
        T_pc[:, :3, :3].copy(), T_pc[:, :3, 3].copy(), np.array(kind, np.int32), np.array(size).reshape(-1, 3)
    )


def _shift(xyz) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = xyz
    return m
