"""Re-perception from the belief carried over: track the expected poses, estimate afresh when the
observation disagrees.

After an action the loop knows where every object should be (the belief with the action's effect,
the dynamics term p(x_t | x_t-1, u_t-1) the seed keeps). `BeliefTracker.estimate` refines the
poses of the objects the action moved (the others stay: ICP would let an occluded one drift) by
multi-object ICP (`perception.icp.SceneICP`) on the new frame's points that the known
static parts (table, shelf, container walls) do not explain, and accepts the result when the
tracked objects explain the observed points and each object explains some (`MIN_SEEN`); when more
than `max_unexplained` of them stay unexplained — an object tipped, a stack fell, something moved
behind the robot's back — or an object is not seen where it should be, it runs the full estimator
instead. Objects of the same shape are told apart by their expected poses after a
full estimate (the estimator cannot: they look alike).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from goalscene.domain.types import Geometry, ObjectEstimate, Pose, Scene, SceneEstimate, SceneObject, ShapeKind
from goalscene.execution.containers import container_parts
from goalscene.perception.frames import Frame
from goalscene.perception.plugin import PoseEstimator

STATIC_MARGIN = 0.008  # [m] points this close to a static part are the static part's
STATIC_SPACING = 0.003  # [m] how densely a mesh static part's surface is sampled for that distance
EXPLAINED = 0.012  # [m] a point this close to a tracked object's surface is explained by it
MIN_SEEN = 15  # observed points a tracked object must explain to count as seen
SAMPLES = 1500  # surface samples per object model
MAX_POINTS = 4000  # observed points ICP uses (strided)


@dataclass(frozen=True)
class Perceived:
    """An estimate and how it was made: 'tracked' (from the prior) or 'global' (afresh)."""

    estimate: SceneEstimate
    mode: str
    unexplained: float  # share of the foreground points no tracked object explains (tracked mode)


def _box_distance(points: np.ndarray, T: Pose, size) -> np.ndarray:
    local = T.inverse().apply(points)
    q = np.abs(local) - np.asarray(size) / 2
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def _cylinder_distance(points: np.ndarray, T: Pose, radius: float, height: float) -> np.ndarray:
    local = T.inverse().apply(points)
    q = np.stack([np.linalg.norm(local[:, :2], axis=1) - radius, np.abs(local[:, 2]) - height / 2], axis=1)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def static_distance(points: np.ndarray, part: SceneObject) -> np.ndarray:
    """The distance [m] of each of `points` (N, 3), world frame, from the static `part`: exact for
    a box, cylinder or sphere (negative inside), from its surface sampled every few millimetres
    for a mesh."""
    kind, size, T = part.geometry.kind, part.geometry.size, part.T_world_object
    if kind is ShapeKind.BOX:
        return _box_distance(points, T, size)
    if kind is ShapeKind.CYLINDER:
        return _cylinder_distance(points, T, size[0], size[1])
    if kind is ShapeKind.SPHERE:
        return np.linalg.norm(T.inverse().apply(points), axis=1) - size[0]
    from scipy.spatial import cKDTree

    d, _ = cKDTree(T.apply(_surface_grid(part.geometry))).query(points, k=1)
    return d


@functools.lru_cache(maxsize=32)
def _surface_grid(geometry: Geometry) -> np.ndarray:
    """About one sample per 3 mm x 3 mm of `geometry`'s surface (model frame; at most 400k)."""
    import trimesh

    from goalscene.domain.shapes import geometry_mesh

    mesh = geometry_mesh(geometry)
    n = int(min(400_000, max(1000, mesh.area / STATIC_SPACING**2)))
    pts, _ = trimesh.sample.sample_surface_even(mesh, n, seed=0)
    return np.asarray(pts)


def foreground_points(frame: Frame, static: Scene) -> np.ndarray:
    """The frame's points (world frame, (N, 3) [m]) farther than STATIC_MARGIN from every known
    static part (containers as their floor and walls)."""
    from goalscene.perception.observation import depth_to_points

    assert frame.T_world_camera is not None
    pts = depth_to_points(frame.depth, frame.intrinsics).reshape(-1, 3)
    pts = frame.T_world_camera.apply(pts[pts[:, 2] > 0])
    keep = np.ones(len(pts), dtype=bool)
    for obj in static.objects:
        for part in container_parts(obj):
            keep[keep] = static_distance(pts[keep], part) > STATIC_MARGIN
    return pts[keep]


