"""Observation preprocessing: back-projection and normal maps on analytic depth images."""

from __future__ import annotations

import numpy as np
import pytest

from goalscene.domain.errors import ObservationError
from goalscene.domain.types import CameraIntrinsics
from goalscene.perception.camera import pixel_rays
from goalscene.perception.observation import clean_depth, depth_to_points, estimate_normals, image_normals

K = CameraIntrinsics(fx=150.0, fy=155.0, cx=63.5, cy=47.2, width=128, height=96)


def plane_depth(n: np.ndarray, offset: float) -> np.ndarray:
    """Depth (H, W) of the plane n . p = offset seen through every pixel."""
    rays = pixel_rays(K).astype(np.float64)
    return (offset / (rays @ n)).astype(np.float32)


def sphere_depth(c: np.ndarray, r: float) -> np.ndarray:
    """Depth of the near side of a sphere (0 where the ray misses it)."""
    rays = pixel_rays(K).astype(np.float64)
    a = np.einsum("...i,...i", rays, rays)
    b = rays @ c
    disc = b * b - a * (c @ c - r * r)
    t = (b - np.sqrt(np.maximum(disc, 0))) / a
    return np.where(disc > 0, t, 0.0).astype(np.float32)


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.einsum("...i,...i", a, b), -1.0, 1.0)))


def test_depth_to_points_back_projects_and_drops_holes() -> None:
    rng = np.random.default_rng(0)
    d = rng.uniform(0.4, 1.2, (96, 128)).astype(np.float32)
    d[5, 7] = 0.0
    d[9, 3] = np.nan
    d[11, 2] = -1.0
    p = depth_to_points(d, K)
    assert p.shape == (96, 128, 3) and p.dtype == np.float32
    v, u = 40, 90
    np.testing.assert_allclose(p[v, u], [(u - K.cx) / K.fx * d[v, u], (v - K.cy) / K.fy * d[v, u], d[v, u]], rtol=1e-6)
    for v, u in ((5, 7), (9, 3), (11, 2)):
        assert np.all(p[v, u] == 0)
    assert clean_depth(d)[9, 3] == 0.0


@pytest.mark.parametrize("method", [estimate_normals, image_normals])
def test_normals_of_a_tilted_plane_face_the_camera(method) -> None:
    n = np.array([0.2, -0.5, -1.0])
    n /= np.linalg.norm(n)
    d = plane_depth(n, -0.7)  # n . p = -0.7: n already faces the camera at the origin
    assert np.all(d > 0)
    d[30:34, 40:44] = 0.0  # a hole
    got = method(d, K)
    assert got.shape == (96, 128, 3) and got.dtype == np.float32
    assert np.all(got[31, 41] == 0)
    inner = np.zeros(d.shape, bool)
    inner[3:-3, 3:-3] = True
    inner[27:37, 37:47] = False
    assert np.percentile(angle_deg(got[inner], n), 99) < 1.0


@pytest.mark.parametrize("method", [estimate_normals, image_normals])
def test_normals_of_a_sphere_are_radial(method) -> None:
    c = np.array([0.02, -0.01, 0.6])
    r = 0.15
    d = sphere_depth(c, r)
    got = method(d, K)
    pts = depth_to_points(d, K).astype(np.float64)
    radial = (pts - c) / r
    seen = d > 0
    assert np.all(got[~seen] == 0)
    # away from the silhouette (where the neighbourhood is cut off), normals are radial
    rim = np.einsum("...i,...i", radial, -pts / np.maximum(np.linalg.norm(pts, axis=-1, keepdims=True), 1e-9))
    inner = seen & (rim > 0.5)
    assert inner.sum() > 1000
    assert np.median(angle_deg(got[inner], radial[inner])) < 1.0
    assert np.percentile(angle_deg(got[inner], radial[inner]), 95) < 3.0
    assert np.all(np.einsum("...i,...i", got[seen], pts[seen]) <= 1e-6)  # towards the camera


def test_bad_observations() -> None:
    with pytest.raises(ObservationError, match="no valid pixel"):
        estimate_normals(np.zeros((96, 128), np.float32), K)
    with pytest.raises(ObservationError, match="128x96"):
        depth_to_points(np.ones((10, 12), np.float32), K)
    with pytest.raises(ObservationError, match=r"\(H, W\)"):
        clean_depth(np.ones((2, 3, 4)))


def test_kinect_v1_holes_and_quantisation_are_data_not_errors():
    """A tilted plane as a Kinect v1 sees it (whole mm, disparity steps, hole blobs, dropouts)."""
    from goalscene.perception.synthetic_v2_sensors import degrade_kinect

    n = np.array([0.0, -0.5, -1.0]) / np.linalg.norm([0.0, -0.5, -1.0])
    d = degrade_kinect(plane_depth(n, -0.9), np.random.default_rng(0))
    holes = d == 0
    assert 0.01 < holes.mean() < 0.3
    pts = depth_to_points(d, K)
    assert np.all(pts[holes] == 0) and np.all(pts[~holes][:, 2] > 0)
    nrm = image_normals(d, K, max_jump=0.02)
    ok = np.linalg.norm(nrm, axis=-1) > 0
    assert not np.any(ok & holes) and ok.mean() > 0.3
    # the normals (facing the camera, as n does) still follow the plane: the median error is the noise
    # of a 3x3 support (about 11 degrees here), not the steps of the quantisation
    assert np.median(np.degrees(np.arccos(np.clip(nrm[ok] @ n, -1, 1)))) < 15.0
    with pytest.raises(ObservationError):
        clean_depth(np.zeros_like(d))
