"""Observation preprocessing: a depth image to camera-frame points and a normal map.

Depth (H, W) float32 [m] along the optical axis; 0, NaN, inf or negative means no reading.
open3d is imported inside the functions only, so that this module loads where it is absent.
"""

from __future__ import annotations

import numpy as np

from domain.errors import ObservationError
from domain.types import CameraIntrinsics
from perception.camera import pixel_rays


def clean_depth(depth: np.ndarray, intrinsics: CameraIntrinsics | None = None) -> np.ndarray:
    """A copy of `depth` as (H, W) float32 [m] with every missing reading set to 0.

    Raises ObservationError for a wrong shape (against `intrinsics`, if given) or no valid pixel.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ObservationError(f"a depth image must be (H, W), got shape {d.shape}")
    if intrinsics is not None and d.shape != (intrinsics.height, intrinsics.width):
        raise ObservationError(
            f"depth image is {d.shape[1]}x{d.shape[0]}, the camera is {intrinsics.width}x{intrinsics.height}"
        )
    d = d.astype(np.float32, copy=True)
    d[~np.isfinite(d) | (d < 0)] = 0.0
    if not np.any(d > 0):
        raise ObservationError("the depth image has no valid pixel")
    return d


def depth_to_points(depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Camera-frame points (H, W, 3) float32 [m] of every pixel; 0 where there is no depth."""
    d = clean_depth(depth, intrinsics)
    return pixel_rays(intrinsics) * d[..., None]


def estimate_normals(
    depth: np.ndarray, intrinsics: CameraIntrinsics, *, radius: float = 0.01, max_nn: int = 30
) -> np.ndarray:
    """Unit normals (H, W, 3) float32, camera frame, pointing towards the camera; 0 where no depth.

    open3d's KD-tree normal estimation (PCA of the neighbours within `radius` [m], at most `max_nn`
    of them) on the back-projected points, the way the seed used PCL; then every normal is flipped
    to face the camera origin. Pixels whose neighbourhood is degenerate keep a zero normal.
    """
    import open3d as o3d

    if radius <= 0 or max_nn < 3:
        raise ObservationError(f"normal estimation needs radius > 0 and max_nn >= 3, got {radius}, {max_nn}")
    points = depth_to_points(depth, intrinsics)
    valid = points[..., 2] > 0
    pts = points[valid].astype(np.float64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    n = np.asarray(cloud.normals, dtype=np.float64)
    flip = np.einsum("ij,ij->i", n, pts) > 0  # the camera is at the origin: face it
    n[flip] *= -1.0
    norm = np.linalg.norm(n, axis=1)
    ok = np.isfinite(norm) & (norm > 0.5)
    n[ok] /= norm[ok, None]
    n[~ok] = 0.0
    out = np.zeros(points.shape, dtype=np.float32)
    out[valid] = n
    return out
