"""Batched multi-object point-to-plane ICP: B whole-scene hypotheses of K objects in one call.

Each observed point (camera frame) pulls on the nearest camera-facing surface sample of any object
of its scene within a shrinking distance (`max_distance` down to a quarter of it, geometrically
over the iterations); each movable object with at least 12 correspondences then takes one
linearised point-to-plane step about its own centre. This is `ParticleFilter.icp`'s scheme, with
the scenes of a batch processed together:

- on "cuda:N" (backend "warp"), five kernel launches per iteration for the whole batch
  (`perception.kernels.icp.icp_transform`, `fill_uint64` (clears the correspondence keys),
  `icp_nearest` (brute force, `nearest_lanes` threads per observed point, over the samples of the
  objects whose bounding spheres come that near), `icp_normal_equations`, `icp_solve_update` (a
  float64 Cholesky solve and the pose update on the device)), so the loop never waits for the
  host; on CUDA the whole loop is captured in a CUDA graph per (batch size, iterations,
  max_distance) and costs one launch;
- on "cpu" (backend "kdtree"), `perception.icp_kdtree.KDTreeICP`: one SciPy KD-tree per model in
  its model frame, built once, queried with the observed points carried into each pose's frame
  (all scenes in one query per object and iteration, SciPy's threads on all cores), objects that
  stay searched once per call; NumPy for everything else, batched over scenes and objects.

Deviations from the former `ParticleFilter.icp`: the observed points are subsampled once, at
construction, by a stride to at most `max_points` (default 4000), instead of per call to ~3000 of
the points kept near that call's objects. The "fewer than 10 kept points: unchanged" rule holds
by construction (every point within the correspondence distance of a sample is within
max_distance of that object's bounding sphere, i.e. kept, so fewer than 10 kept points never give
an object its 12 rows): the kept mask only saves work. `icp_reference` (a slow per-scene loop,
brute-force NumPy) is the definition both backends are tested against.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from goalscene.domain.errors import UnknownChoiceError, choices_message
from goalscene.domain.rotations import exp_so3
from goalscene.perception.graphs import padded_size

if TYPE_CHECKING:
    import warp as wp

BACKENDS = ("warp", "kdtree")
MIN_ROWS = 12  # correspondences an object needs to move in an iteration
MIN_KEPT = 10  # observed points a scene needs near its objects to be refined at all


def subsample_stride(n: int, max_points: int) -> int:
    """The stride that leaves at most `max_points` of `n` points."""
    return max(1, -(-int(n) // int(max_points)))


def schedule(iterations: int, max_distance: float) -> np.ndarray:
    """Correspondence distance [m] per iteration: max_distance down to max_distance / 4."""
    n = int(iterations)
    return max_distance * 0.25 ** (np.arange(n) / max(n - 1, 1))


def movable_mask(K: int, movable: Sequence[int] | None) -> np.ndarray:
    """(K,) bool: the `movable` objects (indices; None: all)."""
    mask = np.zeros(K, dtype=bool)
    idx = np.arange(K) if movable is None else np.asarray(list(movable), dtype=np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= K):
        raise ValueError(f"movable objects must be in 0..{K - 1}, got {idx.tolist()}")
    mask[idx] = True
    return mask


def _movable_masks(B: int, K: int, movable) -> np.ndarray:
    """(B, K) bool: `movable` as indices for every scene (None: all), or a (B, K) bool mask."""
    if isinstance(movable, np.ndarray) and movable.dtype == bool:
        if movable.shape != (B, K):
            raise ValueError(f"a movable mask must be ({B}, {K}), got {movable.shape}")
        return movable
    return np.broadcast_to(movable_mask(K, movable), (B, K))


def nearest_brute_force(points: np.ndarray, query: np.ndarray, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """For each query point (M, 3), the (distance [m], index) of the nearest of `points` (S, 3)
    closer than `max_distance`, else (inf, S): `cKDTree.query(..., distance_upper_bound=)`'s answer."""
    d2 = ((query[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)
    j = np.argmin(d2, axis=1)
    d2 = d2[np.arange(len(query)), j]
    ok = d2 < max_distance * max_distance
    return np.where(ok, np.sqrt(d2), np.inf), np.where(ok, j, len(points))


def icp_reference(
    points: Sequence[np.ndarray],
    normals: Sequence[np.ndarray],
    radii: Sequence[float],
    observed: np.ndarray,
    T: np.ndarray,
    iterations: int = 30,
    max_distance: float = 0.02,
    movable: Sequence[int] | None = None,
    max_points: int = 4000,
    nearest=nearest_brute_force,
) -> np.ndarray:
    """The definition, one scene at a time, in float64 (slow; for tests, and the per-scene loop
    the batched class replaced: bench/icp.py passes it the old correspondence searches).

    points, normals: per object k, its surface samples and unit normals (n_k, 3), model frame [m];
    radii: per object, its bounding radius [m] (max vertex norm); observed (N, 3): camera-frame
    points [m], strided to at most `max_points`; T (B, K, 4, 4) or (K, 4, 4): T_camera_object;
    nearest(points, query, max_distance) -> (distance, index), `nearest_brute_force`'s contract.
    Returns the refined poses, T's shape, float64.
    """
    T = np.array(T, dtype=np.float64)
    single = T.ndim == 3
    T = T[None] if single else T
    K = len(points)
    mov = movable_mask(K, movable)
    obs_all = np.asarray(observed, dtype=np.float64).reshape(-1, 3)
    obs_all = obs_all[:: subsample_stride(len(obs_all), max_points)]
    r = np.asarray(radii, dtype=np.float64)
    for T_s in T:
        near = np.min(np.linalg.norm(obs_all[:, None] - T_s[None, :, :3, 3], axis=2) - r, axis=1)
        obs = obs_all[near < max_distance]
        if len(obs) < MIN_KEPT:
            continue
        for dmax in schedule(iterations, max_distance):
            xs, ns, os_ = [], [], []
            for k in range(K):
                x = points[k] @ T_s[k, :3, :3].T + T_s[k, :3, 3]
                n = normals[k] @ T_s[k, :3, :3].T
                vis = np.einsum("ij,ij->i", n, x) < 0
                xs.append(x[vis])
                ns.append(n[vis])
                os_.append(np.full(int(vis.sum()), k))
            X, Nn, O = np.concatenate(xs), np.concatenate(ns), np.concatenate(os_)
            if len(X) == 0:
                break
            dist, j = nearest(X, obs, dmax)
            ok = np.isfinite(dist)
            for k in np.flatnonzero(mov).tolist():
                sel = ok & (O[np.minimum(j, len(X) - 1)] == k)
                if sel.sum() < MIN_ROWS:
                    continue
                src, nn, dst = X[j[sel]], Nn[j[sel]], obs[sel]
                c = T_s[k, :3, 3].copy()
                A = np.concatenate([np.cross(src - c, nn), nn], axis=1)
                b = -np.einsum("ij,ij->i", src - dst, nn)
                x = np.linalg.solve(A.T @ A + 1e-6 * len(A) * np.eye(6), A.T @ b)
                T_s[k, :3, :3] = exp_so3(x[:3]) @ T_s[k, :3, :3]
                T_s[k, :3, 3] = c + x[3:]
    return T[0] if single else T


class SceneICP:
    """Multi-object point-to-plane ICP of B scenes at once against one set of observed points.

    points, normals: per object k (K objects), its surface samples and unit normals (n_k, 3),
    model frame [m] (~1500 each); radii: per object, its bounding radius [m] (max vertex norm);
    observed (N, 3): the camera-frame points above the support [m], strided once to at most
    `max_points`; device: "cpu" or "cuda[:N]"; backend: "warp" (kernels, the default on CUDA) or
    "kdtree" (SciPy, the default on the CPU); lanes: threads per (scene, object) summing the normal
    equations (default 128 on CUDA, 1 on the CPU); nearest_lanes: threads per (scene, observed
    point) searching its nearest sample (default 16 on CUDA, 1 on the CPU); use_graph: capture the
    loop in a CUDA graph (CUDA only); pad_batches: launch padded batch sizes
    (`perception.graphs.padded_size`, default: with graphs), so that a few graphs serve every batch
    size; workers: the KD-tree backend's query threads (-1: all cores). Device buffers are
    allocated here and grown to the largest batch seen.
    """

    def __init__(
        self,
        points: Sequence[np.ndarray],
        normals: Sequence[np.ndarray],
        radii: Sequence[float],
        observed: np.ndarray,
        device: str = "cpu",
        *,
        backend: str | None = None,
        max_points: int = 4000,
        lanes: int | None = None,
        nearest_lanes: int | None = None,
        use_graph: bool = True,
        pad_batches: bool | None = None,
        workers: int = -1,
    ) -> None:
        if not (len(points) == len(normals) == len(radii)) or len(points) == 0:
            raise ValueError("points, normals and radii need one entry per object (at least one)")
        self.K = len(points)
        self.points = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in points]
        self.normals = [np.asarray(n, dtype=np.float64).reshape(-1, 3) for n in normals]
        self.radii = np.asarray(radii, dtype=np.float64)
        obs = np.asarray(observed, dtype=np.float64).reshape(-1, 3)
        self.observed = obs[:: subsample_stride(len(obs), max_points)]  # (N, 3) [m]
        self._P = np.concatenate(self.points)  # (S, 3)
        self._Nrm = np.concatenate(self.normals)
        self._owner = np.concatenate([np.full(len(p), k, dtype=np.int32) for k, p in enumerate(self.points)])
        self.device_name = str(device)
        is_cuda = self.device_name.startswith("cuda")
        backend = backend or ("warp" if is_cuda else "kdtree")
        if backend not in BACKENDS:
            raise UnknownChoiceError(choices_message("ICP backend", backend, BACKENDS))
        self.backend = backend
        self._cap = 0  # scenes the Warp buffers hold
        if backend == "warp":
            self._init_warp(lanes, nearest_lanes, use_graph)
            self.pad_batches = self.use_graph if pad_batches is None else bool(pad_batches)
        else:
            from goalscene.perception.icp_kdtree import KDTreeICP

            self._kdtree = KDTreeICP(self.points, self.normals, self.radii, self.observed, workers)

    # -- public --

    @property
    def capacity(self) -> int:
        """How many scenes the Warp backend's buffers hold (0 before its first call, and for the
        KD-tree backend); they grow to the largest (padded) batch seen."""
        return self._cap

    def __call__(
        self,
        T: np.ndarray,
        iterations: int = 30,
        max_distance: float = 0.02,
        movable: Sequence[int] | np.ndarray | None = None,
    ) -> np.ndarray:
        """Refined poses of scenes T (B, K, 4, 4) or one scene (K, 4, 4), T_camera_object [m],
        float64 of T's shape. `iterations` steps with correspondences within `max_distance` [m]
        shrinking to a quarter of it; only the `movable` objects (indices, default all, or per
        scene a (B, K) bool mask) move; a scene with fewer than 10 observed points within
        `max_distance` of its objects' bounding spheres comes back unchanged."""
        T = np.array(T, dtype=np.float64)
        single = T.ndim == 3
        if single:
            T = T[None]
        if T.ndim != 4 or T.shape[1:] != (self.K, 4, 4):
            raise ValueError(f"T must be (B, {self.K}, 4, 4) or ({self.K}, 4, 4), got {T.shape}")
        mov = _movable_masks(len(T), self.K, movable)
        if len(T) and int(iterations) > 0 and len(self.observed) and mov.any():
            run = self._run_warp if self.backend == "warp" else self._kdtree
            T = run(T, int(iterations), float(max_distance), mov)
        return T[0] if single else T

    # -- the Warp backend (CUDA; also runs on the CPU) --

    def _init_warp(self, lanes: int | None, nearest_lanes: int | None, use_graph: bool) -> None:
        import warp as wp

        from goalscene.perception.kernels import icp as icp_kernels
        from goalscene.perception.kernels import shared as shared_kernels

        self.wp = wp
        self.device = dev = wp.get_device(self.device_name)
        self._kernels, self._fill = icp_kernels, shared_kernels.fill_uint64
        for module in (icp_kernels, shared_kernels):  # built here, not inside a CUDA graph capture
            wp.load_module(module, device=dev)
        self.lanes = int(lanes or (128 if dev.is_cuda else 1))
        self.nearest_lanes = int(nearest_lanes or (16 if dev.is_cuda else 1))
        self.use_graph = bool(use_graph and dev.is_cuda)
        self._pts: wp.array = wp.array(self._P.astype(np.float32), dtype=wp.vec3, device=dev)
        self._nrm: wp.array = wp.array(self._Nrm.astype(np.float32), dtype=wp.vec3, device=dev)
        self._own: wp.array = wp.array(self._owner, dtype=wp.int32, device=dev)
        self._rad: wp.array = wp.array(self.radii.astype(np.float32), dtype=float, device=dev)
        self._obs: wp.array = wp.array(self.observed.astype(np.float32), dtype=wp.vec3, device=dev)
        starts = np.concatenate([[0], np.cumsum([len(p) for p in self.points])]).astype(np.int32)
        self._starts: wp.array = wp.array(starts, dtype=wp.int32, device=dev)
        self._cap = 0
        self._graphs: dict[tuple, object] = {}

    def _grow(self, B: int) -> None:
        wp, dev, K = self.wp, self.device, self.K
        S, N = len(self._P), len(self.observed)
        self._cap = B
        self._graphs.clear()
        self._R = wp.zeros((B, K), dtype=wp.mat33d, device=dev)
        self._t = wp.zeros((B, K), dtype=wp.vec3d, device=dev)
        self._x = wp.zeros((B, S), dtype=wp.vec3, device=dev)
        self._n = wp.zeros((B, S), dtype=wp.vec3, device=dev)
        self._keep = wp.zeros((B, N), dtype=wp.int32, device=dev)
        self._key = wp.zeros((B, N), dtype=wp.uint64, device=dev)
        self._H = wp.zeros((B, K), dtype=wp.spatial_matrixd, device=dev)
        self._g = wp.zeros((B, K), dtype=wp.spatial_vectord, device=dev)
        self._count = wp.zeros((B, K), dtype=wp.int32, device=dev)
        self._movable = wp.zeros((B, K), dtype=wp.int32, device=dev)
        if dev.is_cuda:
            self._R_host = wp.zeros((B, K), dtype=wp.mat33d, device="cpu", pinned=True)
            self._t_host = wp.zeros((B, K), dtype=wp.vec3d, device="cpu", pinned=True)
            self._movable_host = wp.zeros((B, K), dtype=wp.int32, device="cpu", pinned=True)
        else:
            self._R_host, self._t_host, self._movable_host = self._R, self._t, self._movable

    def _launch(self, B: int, n_it: int, max_distance: float) -> None:
        """The whole loop for the first B scenes: 3 clears and 1 launch, then 5 launches per iteration."""
        wp, dev, kernels = self.wp, self.device, self._kernels
        S, N, K = len(self._P), len(self.observed), self.K
        self._H.zero_()
        self._g.zero_()
        self._count.zero_()
        wp.launch(
            kernels.icp_keep,
            dim=(B, N),
            inputs=[self._obs, self._t, self._rad, max_distance],
            outputs=[self._keep],
            device=dev,
        )
        for dmax in schedule(n_it, max_distance):
            wp.launch(
                kernels.icp_transform,
                dim=(B, S),
                inputs=[self._pts, self._nrm, self._own, self._R, self._t],
                outputs=[self._x, self._n],
                device=dev,
            )
            wp.launch(self._fill, dim=(B, N), inputs=[kernels.ICP_NO_MATCH], outputs=[self._key], device=dev)
            wp.launch(
                kernels.icp_nearest,
                dim=(B, N, self.nearest_lanes),
                inputs=[
                    self._obs,
                    self._keep,
                    self._x,
                    self._starts,
                    self._t,
                    self._rad,
                    float(dmax),
                    self.nearest_lanes,
                ],
                outputs=[self._key],
                device=dev,
            )
            wp.launch(
                kernels.icp_normal_equations,
                dim=(B, K, self.lanes),
                inputs=[self._obs, self._key, self._x, self._n, self._own, self._t, self.lanes],
                outputs=[self._H, self._g, self._count],
                device=dev,
            )
            wp.launch(
                kernels.icp_solve_update,
                dim=(B, K),
                inputs=[self._movable, MIN_ROWS],
                outputs=[self._H, self._g, self._count, self._R, self._t],
                device=dev,
            )

    def _run_warp(self, T: np.ndarray, n_it: int, max_distance: float, mov: np.ndarray) -> np.ndarray:
        """T (B, K, 4, 4) refined in place on the device: poses up, the loop (a graph replay on
        CUDA), poses down; one synchronisation per call."""
        wp, dev = self.wp, self.device
        n, K = len(T), self.K
        B = padded_size(n) if self.pad_batches else n  # rows n..B repeat the last scene
        if self._cap < B:
            self._grow(max(B, 2 * self._cap))
        self._R_host.numpy()[:n] = T[:, :, :3, :3]
        self._t_host.numpy()[:n] = T[:, :, :3, 3]
        self._R_host.numpy()[n:B] = T[-1, :, :3, :3]
        self._t_host.numpy()[n:B] = T[-1, :, :3, 3]
        self._movable_host.numpy()[:n] = mov
        self._movable_host.numpy()[n:B] = mov[-1]
        if dev.is_cuda:
            wp.copy(self._R, self._R_host, count=B * K)
            wp.copy(self._t, self._t_host, count=B * K)
            wp.copy(self._movable, self._movable_host, count=B * K)
        if self.use_graph:
            key = (B, n_it, max_distance)
            graph = self._graphs.get(key)
            if graph is None:
                with wp.ScopedCapture(device=dev) as capture:
                    self._launch(B, n_it, max_distance)
                graph = self._graphs[key] = capture.graph
            wp.capture_launch(graph)
        else:
            self._launch(B, n_it, max_distance)
        if dev.is_cuda:
            wp.copy(self._R_host, self._R, count=B * K)
            wp.copy(self._t_host, self._t, count=B * K)
            wp.synchronize_device(dev)
        T[:, :, :3, :3] = self._R_host.numpy()[:n]
        T[:, :, :3, 3] = self._t_host.numpy()[:n]
        return T
