"""The batched scene renderer: P whole-scene hypotheses of K objects, plus the static support.

`SceneRenderer` is the host side of `perception.kernels.render`: it chooses the device, builds one Warp
mesh (BVH) per model once, allocates every per-particle buffer for `max_particles` in `__init__`,
and afterwards only copies poses in and launches. Only numpy, trimesh and warp are needed.

The support surface is the z = 0 plane of `T_camera_support` (its normal is that frame's z axis):
known static geometry, infinite unless `support_half_extents` (x, y) [m] make it a finite
rectangle (a table top) centred on that frame's origin. Without `T_camera_support` the static
scene is empty.

With a `perception.static_scene.StaticScene` (the known static parts and the support's observed
extent), the static scene is instead a static image rendered once (`render_static_image`) at the
renderer's resolution: per pixel the nearest of the bounded support and the static parts, which
every hypothesis's objects are then drawn in front of (`kernels.shared.static_hit`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import warp as wp

from goalscene.domain.errors import UnknownChoiceError, choices_message
from goalscene.domain.types import CameraIntrinsics
from goalscene.perception.kernels import render as kernels
from goalscene.perception.models import ModelLibrary
from goalscene.perception.static_scene import StaticScene


def resolve_device(device: str) -> wp.Device:
    """The Warp device named `device` ("cpu", "cuda", "cuda:0", ...); UnknownChoiceError otherwise."""
    try:
        return wp.get_device(device)
    except (RuntimeError, ValueError, KeyError) as exc:
        valid = [d.alias for d in wp.get_devices()]
        raise UnknownChoiceError(choices_message("device", str(device), valid)) from exc


class SceneRenderer:
    """Renders depth [m] and camera-frame unit normals of many scene hypotheses at once."""

    def __init__(
        self,
        models: ModelLibrary,
        object_names: Sequence[str],
        intrinsics: CameraIntrinsics,
        max_particles: int,
        *,
        device: str = "cpu",
        T_camera_support: np.ndarray | None = None,
        support_half_extents: tuple[float, float] | None = None,
        static: StaticScene | None = None,
    ) -> None:
        if max_particles < 1:
            raise ValueError(f"max_particles must be at least 1, got {max_particles}")
        names = tuple(object_names)
        if not names:
            raise ValueError("a scene needs at least one object")
        for n in names:
            models.radius(n)  # UnknownObjectError, listing the models, for a name not in the library
        self.device = resolve_device(device)
        self.intrinsics = intrinsics
        self.object_names = names
        self.max_particles = int(max_particles)
        K, P = len(names), self.max_particles
        dev = self.device
        wp.load_module(kernels, device=dev)

        self._meshes: dict[str, wp.Mesh] = {}
        for n in dict.fromkeys(names):
            pts: wp.array = wp.array(models.vertices(n), dtype=wp.vec3, device=dev)
            idx: wp.array = wp.array(models.faces(n).reshape(-1), dtype=wp.int32, device=dev)
            self._meshes[n] = wp.Mesh(points=pts, indices=idx, bvh_constructor="sah")
        self.mesh_ids: wp.array = wp.array(
            np.array([self._meshes[n].id for n in names], dtype=np.uint64), dtype=wp.uint64, device=dev
        )
        self.radius: wp.array = wp.array(
            np.array([models.radius(n) for n in names], dtype=np.float32), dtype=float, device=dev
        )
        self.bounds_lo: wp.array = wp.array(
            np.array([models.vertices(n).min(axis=0) for n in names]), dtype=wp.vec3, device=dev
        )
        self.bounds_hi: wp.array = wp.array(
            np.array([models.vertices(n).max(axis=0) for n in names]), dtype=wp.vec3, device=dev
        )

        self.T_camera_objects = wp.zeros((P, K), dtype=wp.mat44, device=dev)
        self.R_object_camera = wp.zeros((P, K), dtype=wp.mat33, device=dev)
        self.origin_object = wp.zeros((P, K), dtype=wp.vec3, device=dev)
        self.boxes = wp.zeros((P, K), dtype=wp.vec4i, device=dev)
        self.roi = wp.zeros(P, dtype=wp.vec4i, device=dev)
        if dev.is_cuda:
            self._T_host = wp.zeros((P, K), dtype=wp.mat44, device="cpu", pinned=True)
        else:
            self._T_host = self.T_camera_objects
        self._T_host_np = self._T_host.numpy()

        self.has_plane = 0
        plane = np.eye(4, dtype=np.float32)
        extent = np.array([-1.0, -1.0], dtype=np.float32)
        if T_camera_support is not None:
            T = np.asarray(T_camera_support, dtype=np.float64)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise ValueError(f"T_camera_support must be a finite (4, 4) transform, got shape {T.shape}")
            plane = T.astype(np.float32)
            self.has_plane = 1
            if support_half_extents is not None:
                ex = np.asarray(support_half_extents, dtype=np.float32)
                if ex.shape != (2,) or np.any(ex <= 0):
                    raise ValueError(
                        f"support_half_extents must be two positive lengths [m], got {support_half_extents}"
                    )
                extent = ex
        self.plane = wp.mat44(*plane.reshape(-1).tolist())
        self.extent = wp.vec2(float(extent[0]), float(extent[1]))
        self.has_static = 0
        self.static: wp.array = wp.zeros((1, 1), dtype=wp.vec4, device=dev)  # read only with has_static
        if static is not None:
            self.static = render_static_image(static, intrinsics, self.plane, self.extent, self.has_plane, dev)
            self.has_static = 1

    @property
    def static_args(self) -> tuple:
        """The kernels' static-scene arguments: plane, extent, has_plane, static image, has_static."""
        return (self.plane, self.extent, self.has_plane, self.static, self.has_static)

    def static_image(self) -> np.ndarray | None:
        """The static image (H, W, 4) float32: (t [m], normal facing the camera), t = 1e10 where
        nothing static is hit; None without a static scene (the support is then cast per ray)."""
        return self.static.numpy() if self.has_static else None

    @property
    def camera_args(self) -> tuple[float, float, float, float]:
        k = self.intrinsics
        return (float(k.fx), float(k.fy), float(k.cx), float(k.cy))

    def upload(self, T_camera_objects: np.ndarray, pad_to: int | None = None) -> int:
        """Copy particle poses (P, K, 4, 4) [m] into the device buffer; returns P. No allocation.
        With `pad_to` (<= max_particles), rows P to pad_to repeat the last particle."""
        T = np.asarray(T_camera_objects)
        K = len(self.object_names)
        if T.ndim != 4 or T.shape[1:] != (K, 4, 4):
            raise ValueError(f"T_camera_objects must be (P, {K}, 4, 4), got {T.shape}")
        P = T.shape[0]
        if not 1 <= P <= self.max_particles:
            raise ValueError(f"between 1 and max_particles={self.max_particles} particles, got {P}")
        self._T_host_np[:P] = T
        if pad_to is not None and pad_to > P:
            self._T_host_np[P:pad_to] = T[-1]
        if self.device.is_cuda:
            wp.copy(self.T_camera_objects, self._T_host, count=max(P, pad_to or 0) * K)
        return P

    def launch_prepare(self, P: int) -> None:
        """Inverse poses, sphere boxes and the region of interest of particles [0, P)."""
        k = self.intrinsics
        wp.launch(
            kernels.prepare_particles,
            dim=P,
            inputs=[
                self.T_camera_objects,
                self.radius,
                self.bounds_lo,
                self.bounds_hi,
                *self.camera_args,
                int(k.width),
                int(k.height),
            ],
            outputs=[self.R_object_camera, self.origin_object, self.boxes, self.roi],
            device=self.device,
        )

    def regions(self, T_camera_objects: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-object pixel boxes (P, K, 4) and per-particle ROI boxes (P, 4), (u0, v0, u1, v1)."""
        P = self.upload(T_camera_objects)
        self.launch_prepare(P)
        return self.boxes.numpy()[:P].copy(), self.roi.numpy()[:P].copy()

    def render(self, T_camera_objects: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Depth (P, H, W) float32 [m] (0 = no hit) and unit normals (P, H, W, 3) facing the camera.

        Allocates its (P, H, W) outputs on every call: for inspection and tests, not the filter loop.
        """
        P = self.upload(T_camera_objects)
        self.launch_prepare(P)
        k = self.intrinsics
        depth = wp.zeros((P, k.height, k.width), dtype=float, device=self.device)
        normals = wp.zeros((P, k.height, k.width), dtype=wp.vec3, device=self.device)
        wp.launch(
            kernels.render_images,
            dim=(P, k.height, k.width),
            inputs=[
                self.mesh_ids,
                self.R_object_camera,
                self.origin_object,
                self.boxes,
                *self.static_args,
                *self.camera_args,
            ],
            outputs=[depth, normals],
            device=self.device,
        )
        return depth.numpy(), normals.numpy()


def render_static_image(
    static: StaticScene,
    intrinsics: CameraIntrinsics,
    plane: wp.mat44,
    extent: wp.vec2,
    has_plane: int,
    device: wp.Device,
) -> wp.array:
    """The static image (H, W) of vec4 (t [m], normal facing the camera; t = 1e10 where missed):
    the support plane (`plane`, `extent`, `has_plane` as the renderer holds them) within
    `static.bound`, and `static`'s parts (`kernels.render.render_static`; reference:
    `perception.static_scene.render_static_reference`)."""
    k = intrinsics
    out = wp.zeros((k.height, k.width), dtype=wp.vec4, device=device)
    mesh = _static_mesh(static, device)
    bound: wp.array = wp.array(static.bound.reshape(-1, 3), dtype=wp.vec3, device=device)
    wp.launch(
        kernels.render_static,
        dim=(k.height, k.width),
        inputs=[
            mesh.id if mesh is not None else wp.uint64(0),
            int(mesh is not None),
            plane,
            extent,
            int(has_plane),
            bound,
            float(k.fx),
            float(k.fy),
            float(k.cx),
            float(k.cy),
        ],
        outputs=[out],
        device=device,
    )
    wp.synchronize_device(device)  # the mesh lives until here
    return out


def static_distance(
    static: StaticScene, points: np.ndarray, max_dist: float, device: str | wp.Device = "cpu"
) -> np.ndarray:
    """Distance (N,) [m] of camera-frame points (N, 3) to the static parts (`kernels.render.static_distance`),
    capped at `max_dist` [m]; all `max_dist` without parts (reference: `static_scene.static_distance_reference`)."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    dev = resolve_device(device) if isinstance(device, str) else device
    mesh = _static_mesh(static, dev)
    if mesh is None or len(pts) == 0:
        return np.full(len(pts), float(max_dist))
    wp.load_module(kernels, device=dev)
    out = wp.zeros(len(pts), dtype=float, device=dev)
    wp.launch(
        kernels.static_distance,
        dim=len(pts),
        inputs=[mesh.id, wp.array(pts, dtype=wp.vec3, device=dev), float(max_dist)],
        outputs=[out],
        device=dev,
    )
    return out.numpy().astype(np.float64)


def _static_mesh(static: StaticScene, device: wp.Device) -> wp.Mesh | None:
    """The static parts as one Warp mesh (BVH) on `device`, None without parts; the caller keeps
    it alive until the launches that use its id have finished."""
    if not static.has_parts:
        return None
    pts: wp.array = wp.array(static.vertices, dtype=wp.vec3, device=device)
    idx: wp.array = wp.array(static.faces.reshape(-1), dtype=wp.int32, device=device)
    return wp.Mesh(points=pts, indices=idx, bvh_constructor="sah")
