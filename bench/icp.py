"""Batched scene ICP (`perception.icp.SceneICP`) against the per-scene loop it replaces.

Synthetic scene: K trimesh primitives (boxes, a cylinder) side by side ~0.7 m from the camera,
`--samples` surface samples each, `--observed` camera-facing points sampled from the true poses;
B hypotheses, each object 1 cm / 5 degrees off. "per-scene" is the former `ParticleFilter.icp` (one
scene at a time, a Python loop over iterations and objects; correspondences from the brute-force
device kernel `bench.nearest_kernel.nearest_point` on CUDA, a SciPy KD-tree on the CPU), "batched" is SceneICP
(backend warp on CUDA (a CUDA graph), kdtree on the CPU; `--backends` to choose). Prints ms per call
of B scenes, the largest pose difference from the per-scene loop's answers, and the translation
error to truth (median and max over objects and scenes; both versions share the scheme's local
minima, e.g. a flat box seen face-on slides in its plane).

    .venv/bin/python -m bench.icp --device cuda:0
    .venv/bin/python -m bench.icp --device cpu --batches 1 4
    .venv/bin/python -m bench.icp --device cpu --rough --batches 150 --iterations 10 --max-points 1500

`--compare FILE`: also time another version's SceneICP on the same cases, e.g. the one before a change:
`git show REV:perception/icp.py > /tmp/icp_old.py`, then `--compare /tmp/icp_old.py`.

`--rough`: the multi-start's fits instead: one object per scene in a random orientation and 1 cm
off, the others at the truth and fixed (a per-scene movable mask); "truth" then still counts every
object (most of the rough ones do not reach the truth: the multi-start scores them after).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from goalscene.domain.rotations import exp_so3
from goalscene.perception.icp import SceneICP, icp_reference, subsample_stride


def scene(rng: np.random.Generator, K: int, n_samples: int, n_observed: int):
    """Model samples, normals, radii (per object), observed points (N, 3) and true poses (K, 4, 4)."""
    import trimesh

    shapes = [
        trimesh.creation.box(extents=(0.06, 0.04, 0.10)),
        trimesh.creation.cylinder(radius=0.03, height=0.08, sections=32),
        trimesh.creation.box(extents=(0.08, 0.05, 0.03)),
    ]
    pts, nrm, radii, obs = [], [], [], []
    T = np.tile(np.eye(4), (K, 1, 1))
    for k in range(K):
        mesh = shapes[k % len(shapes)]
        p, f = trimesh.sample.sample_surface(mesh, n_samples, seed=int(rng.integers(2**31)))
        pts.append(np.asarray(p)), nrm.append(np.asarray(mesh.face_normals[f]))
        radii.append(float(np.linalg.norm(mesh.vertices, axis=1).max()))
        T[k, :3, :3] = exp_so3(rng.normal(size=3))
        T[k, :3, 3] = [(k - (K - 1) / 2) * 0.16, 0.0, 0.7]
        q, g = trimesh.sample.sample_surface(mesh, n_observed // K * 2, seed=int(rng.integers(2**31)))
        x, xn = np.asarray(q) @ T[k, :3, :3].T + T[k, :3, 3], mesh.face_normals[g] @ T[k, :3, :3].T
        obs.append(x[np.einsum("ij,ij->i", x, xn) < 0])
    obs = np.concatenate(obs)
    return pts, nrm, radii, obs + 0.001 * rng.normal(size=obs.shape), T


def perturb(T: np.ndarray, rng: np.random.Generator, B: int) -> np.ndarray:
    out = np.repeat(T[None], B, axis=0)
    for b in range(B):
        for k in range(len(T)):
            a, d = rng.normal(size=3), rng.normal(size=3)
            out[b, k, :3, :3] = exp_so3(a / np.linalg.norm(a) * np.radians(5.0)) @ T[k, :3, :3]
            out[b, k, :3, 3] += d / np.linalg.norm(d) * 0.01
    return out


class DeviceNearest:
    """The old correspondence search: `bench.nearest_kernel.nearest_point` (brute force, one thread per query)
    on `device`, with a host round trip per call (upload points and queries, download answers)."""

    def __init__(self, device: str) -> None:
        import warp as wp

        self.wp, self.device = wp, wp.get_device(device)

    def __call__(self, points: np.ndarray, query: np.ndarray, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
        """(distance [m], index) per query point, (inf, len(points)) where none is that near."""
        from bench.nearest_kernel import nearest_point

        wp, dev = self.wp, self.device
        q = wp.array(np.asarray(query, np.float32), dtype=wp.vec3, device=dev)
        p = wp.array(np.asarray(points, np.float32), dtype=wp.vec3, device=dev)
        idx = wp.zeros(len(query), dtype=wp.int32, device=dev)
        d2 = wp.zeros(len(query), dtype=float, device=dev)
        wp.launch(
            nearest_point,
            dim=len(query),
            inputs=[q, p, len(points), float(max_distance) ** 2],
            outputs=[idx, d2],
            device=dev,
        )
        j = idx.numpy().astype(np.int64)
        return np.where(j < len(points), np.sqrt(d2.numpy().astype(np.float64)), np.inf), j


def rough(T: np.ndarray, rng: np.random.Generator, B: int) -> tuple[np.ndarray, np.ndarray]:
    """B copies of T (K, 4, 4), one object each (a (B, K) movable mask) turned at random and 1 cm off."""
    from goalscene.domain.rotations import random_rotations

    K = len(T)
    k = rng.integers(K, size=B)
    out = np.repeat(T[None], B, axis=0)
    out[np.arange(B), k, :3, :3] = random_rotations(B, rng)
    out[np.arange(B), k, :3, 3] += rng.normal(size=(B, 3)) * 0.01
    mask = np.zeros((B, K), dtype=bool)
    mask[np.arange(B), k] = True
    return out, mask


class PerScene:
    """`ParticleFilter.icp`'s loop, one scene (K, 4, 4) per call, with the same observed points:
    `icp_reference` with the old correspondence search (the device kernel on CUDA, else a KD-tree)."""

    def __init__(self, pts, nrm, radii, obs, device: str) -> None:
        self.shapes, self.obs = (pts, nrm, np.asarray(radii)), obs
        self.nearest = DeviceNearest(device) if device.startswith("cuda") else _kd_nearest

    def __call__(self, T: np.ndarray, n_it: int, max_distance: float = 0.02, movable=None) -> np.ndarray:
        return icp_reference(*self.shapes, self.obs, T, n_it, max_distance, movable=movable, nearest=self.nearest)


def _kd_nearest(points: np.ndarray, query: np.ndarray, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.spatial import cKDTree

    return cKDTree(points).query(query, k=1, distance_upper_bound=max_distance)


def _time(fn, repeat: int) -> tuple[float, np.ndarray]:
    out = fn()  # warm-up: compilation, graph capture, buffer growth
    t0 = time.perf_counter()
    for _ in range(repeat):
        out = fn()
    return (time.perf_counter() - t0) / repeat * 1e3, out


def _truth(Ta: np.ndarray, Tb: np.ndarray) -> str:
    dt = np.linalg.norm(Ta[..., :3, 3] - Tb[..., :3, 3], axis=-1) * 1e3
    return f"{np.median(dt):.2f} / {dt.max():.1f}"


def _err(Ta: np.ndarray, Tb: np.ndarray) -> tuple[float, float]:
    dt = np.linalg.norm(Ta[..., :3, 3] - Tb[..., :3, 3], axis=-1).max()
    c = (np.einsum("...ij,...ij->...", Ta[..., :3, :3], Tb[..., :3, :3]) - 1.0) / 2.0
    return float(dt), float(np.degrees(np.arccos(np.clip(c, -1, 1)).max()))


def _load(path: str):
    """The module of an icp.py file, e.g. `git show REV:perception/icp.py > FILE` (its imports from
    goalscene resolve to this tree)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("icp_compared", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 4, 16])
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--objects", type=int, default=3)
    ap.add_argument("--samples", type=int, default=1500)
    ap.add_argument("--observed", type=int, default=12000)
    ap.add_argument("--backends", nargs="+", default=None, help="warp and/or kdtree (default: the device's)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rough", action="store_true", help="one object per scene rough and movable (multi-start fits)")
    ap.add_argument("--max-points", type=int, default=4000, help="observed points kept (strided)")
    ap.add_argument(
        "--compare",
        type=str,
        default=None,
        metavar="FILE",
        help="also the SceneICP of another icp.py (e.g. an old one)",
    )
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    pts, nrm, radii, obs, T_true = scene(rng, args.objects, args.samples, args.observed)
    obs = obs[:: subsample_stride(len(obs), args.max_points)]  # the same points for both
    backends = args.backends or ["warp" if args.device.startswith("cuda") else "kdtree"]
    print(
        f"device {args.device}, K={args.objects}, {args.samples} samples/object, {len(obs)} observed points, "
        f"{args.iterations} iterations"
    )
    old = PerScene(pts, nrm, radii, obs, args.device)
    icps = {b: SceneICP(pts, nrm, radii, obs, device=args.device, backend=b) for b in backends}
    if args.compare:
        other = _load(args.compare)
        icps.update({f"{b} (file)": other.SceneICP(pts, nrm, radii, obs, args.device, backend=b) for b in backends})
    print(
        f"{'B':>4} {'version':>16} {'ms/call':>10} {'ms/scene':>10} {'vs per-scene mm/deg':>20} {'truth med/max mm':>17}"
    )
    for B in args.batches:
        T0, mask = rough(T_true, rng, B) if args.rough else (perturb(T_true, rng, B), None)
        movs = [None if mask is None else np.flatnonzero(m) for m in (mask if mask is not None else [None] * B)]
        ms, ref = _time(
            lambda T0=T0, movs=movs: np.stack([old(T, args.iterations, movable=m) for T, m in zip(T0, movs)]),
            args.repeat,
        )
        print(f"{B:>4} {'per-scene':>16} {ms:>10.2f} {ms / B:>10.2f} {'':>20} {_truth(ref, T_true):>17}")
        for name, icp in icps.items():
            ms, out = _time(
                lambda icp=icp, T0=T0, mask=mask: icp(T0, iterations=args.iterations, movable=mask), args.repeat
            )
            dt, dr = _err(out, ref)
            print(
                f"{B:>4} {'batched ' + name:>16} {ms:>10.2f} {ms / B:>10.2f} {f'{dt * 1e3:.3f} / {dr:.3f}':>20} "
                f"{_truth(out, T_true):>17}"
            )


if __name__ == "__main__":
    main()
