"""Seeded synthetic tabletop frames: 3-5 objects in contact, rendered by an independent renderer.

The objects (the YCB-Video models where given, plus boxes and cylinders of random size) are placed
on a table at z = 0 of the world, each resting on a face: side by side (slid along the table until
they touch), stacked (dropped onto another) or leaning (tilted against another). The depth is ray
cast by open3d's `RaycastingScene` — not the Warp renderer the filter uses — and degraded like a
PrimeSense sensor: Gaussian depth noise with sigma growing with the square of the distance
(Nguyen et al., 3DIMPVT 2012), 0.1 mm quantisation, missing pixels at depth edges and in a band
where objects touch each other or the table, and a few random dropouts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception.frames import Frame

PRIMESENSE = CameraIntrinsics(570.3, 570.3, 319.5, 239.5, 640, 480)
CONTACT_GAP = 0.0015  # [m] two objects "touch" at this surface-sample distance


@dataclass(frozen=True)
class NoiseModel:
    """PrimeSense-like depth degradation; sigma(z) = a + b (z - 0.4)^2 [m]."""

    sigma_a: float = 0.0012
    sigma_b: float = 0.0019
    quantum: float = 0.0001  # [m]
    edge_jump: float = 0.01  # [m] a neighbour depth difference that makes an edge
    edge_drop: float = 0.7  # probability of losing an edge pixel
    contact_band: int = 2  # [pixels] half-width of the band lost where objects touch
    contact_drop: float = 0.8
    random_drop: float = 0.005


def _look_at(eye: np.ndarray, target: np.ndarray) -> Pose:
    """T_world_camera of an optical frame (z forward, y down) at `eye` looking at `target`."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return Pose.from_rt(np.stack([x, y, z], axis=1), eye)


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_axis(axis: np.ndarray, a: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def ycb_picks(rng: np.random.Generator, ycb_meshes: dict | None, count: int) -> dict:
    """Up to `count` - 1 of the given YCB meshes (name -> mesh), in a random order, each at most once:
    the start of a scene's object pool, the rest of which is drawn as primitives (at least one)."""
    ycb = list((ycb_meshes or {}).items())
    rng.shuffle(ycb)
    return dict(ycb[: max(0, min(len(ycb), count - 1))])


def object_pool(rng: np.random.Generator, ycb_meshes: dict | None, count: int) -> dict:
    """`count` named meshes [m]: the given YCB meshes (in random order, at most once each), then
    random boxes and cylinders of 4-12 cm."""
    import trimesh

    out = ycb_picks(rng, ycb_meshes, count)
    i = 0
    while len(out) < count:
        if rng.random() < 0.6:
            ext = rng.uniform(0.04, 0.12, size=3)
            out[f"box_{i}"] = trimesh.creation.box(extents=ext)
        else:
            out[f"cylinder_{i}"] = trimesh.creation.cylinder(
                radius=rng.uniform(0.025, 0.045), height=rng.uniform(0.05, 0.12), sections=48
            )
        i += 1
    return out


def _resting_rotation(mesh, rng: np.random.Generator) -> np.ndarray:
    """R_world_object that puts one face of the object's oriented bounding box down, random yaw;
    the two broadest faces are the likelier."""
    T_obb = np.asarray(mesh.bounding_box_oriented.primitive.transform)
    ext = np.asarray(mesh.bounding_box_oriented.primitive.extents)
    R_obb = T_obb[:3, :3]
    # footprint area when axis i points up
    area = np.array([ext[1] * ext[2], ext[0] * ext[2], ext[0] * ext[1]])
    i = rng.choice(3, p=area**2 / np.sum(area**2))
    up = R_obb[:, i] * (1 if rng.random() < 0.5 else -1)  # object-frame axis to align with world z
    # rotation taking `up` to z
    v = np.cross(up, [0, 0, 1.0])
    s, c = np.linalg.norm(v), up[2]
    R = np.eye(3) if s < 1e-9 else _rot_axis(v, np.arctan2(s, c))
    if s < 1e-9 and c < 0:
        R = _rot_axis(np.array([1.0, 0, 0]), np.pi)
    return _rot_z(rng.uniform(0, 2 * np.pi)) @ R


class _Placer:
    """Puts meshes into the world one by one without interpenetration, touching the others."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.placed: list[tuple[str, np.ndarray, np.ndarray]] = []  # name, T (4,4), world samples

        self._tree = None

    def _samples(self, mesh, n: int = 3000) -> np.ndarray:
        import trimesh

        pts, _ = trimesh.sample.sample_surface(mesh, n, seed=int(self.rng.integers(2**31)))
        return np.vstack([pts, mesh.vertices])

    def _min_dist(self, pts: np.ndarray) -> float:
        if self._tree is None:
            return np.inf
        return float(self._tree.query(pts, k=1, distance_upper_bound=0.05)[0].min())

    @staticmethod
    def _apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
        return pts @ T[:3, :3].T + T[:3, 3]

    def _slide(
        self, local: np.ndarray, R: np.ndarray, anchor_xy: np.ndarray, direction: np.ndarray, z: float
    ) -> np.ndarray:
        """Pose at the smallest distance from `anchor_xy` along `direction` without contact."""

        def T_at(s: float) -> np.ndarray:
            T = np.eye(4)
            T[:3, :3] = R
            T[:2, 3] = anchor_xy + direction * s
            T[2, 3] = z
            return T

        lo, hi = 0.0, 0.6
        while self._min_dist(self._apply(T_at(hi), local)) < CONTACT_GAP:
            hi *= 1.5
        for _ in range(22):
            mid = 0.5 * (lo + hi)
            if self._min_dist(self._apply(T_at(mid), local)) < CONTACT_GAP:
                lo = mid
            else:
                hi = mid
        return T_at(hi)

    def place(self, name: str, mesh, mode: str) -> np.ndarray:
        local = self._samples(mesh)
        R = _resting_rotation(mesh, self.rng)
        if mode == "lean" and self.placed:
            axis = np.array([*self.rng.normal(size=2), 0.0])
            R = _rot_axis(axis, np.radians(self.rng.uniform(12, 28))) @ R
        z = -float((local @ R.T)[:, 2].min())  # lowest point on the table
        if not self.placed:
            T = np.eye(4)
            T[:3, :3], T[2, 3] = R, z
        else:
            _, T_a, pts_a = self.placed[int(self.rng.integers(len(self.placed)))]
            if mode == "stack":
                T = np.eye(4)
                T[:3, :3] = R
                T[:2, 3] = T_a[:2, 3] + self.rng.normal(size=2) * 0.01
                lo, hi = z, z + float(pts_a[:, 2].max()) + 0.3
                for _ in range(22):  # drop until it touches
                    T[2, 3] = 0.5 * (lo + hi)
                    if self._min_dist(self._apply(T, local)) < CONTACT_GAP:
                        lo = T[2, 3]
                    else:
                        hi = T[2, 3]
                T[2, 3] = hi
            else:
                ang = self.rng.uniform(0, 2 * np.pi)
                T = self._slide(local, R, T_a[:2, 3], np.array([np.cos(ang), np.sin(ang)]), z)
        from scipy.spatial import cKDTree

        self.placed.append((name, T, self._apply(T, local)))
        self._tree = cKDTree(np.vstack([p for _, _, p in self.placed]))
        return T


def render_depth(
    meshes_world: list, intrinsics: CameraIntrinsics, T_world_camera: Pose
) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast depth (H, W) float32 [m] (0 = no hit) and geometry ids (H, W) int (-1 = none) of
    open3d-legacy-free triangle meshes given as (vertices (V,3) world [m], faces (F,3))."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for v, f in meshes_world:
        scene.add_triangles(o3d.core.Tensor(np.asarray(v, np.float32)), o3d.core.Tensor(np.asarray(f, np.uint32)))  # type: ignore[call-overload]  # open3d stubs lack ndarray
    k = intrinsics
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    dirs_c = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, dtype=np.float64)], axis=-1)
    dirs_w = dirs_c @ T_world_camera.rotation.T  # camera z component stays 1, so t_hit is depth
    rays = np.concatenate([np.broadcast_to(T_world_camera.translation, dirs_w.shape), dirs_w], axis=-1)
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))  # type: ignore[call-overload]
    t = hit["t_hit"].numpy()
    ids = hit["geometry_ids"].numpy().astype(np.int64)
    miss = ~np.isfinite(t)
    t[miss] = 0.0
    ids[miss] = -1
    return t.astype(np.float32), ids


def degrade(
    depth: np.ndarray, ids: np.ndarray, table_id: int, rng: np.random.Generator, noise: NoiseModel = NoiseModel()
) -> np.ndarray:
    """PrimeSense-like degradation of a clean depth image (see the module docstring)."""
    from scipy.ndimage import binary_dilation

    d = depth.astype(np.float64)
    valid = d > 0
    sigma = noise.sigma_a + noise.sigma_b * (d - 0.4) ** 2
    d = d + rng.normal(size=d.shape) * sigma
    d = np.round(d / noise.quantum) * noise.quantum
    edge = np.zeros_like(valid)
    for axis in (0, 1):
        jump = np.abs(np.diff(np.where(valid, depth, 0.0), axis=axis)) > noise.edge_jump
        if axis == 0:
            edge[:-1] |= jump
            edge[1:] |= jump
        else:
            edge[:, :-1] |= jump
            edge[:, 1:] |= jump
    drop = edge & (rng.random(d.shape) < noise.edge_drop)
    # where two different geometries meet without a depth jump: objects touching each other/the table
    touch = np.zeros_like(valid)
    for axis in (0, 1):
        a, b = (ids[:-1], ids[1:]) if axis == 0 else (ids[:, :-1], ids[:, 1:])
        meet = (a != b) & (a >= 0) & (b >= 0)
        if axis == 0:
            touch[:-1] |= meet
            touch[1:] |= meet
        else:
            touch[:, :-1] |= meet
            touch[:, 1:] |= meet
    touch = binary_dilation(touch, iterations=noise.contact_band)
    drop |= touch & (rng.random(d.shape) < noise.contact_drop)
    drop |= rng.random(d.shape) < noise.random_drop
    d[drop | ~valid] = 0.0
    return d.astype(np.float32)


def synthetic_frame(
    rng: np.random.Generator,
    out_dir: str | Path,
    *,
    ycb_meshes: dict | None = None,
    n_objects: int | None = None,
    intrinsics: CameraIntrinsics = PRIMESENSE,
    noise: NoiseModel = NoiseModel(),
    min_visible: float = 0.25,
) -> Frame:
    """A seeded synthetic frame of 3-5 objects in contact; their meshes are written to `out_dir`.

    The frame knows the camera pose (world = table, z up) and each object's ground truth.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n = int(n_objects) if n_objects is not None else int(rng.integers(3, 6))
    pool = object_pool(rng, ycb_meshes, n)
    placer = _Placer(rng)
    poses: dict[str, np.ndarray] = {}
    for i, (name, mesh) in enumerate(pool.items()):
        mode = "side" if i == 0 else str(rng.choice(["side", "side", "stack", "lean"]))
        poses[name] = placer.place(name, mesh, mode)
    centre = np.mean([T[:3, 3] for T in poses.values()], axis=0)
    centre[2] = 0.03
    world = [(m.vertices @ poses[n][:3, :3].T + poses[n][:3, 3], m.faces) for n, m in pool.items()]
    table = np.array([[-1.5, -1.5, 0], [1.5, -1.5, 0], [1.5, 1.5, 0], [-1.5, 1.5, 0]]) + [centre[0], centre[1], 0]
    world.append((table, np.array([[0, 1, 2], [0, 2, 3]])))
    # a view from which every object shows at least `min_visible` of its unoccluded silhouette
    # (an object wholly hidden by another cannot be estimated by anyone); else the best of 20 tries
    best = None
    for _ in range(20):
        az, el, dist = rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(35, 65)), rng.uniform(0.6, 0.85)
        eye = centre + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        T_wc = _look_at(eye, centre + np.array([*rng.normal(size=2) * 0.01, 0.0]))
        clean, ids = render_depth(world, intrinsics, T_wc)
        seen = np.bincount(ids[ids >= 0], minlength=len(world))[: len(pool)]
        alone = np.array([np.count_nonzero(render_depth([w], intrinsics, T_wc)[1] >= 0) for w in world[: len(pool)]])
        frac = float(np.min(seen / np.maximum(alone, 1)))
        if best is None or frac > best[0]:
            best = (frac, T_wc, clean, ids)
        if frac >= min_visible:
            break
    assert best is not None  # the loop runs at least once
    _, T_wc, clean, ids = best
    depth = degrade(clean, ids, len(pool), rng, noise)
    paths = {}
    for name, mesh in pool.items():
        p = out_dir / f"{name}.ply"
        mesh.export(p)
        paths[name] = p
    T_cw = T_wc.inverse()
    gt = {name: T_cw @ Pose(T) for name, T in poses.items()}
    return Frame(depth, intrinsics, T_wc, gt, paths, {}, source="synthetic")