def _samples(geometry: Geometry, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    from goalscene.domain.shapes import geometry_mesh

    mesh = geometry_mesh(geometry)
    pts, faces = trimesh.sample.sample_surface(mesh, SAMPLES, seed=seed)
    return np.asarray(pts), np.asarray(mesh.face_normals[faces])


def same_shape_assignment(
    poses: Mapping[str, Pose], geometries: Mapping[str, Geometry], expected: Mapping[str, Pose]
) -> dict[str, Pose]:
    """`poses` with the objects of each group of equal shape permuted to lie nearest `expected`
    (the sum of position distances least; groups of up to 6 by brute force)."""
    out = dict(poses)
    groups: dict[Geometry, list[str]] = {}
    for n in poses:
        groups.setdefault(geometries[n], []).append(n)
    for names in groups.values():
        if len(names) < 2 or len(names) > 6 or not all(n in expected for n in names):
            continue
        best = min(
            itertools.permutations(names),
            key=lambda perm: sum(
                float(np.linalg.norm(poses[p].translation - expected[n].translation)) for n, p in zip(names, perm)
            ),
        )
        for n, p in zip(names, best):
            out[n] = poses[p]
    return out


class BeliefTracker:
    """Perception for the loop: `estimator` for a first (or disagreeing) view, ICP tracking otherwise.

    `static`: the known static parts (world frame); `geometries`: object -> shape;
    `max_unexplained`: the share of foreground points left unexplained above which the tracked
    poses are rejected."""

    def __init__(
        self,
        estimator: PoseEstimator,
        static: Scene,
        geometries: Mapping[str, Geometry],
        max_unexplained: float = 0.08,
        icp_iterations: int = 30,
    ) -> None:
        self.estimator = estimator
        self.static = static
        self.geometries = dict(geometries)
        self.max_unexplained = max_unexplained
        self.icp_iterations = icp_iterations
        self._samples = {n: _samples(g) for n, g in self.geometries.items()}

    def estimate(
        self,
        frame: Frame,
        names: Sequence[str],
        rng: np.random.Generator,
        prior: Mapping[str, Pose] | None = None,
        identities: Mapping[str, Pose] | None = None,
        moved: Sequence[str] | None = None,
    ) -> Perceived:
        """Every object of `names` in `frame`: tracked from `prior` (name -> expected T_world_object)
        when it explains the view, else estimated afresh, same-shape objects named by their
        nearness to `identities` (default `prior`; name -> T_world_object). `moved`: the objects the
        last action moved, the only ones ICP refines (default all); the others are where they were,
        or the view disagrees and the full estimator runs."""
        names = tuple(names)
        identities = identities if identities is not None else prior
        if prior is not None and all(n in prior for n in names):
            tracked, unexplained, seen = self.track(frame, names, prior, moved)
            if unexplained <= self.max_unexplained and all(c >= MIN_SEEN for c in seen.values()):
                return Perceived(tracked, "tracked", unexplained)
        est = self.estimator.estimate(frame, names, rng, static=self.static)
        if identities is not None:
            poses = same_shape_assignment({o.name: o.T_world_object for o in est.objects}, self.geometries, identities)
            T_cw = est.T_world_camera.inverse()
            est = SceneEstimate(
                tuple(
                    ObjectEstimate(o.name, T_cw @ poses[o.name], poses[o.name], o.spread_translation, o.spread_rotation)
                    for o in est.objects
                ),
                est.T_world_camera,
                est.score,
                est.trace,
                est.estimator,
            )
        return Perceived(est, "global", float("nan"))

    def track(
        self, frame: Frame, names: tuple[str, ...], prior: Mapping[str, Pose], moved: Sequence[str] | None = None
    ) -> tuple[SceneEstimate, float, dict[str, int]]:
        """ICP of the `prior` poses on the frame's foreground; the estimate, the share of foreground
        points no tracked object explains, and how many points each object explains."""
        from scipy.spatial import cKDTree

        from goalscene.perception.icp import SceneICP

        assert frame.T_world_camera is not None
        T_wc = frame.T_world_camera
        T_cw = T_wc.inverse()
        fg_world = foreground_points(frame, self.static)
        points = [self._samples[n][0] for n in names]
        normals = [self._samples[n][1] for n in names]
        radii = [float(np.max(np.linalg.norm(p, axis=1))) for p in points]
        T0 = np.stack([(T_cw @ prior[n]).matrix for n in names])
        movable = [k for k, n in enumerate(names) if moved is None or n in moved]
        if len(fg_world) >= 10 and movable:
            icp = SceneICP(points, normals, radii, T_cw.apply(fg_world), max_points=MAX_POINTS)
            T = icp(T0, iterations=self.icp_iterations, max_distance=0.02, movable=movable)
        else:
            T = T0
        objs = tuple(ObjectEstimate(n, Pose(T[k]), T_wc @ Pose(T[k]), 0.0, 0.0) for k, n in enumerate(names))
        est = SceneEstimate(objs, T_wc, 0.0, (), "tracked")
        if len(fg_world) == 0:
            return est, 0.0, {n: 0 for n in names}
        surface = np.concatenate([o.T_world_object.apply(self._samples[o.name][0]) for o in objs])
        owner = np.concatenate([np.full(len(self._samples[n][0]), k) for k, n in enumerate(names)])
        d, i = cKDTree(surface).query(fg_world, k=1, distance_upper_bound=EXPLAINED)
        hit = np.isfinite(d)
        counts = np.bincount(owner[i[hit]], minlength=len(names))
        return est, float(np.mean(~hit)), {n: int(counts[k]) for k, n in enumerate(names)}
