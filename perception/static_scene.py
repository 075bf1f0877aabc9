"""The static scene of a frame: the known static parts (table, shelf, bin) and the support plane
bounded by its observed extent, in the camera frame; and the slow NumPy references of what the
Warp kernels make of it (`kernels.render.render_static`, `kernels.render.static_distance`).

The static parts come as a `domain.types.Scene` in the world frame (what the goal scene declares,
e.g. `execution.tracking.BeliefTracker.static`) and go into the camera frame with the frame's
`T_world_camera`: one triangle mesh (`domain.shapes.geometry_mesh` of each part; containers are
their walls and floor). The support plane's observed extent is the convex hull of its inliers (in
the support frame's x, y), pushed out by a margin: beyond it the camera sees something else (the
floor behind the table), so the plane is not drawn there. An empty Scene (`Scene(())`) gives the
bounded support alone, for a frame whose static parts are unknown (no camera pose needed).

The particle filter builds one per frame (`ParticleFilter(..., static=Scene)`, reached through
`PoseEstimator.estimate(..., static=...)`); without it the filter's scores are those of the plane
cast per ray, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from goalscene.domain.types import CameraIntrinsics, Pose, Scene
from goalscene.perception.support import SupportPlane, depth_points

EXTENT_MARGIN = 0.02  # [m] the observed extent reaches this far beyond the outermost inlier
INLIER = 0.006  # [m] a point this near the support plane is the support's (the plane fit's threshold)


@dataclass(frozen=True, eq=False)
class StaticScene:
    """A frame's static scene, camera frame: the static parts as one triangle mesh (`vertices`
    (V, 3) float32 [m], `faces` (F, 3) int32; F = 0: no parts) and the support's observed extent
    `bound` (L, 3) float32, half-planes a x + b y <= c [m] in the support frame (L = 0: unbounded)."""

    vertices: np.ndarray
    faces: np.ndarray
    bound: np.ndarray

    @property
    def has_parts(self) -> bool:
        return len(self.faces) > 0


def parts_mesh(parts: Scene, T_camera_world: Pose) -> tuple[np.ndarray, np.ndarray]:
    """Every object of `parts` (world frame) as one triangle mesh in the camera frame: vertices
    (V, 3) float32 [m] and faces (F, 3) int32 (both empty for an empty scene)."""
    from goalscene.domain.shapes import geometry_mesh

    verts, faces, base = [], [], 0
    for obj in parts.objects:
        mesh = geometry_mesh(obj.geometry)
        verts.append((T_camera_world @ obj.T_world_object).apply(np.asarray(mesh.vertices, dtype=np.float64)))
        faces.append(np.asarray(mesh.faces, dtype=np.int64) + base)
        base += len(mesh.vertices)
    if not verts:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    return np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.int32)


def observed_extent(
    depth: np.ndarray, intrinsics: CameraIntrinsics, plane: SupportPlane, margin: float = EXTENT_MARGIN
) -> np.ndarray:
    """The support's observed extent (L, 3) float32: half-planes a x + b y <= c [m] in the support
    frame (x, y of `plane.T_camera_support`), the convex hull of the plane's inliers (every other
    pixel of `depth` [m] within INLIER of it) pushed out by `margin` [m]; (0, 3) where fewer than
    three inliers span an area (the plane is then unbounded)."""
    from scipy.spatial import ConvexHull, QhullError

    pts = depth_points(depth, intrinsics, stride=2)
    inl = pts[np.abs(plane.height(pts)) < INLIER]
    xy = plane.T_camera_support.inverse().apply(inl)[:, :2]
    if len(xy) < 3:
        return np.zeros((0, 3), np.float32)
    try:
        eq = ConvexHull(xy).equations  # (L, 3): a x + b y + e <= 0 inside, (a, b) a unit normal
    except QhullError:
        return np.zeros((0, 3), np.float32)
    return np.column_stack([eq[:, 0], eq[:, 1], margin - eq[:, 2]]).astype(np.float32)


def make_static_scene(parts: Scene | None, T_world_camera: Pose | None, bound: np.ndarray | None = None) -> StaticScene:
    """The `StaticScene` of static `parts` (world frame; None: none) seen from `T_world_camera`,
    with the support's observed extent `bound` (None: unbounded). ObservationError if there are
    parts but no camera pose to bring them into the camera frame."""
    if parts is not None and parts.objects:
        if T_world_camera is None:
            from goalscene.domain.errors import ObservationError

            raise ObservationError("the static scene parts need the frame's T_world_camera (the camera pose)")
        v, f = parts_mesh(parts, T_world_camera.inverse())
    else:
        v, f = np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    b = np.zeros((0, 3), np.float32) if bound is None else np.asarray(bound, dtype=np.float32).reshape(-1, 3)
    return StaticScene(v, f, b)


# --- slow NumPy references of the kernels ---------------------------------------------------------


def _pixel_dirs(k: CameraIntrinsics) -> np.ndarray:
    v, u = np.mgrid[0 : k.height, 0 : k.width]
    return np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, dtype=float)], axis=-1).reshape(-1, 3)


def _ray_triangles(d: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Ray parameter (N, F) of rays from the origin along d (N, 3) through triangles (F, 3) each
    (Moller-Trumbore, both sides), inf where missed."""
    e1, e2 = b - a, c - a
    pv = np.cross(d[:, None, :], e2[None])  # (N, F, 3)
    det = np.einsum("nfi,fi->nf", pv, e1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = -a  # origin minus a
    uu = np.einsum("nfi,fi->nf", pv, s) * inv
    qv = np.cross(s, e1)  # (F, 3)
    vv = np.einsum("ni,fi->nf", d, qv) * inv
    t = np.einsum("fi,fi->f", e2, qv)[None] * inv
    hit = ok & (uu >= 0) & (vv >= 0) & (uu + vv <= 1) & (t > 0)
    return np.where(hit, t, np.inf)


def render_static_reference(
    static: StaticScene,
    intrinsics: CameraIntrinsics,
    T_camera_support: np.ndarray | None,
    half_extents: tuple[float, float] | None = None,
) -> np.ndarray:
    """The static image (H, W, 4) float64 in NumPy, pixel by pixel: (t [m], normal facing the
    camera) of the nearest of the support plane (z = 0 of T_camera_support; within `half_extents`
    and `static.bound`) and the static parts' triangles; t = 1e10 (NO_HIT), normal 0 where missed."""
    k = intrinsics
    d = _pixel_dirs(k)
    best = np.full(len(d), np.inf)
    nrm = np.zeros((len(d), 3))
    if T_camera_support is not None:
        T = np.asarray(T_camera_support, dtype=np.float64)
        n, o = T[:3, 2], T[:3, 3]
        den = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(np.abs(den) >= 1e-12, (o @ n) / den, np.inf)
        t = np.where(t > 0, t, np.inf)
        q = t[:, None] * d - o
        x, y = q @ T[:3, 0], q @ T[:3, 1]
        inside = np.isfinite(t)
        if half_extents is not None:
            inside &= (np.abs(x) <= half_extents[0]) & (np.abs(y) <= half_extents[1])
        for a, b, c in static.bound.astype(np.float64):
            inside &= a * x + b * y <= c
        best = np.where(inside, t, np.inf)
        nrm[inside] = n
    if static.has_parts:
        V = static.vertices.astype(np.float64)
        F = static.faces
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        fn = np.cross(b - a, c - a)
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        for s in range(0, len(d), 2048):
            tt = _ray_triangles(d[s : s + 2048], a, b, c)
            j = np.argmin(tt, axis=1)
            tj = tt[np.arange(len(j)), j]
            nearer = tj < best[s : s + 2048]
            best[s : s + 2048][nearer] = tj[nearer]
            nrm[s : s + 2048][nearer] = fn[j[nearer]]
    flip = np.einsum("ij,ij->i", nrm, d) > 0
    nrm[flip] *= -1
    out = np.concatenate([np.where(np.isfinite(best), best, 1.0e10)[:, None], nrm], axis=1)
    return out.reshape(k.height, k.width, 4)


def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest points (F, 3) of triangles (F, 3 each) to point p (3,) (Ericson's regions, vectorized)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("fi,fi->f", ab, ap), np.einsum("fi,fi->f", ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = np.einsum("fi,fi->f", ab, bp), np.einsum("fi,fi->f", ac, bp)
    d5, d6 = np.einsum("fi,fi->f", ab, cp), np.einsum("fi,fi->f", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        out = a + ab * (vb * denom)[:, None] + ac * (vc * denom)[:, None]  # inside the face
        t_ab, t_ac = d1 / (d1 - d3), d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    cases = [
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
        b + (c - b) * t_bc[:, None],  # edge bc
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        a + ac * t_ac[:, None],  # edge ac
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        a + ab * t_ab[:, None],  # edge ab
        (d6 >= 0) & (d5 <= d6),
        c,
        (d3 >= 0) & (d4 <= d3),
        b,
        (d1 <= 0) & (d2 <= 0),
        a,
    ]
    for cond, q in zip(cases[::2], cases[1::2]):  # later cases (the vertices) take precedence
        out = np.where(cond[:, None], q, out)
    return out


def static_distance_reference(static: StaticScene, points: np.ndarray) -> np.ndarray:
    """Distance (N,) [m] of camera-frame points (N, 3) to the static parts' triangles, point by
    point against every triangle (slow); inf without parts."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not static.has_parts:
        return np.full(len(pts), np.inf)
    V = static.vertices.astype(np.float64)
    a, b, c = (V[static.faces[:, i]] for i in range(3))
    return np.array([np.min(np.linalg.norm(_closest_on_triangles(p, a, b, c) - p, axis=1)) for p in pts])
