"""Ray casting of the v2 benchmark's table tops (open3d) and what a camera pose sees of them.

`raycaster` builds a scene of world-frame triangle meshes; `cast` renders depth and geometry ids
as `synthetic.render_depth` does; `view_stats` gives each modelled object's visible fraction (its
pixels in the image over its whole unoccluded silhouette, counted on a canvas twice the image's
size, so a border cut lowers it as BOP's ``visib_fract`` does) and whether the border cuts it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from goalscene.domain.types import CameraIntrinsics, Pose

TRUNCATED = 0.01  # share of the silhouette outside the image that makes an object cut by the border


def raycaster(meshes_world: list):
    """An open3d RaycastingScene of (vertices (V, 3) [m], faces (F, 3)) world-frame meshes; a ray's
    geometry id is its mesh's index in `meshes_world`."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for v, f in meshes_world:
        scene.add_triangles(o3d.core.Tensor(np.asarray(v, np.float32)), o3d.core.Tensor(np.asarray(f, np.uint32)))  # type: ignore[call-overload]
    return scene


def cast(scene, k: CameraIntrinsics, T_wc: Pose) -> tuple[np.ndarray, np.ndarray]:
    """Depth (H, W) [m] (0 = none) and geometry ids (-1 = none), as `synthetic.render_depth`."""
    import open3d as o3d

    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    dirs = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, dtype=np.float64)], axis=-1)
    dirs = dirs @ T_wc.rotation.T
    rays = np.concatenate([np.broadcast_to(T_wc.translation, dirs.shape), dirs], axis=-1)
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))  # type: ignore[call-overload]
    t, ids = hit["t_hit"].numpy(), hit["geometry_ids"].numpy().astype(np.int64)
    miss = ~np.isfinite(t)
    t[miss], ids[miss] = 0.0, -1
    return t.astype(np.float32), ids


@dataclass
class View:
    """What camera pose `T_wc` sees of the K modelled objects."""

    T_wc: Pose
    visible: np.ndarray  # (K,) visible fraction of each modelled object
    truncated: np.ndarray  # (K,) bool


def view_stats(scene, alone: list, k: CameraIntrinsics, T_wc: Pose) -> View:
    """Visible fractions and border cuts of the K modelled objects (geometry ids 0..K-1)."""
    K = len(alone)
    _, ids = cast(scene, k, T_wc)
    seen = np.bincount(ids[ids >= 0], minlength=K)[:K]
    pad = CameraIntrinsics(k.fx, k.fy, k.cx + k.width / 2, k.cy + k.height / 2, 2 * k.width, 2 * k.height)
    vis, trunc = np.zeros(K), np.zeros(K, bool)
    h0, w0 = k.height // 2, k.width // 2
    for j, sc in enumerate(alone):
        sil = cast(sc, pad, T_wc)[1] >= 0
        total = max(int(sil.sum()), 1)
        inside = int(sil[h0 : h0 + k.height, w0 : w0 + k.width].sum())
        vis[j], trunc[j] = seen[j] / total, (total - inside) > TRUNCATED * total
    return View(T_wc, vis, trunc)
