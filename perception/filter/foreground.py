"""The observed points above the support plane (the foreground) and what the filter reads from
them: connected clusters, places where an object could sit, the points a scene leaves unexplained
and the proposal weights that prefer them."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from goalscene.domain.errors import ObservationError
from goalscene.perception.filter.shapes import ShapePrior
from goalscene.perception.frames import Frame
from goalscene.perception.static_scene import INLIER, StaticScene
from goalscene.perception.support import SupportPlane, depth_points

VOXEL = 0.005  # [m] the foreground cells' size
STATIC_MARGIN = 0.008  # [m] a point this near a known static part is the part's, not an object's


@dataclass(frozen=True, eq=False)
class Foreground:
    """The frame's points above the table, camera frame [m]: `points` (N, 3) (every other pixel),
    and the `cells` (M, 3) (5 mm voxel centres) of the clusters that could hold an object, with
    each cell's cluster `labels` (M,) and the clusters' `centres` (C, 3)."""

    points: np.ndarray
    cells: np.ndarray
    labels: np.ndarray
    centres: np.ndarray


def find_foreground(
    frame: Frame,
    plane: SupportPlane,
    max_radius: float,
    foreground_height: float,
    cluster_radius: float,
    min_object_height: float,
    *,
    static: StaticScene | None = None,
    device: str = "cpu",
) -> Foreground:
    """The points of `frame` higher than `foreground_height` [m] above `plane` (and lower than
    4 `max_radius` + 10 cm), over the region the plane's inliers cover, and farther than
    STATIC_MARGIN from the `static` parts (their distance by a Warp kernel on `device`: a bin's
    walls and floor are not an object's); their cells clustered
    (connected within `cluster_radius` [m]), the clusters of fewer than 10 cells or lower than
    `min_object_height` [m] dropped (a warped or raised patch of table). ObservationError if no
    point lies on the plane, or fewer than 10 are above it (beside the static parts)."""
    pts = depth_points(frame.depth, frame.intrinsics, stride=2)
    h = plane.height(pts)
    # on the table: above the plane, and over the region its inliers cover (support frame x, y)
    T_sc = plane.T_camera_support.inverse()
    xy = T_sc.apply(pts)[:, :2]
    inl = np.abs(h) < INLIER
    if not np.any(inl):
        raise ObservationError("no point of the depth image lies on the support plane: nothing rests on it in view")
    lo, hi = np.percentile(xy[inl], 1, axis=0) - 0.02, np.percentile(xy[inl], 99, axis=0) + 0.02
    over = np.all((xy >= lo) & (xy <= hi), axis=1)
    fg = pts[(h > foreground_height) & (h < 4 * max_radius + 0.1) & over]
    beside = ""
    if static is not None and static.has_parts:
        from goalscene.perception.renderer import static_distance

        fg = fg[static_distance(static, fg, 2 * STATIC_MARGIN, device) > STATIC_MARGIN]
        beside = " but the known static parts'"
    if len(fg) < 10:
        raise ObservationError(f"no points above the support plane{beside}: nothing to estimate the objects from")
    vox = np.unique(np.floor(fg / VOXEL).astype(np.int64), axis=0, return_inverse=True)
    cells = (vox[0] + 0.5) * VOXEL
    labels = components(cells, cluster_radius)
    counts = np.bincount(labels)
    top = np.zeros(len(counts))
    np.maximum.at(top, labels, plane.height(cells))
    keep = (counts[labels] >= 10) & (top[labels] >= min_object_height)
    if not np.any(keep):
        keep = np.ones(len(cells), bool)
    centres = np.array([cells[labels == c].mean(axis=0) for c in np.unique(labels[keep])])
    return Foreground(fg, cells[keep], labels[keep], centres)


def components(points: np.ndarray, radius: float) -> np.ndarray:
    """Labels (N,) of the connected components of points (N, 3) linked within `radius` [m]."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    n = len(points)
    g = (
        coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        if len(pairs)
        else coo_matrix((n, n))
    )
    return connected_components(g, directed=False)[1]


def farthest_points(points: np.ndarray, spacing: float, max_count: int) -> list[int]:
    """Indices of up to `max_count` of `points` (N, 3), each more than `spacing` [m] from all the
    others chosen: farthest-point sampling from the point nearest the centroid."""
    chosen = [int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < max_count and dist.max() > spacing:
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return chosen


def nearest_surface(
    cells: np.ndarray, priors: Sequence[ShapePrior], T: np.ndarray, objects: Iterable[int], bound: float = np.inf
) -> tuple[np.ndarray, np.ndarray]:
    """Per cell of `cells` (M, 3) [m]: the distance [m] to the nearest surface sample of `objects`
    (their `priors`) in scene T (K, 4, 4), and that object's index; inf and -1 where none lies
    within `bound` [m]. The cells go into each object's model frame, against the prior's KD-tree."""
    d = np.full(len(cells), np.inf)
    owner = np.full(len(cells), -1)
    for k in objects:
        local = (cells - T[k, :3, 3]) @ T[k, :3, :3]
        dk, _ = priors[k].tree.query(local, k=1, distance_upper_bound=bound)
        closer = dk < d
        d[closer], owner[closer] = dk[closer], k
    return d, owner


def explain_away(
    fg: Foreground, priors: Sequence[ShapePrior], T: np.ndarray, placed: Sequence[int]
) -> np.ndarray | None:
    """Proposal weights (M,) of the foreground cells (summing to 1) that prefer the cells the
    `placed` objects of scene T (K, 4, 4) leave unexplained (farther than 1 cm from their
    surfaces; 20 times the weight of an explained one); None (uniform) with nothing placed."""
    if not placed:
        return None
    d, _ = nearest_surface(fg.cells, priors, T, placed, 0.01)
    w = np.where(np.isfinite(d), 0.05, 1.0)
    return w / w.sum()


def start_points(fg: Foreground, radius: float, weights: np.ndarray | None, max_starts: int = 8) -> list:
    """Distinct places (each a set of cells (n, 3) [m], camera frame) where an object could sit:
    up to `max_starts` farthest-point samples, at least `radius` [m] apart, of the foreground
    cells of the highest proposal `weights` (at least half the largest; None: all), each with the
    cells within `radius` of it (at least 5). The filter's multi-start passes a fraction of the
    object's bounding radius (`FilterParams.start_radius`)."""
    cells = fg.cells
    if weights is not None:
        cells = cells[weights >= 0.5 * weights.max()]
    if len(cells) == 0:
        return []
    out = [cells[np.linalg.norm(cells - cells[c], axis=1) < radius] for c in farthest_points(cells, radius, max_starts)]
    return [c for c in out if len(c) >= 5]


def unexplained_clusters(
    fg: Foreground,
    priors: Sequence[ShapePrior],
    T: np.ndarray,
    cluster_radius: float,
    min_cells: int = 20,
    max_clusters: int = 3,
) -> list:
    """The largest (up to `max_clusters`) connected clusters (within `cluster_radius` [m]) of at
    least `min_cells` foreground cells (each (n, 3) [m], camera frame) farther than 1.5 cm from
    every object's surface in scene T (K, 4, 4): the regions the estimate leaves unexplained."""
    d, _ = nearest_surface(fg.cells, priors, T, range(len(priors)), 0.015)
    cells = fg.cells[~np.isfinite(d)]
    if len(cells) < min_cells:
        return []
    labels = components(cells, cluster_radius)
    counts = np.bincount(labels)
    order = [c for c in np.argsort(-counts) if counts[c] >= min_cells]
    return [cells[labels == c] for c in order[:max_clusters]]
