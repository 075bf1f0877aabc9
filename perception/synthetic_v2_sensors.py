"""The v2 benchmark's sensors: their cameras, the Kinect v1 depth noise and the projector's shadow.

Three structured-light cameras (`SENSORS`): a PrimeSense (570 px, `synthetic.PRIMESENSE`),
YCB-Video's Xtion (1066 px), both degraded with `synthetic.NoiseModel`, and a Kinect v1 as in
Linemod-Occluded (572 px) degraded by `degrade_kinect`. On every one, pixels the projector (7.5 cm
beside the camera) cannot light get no depth (`projector_shadow`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception.synthetic import PRIMESENSE

KINECT_V1 = CameraIntrinsics(572.4114, 573.57043, 325.2611, 242.04899, 640, 480)  # LM-O's camera
XTION_YCBV = CameraIntrinsics(1066.778, 1067.487, 312.9869, 241.3109, 640, 480)  # YCB-Video's camera
SENSORS = {"primesense": PRIMESENSE, "kinect_v1": KINECT_V1, "xtion_ycbv": XTION_YCBV}


@dataclass(frozen=True)
class KinectV1Noise:
    """Kinect v1 depth degradation (Khoshelham & Elberink, Sensors 2012): axial noise
    sigma = sigma_k z^2 [m]; disparity d = focal_baseline / z quantised to `subpixel` [px] (depth
    steps of about 3 mm at 1 m); depths stored in whole `unit`s (LM-O: 1 mm); edge pixels lost in a
    band; hole blobs (dark or shiny patches); random dropouts."""

    sigma_k: float = 0.0015
    focal_baseline: float = 580.0 * 0.075  # [px m]
    subpixel: float = 0.125
    unit: float = 0.001
    edge_jump: float = 0.01
    edge_drop: float = 0.85
    edge_band: int = 1
    blob_rate: float = 1.5e-4  # hole seeds per pixel
    blob_radius: int = 3
    random_drop: float = 0.01


def degrade_kinect(depth: np.ndarray, rng: np.random.Generator, noise: KinectV1Noise = KinectV1Noise()) -> np.ndarray:
    """A Kinect-v1-like copy (H, W) float32 [m] of a clean depth image (0 = no reading)."""
    from scipy.ndimage import binary_dilation

    valid = depth > 0
    z = np.where(valid, depth, 1.0).astype(np.float64)
    z = z + rng.normal(size=z.shape) * noise.sigma_k * z**2
    disparity = np.round(noise.focal_baseline / np.maximum(z, 0.05) / noise.subpixel) * noise.subpixel
    z = noise.focal_baseline / np.maximum(disparity, noise.subpixel)
    z = np.round(z / noise.unit) * noise.unit
    edge = np.zeros_like(valid)
    d0 = np.where(valid, depth, 0.0)
    jump_v = np.abs(np.diff(d0, axis=0)) > noise.edge_jump
    jump_h = np.abs(np.diff(d0, axis=1)) > noise.edge_jump
    edge[:-1] |= jump_v
    edge[1:] |= jump_v
    edge[:, :-1] |= jump_h
    edge[:, 1:] |= jump_h
    edge = binary_dilation(edge, iterations=noise.edge_band)
    drop = edge & (rng.random(z.shape) < noise.edge_drop)
    blobs = binary_dilation(rng.random(z.shape) < noise.blob_rate, iterations=noise.blob_radius)
    drop |= blobs | (rng.random(z.shape) < noise.random_drop)
    z[drop | ~valid] = 0.0
    return z.astype(np.float32)


def projector_shadow(scene, depth: np.ndarray, k: CameraIntrinsics, T_wc: Pose, baseline: float = 0.075) -> np.ndarray:
    """(H, W) bool: pixels whose surface point the projector, `baseline` [m] along the camera's x
    axis, cannot light (another surface lies between them): no structured light, no depth."""
    import open3d as o3d

    valid = depth > 0
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    pc = np.stack([(u - k.cx) / k.fx * depth, (v - k.cy) / k.fy * depth, depth], axis=-1)[valid]
    pw = pc @ T_wc.rotation.T + T_wc.translation
    origin = T_wc.apply(np.array([[baseline, 0.0, 0.0]]))[0]
    d = pw - origin
    dist = np.linalg.norm(d, axis=1)
    rays = np.concatenate([np.broadcast_to(origin, d.shape), d / dist[:, None]], axis=1)
    t = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()  # type: ignore[call-overload]
    out = np.zeros(depth.shape, bool)
    out[valid] = t < dist - 0.003
    return out
