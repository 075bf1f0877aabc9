"""Fresh poses for one object: the filter's initial proposal (depth-seeded positions, resting or
free orientations), orientations about a given place, poses re-seeded over observed cells, and the
canonical (box face down) poses over a place that the multi-start fits.

All draws come from the one generator the `Proposals` is given, in a fixed order per call."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from goalscene.domain.rotations import exp_so3, random_rotations
from goalscene.domain.types import CameraIntrinsics
from goalscene.perception.filter.foreground import Foreground
from goalscene.perception.filter.params import PARK, FilterParams
from goalscene.perception.filter.shapes import ShapePrior
from goalscene.perception.support import SupportPlane


def align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking unit vector a to unit vector b."""
    v = np.cross(a, b)
    s, c = np.linalg.norm(v), float(a @ b)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        return exp_so3(perp / np.linalg.norm(perp) * np.pi)
    return exp_so3(v / s * np.arctan2(s, c))


def _poses(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(R), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = t
    return T


class Proposals:
    """Pose proposals of the objects of one frame (their `priors`), over its `plane` and
    `foreground`, drawn from `rng`; `max_depth` [m]: the depth beyond which no uniform position is
    drawn (the frame's farthest readings: a position behind every observed surface is hidden, and
    a ray grazing the plane would otherwise reach it hundreds of metres out; None: the plane alone
    bounds them). Poses are (n, 4, 4) T_camera_object [m]."""

    def __init__(
        self,
        params: FilterParams,
        priors: Sequence[ShapePrior],
        plane: SupportPlane,
        intrinsics: CameraIntrinsics,
        foreground: Foreground,
        rng: np.random.Generator,
        max_depth: float | None = None,
    ) -> None:
        self.params, self.priors, self.plane = params, list(priors), plane
        self.intrinsics, self.foreground, self.rng = intrinsics, foreground, rng
        self.max_depth = np.inf if max_depth is None else float(max_depth)
        # per object, the 6 rotations (6, 3, 3) turning each of its box-face axes into the table
        self.face_down = [np.stack([align(a, -plane.normal) for a in q.face_axes]) for q in self.priors]

    def draw(self, k: int, n: int, weights: np.ndarray | None = None) -> np.ndarray:
        """`n` poses of object k from the initial proposal: a `data_fraction` of the positions at
        foreground cells (drawn by `weights` (M,), None: uniform; a fifth at cluster centres),
        pushed back along the viewing ray, the others uniform over the view up to 30 cm above the
        plane; orientations by `orient`."""
        p, prior, rng, fg = self.params, self.priors[k], self.rng, self.foreground
        pos = np.empty((n, 3))
        seed_h = np.zeros(n)  # height above the plane of the observed point a position came from
        data = rng.random(n) < p.data_fraction
        nd = int(data.sum())
        if nd:
            use_centre = rng.random(nd) < 0.2
            q = fg.cells[rng.choice(len(fg.cells), size=nd, p=weights)]
            q[use_centre] = fg.centres[rng.integers(len(fg.centres), size=int(use_centre.sum()))]
            ray = q / np.linalg.norm(q, axis=1, keepdims=True)
            push = rng.uniform(0.2, 0.8, size=nd) * prior.radius
            push[use_centre] = 0.0
            pos[data] = q + ray * push[:, None] + rng.normal(size=(nd, 3)) * 0.005
            seed_h[data] = self.plane.height(q)
        nu = n - nd
        if nu:
            pos[~data] = self._uniform_positions(nu)
        return self.orient(k, pos, seed_height=seed_h)

    def _uniform_positions(self, n: int) -> np.ndarray:
        """`n` positions (n, 3) uniform over the camera's view, up to 30 cm above the plane and no
        deeper than `max_depth`."""
        k_, rng, plane = self.intrinsics, self.rng, self.plane
        u, v = rng.uniform(0, k_.width, n), rng.uniform(0, k_.height, n)
        ray = np.stack([(u - k_.cx) / k_.fx, (v - k_.cy) / k_.fy, np.ones(n)], 1)
        t_plane = -plane.offset / (ray @ plane.normal)
        t_plane = np.minimum(np.where(t_plane > 0, t_plane, 1.0), max(self.max_depth, 0.2))  # ray z = 1: t is depth
        h_ray = -(ray @ plane.normal)  # height lost per unit t
        t_lo = np.maximum(0.2, t_plane - 0.3 / np.maximum(h_ray, 1e-3))
        return ray * rng.uniform(t_lo, t_plane)[:, None]

    def around(self, k: int, n: int, at: np.ndarray, bottom: float | None = None) -> np.ndarray:
        """`n` poses of object k at position `at` (3,) [m], orientations by `orient`."""
        return self.orient(k, np.tile(np.asarray(at, dtype=np.float64), (n, 1)), bottom)

    def orient(
        self, k: int, pos: np.ndarray, bottom: float | None = None, seed_height: np.ndarray | None = None
    ) -> np.ndarray:
        """Poses (n, 4, 4) of object k at positions (n, 3): orientations uniform, or (a
        `resting_fraction`) resting on a box face, then dropped onto the plane, or onto whatever
        lies under it: its top at `seed_height` (n,) [m], the height of the observed point it was
        seeded from, if that is higher than the object in this orientation (half of them). With
        `bottom` [m], all rest on a face, their lowest point at that height above the plane (on top
        of another object)."""
        p, prior, rng = self.params, self.priors[k], self.rng
        n = len(pos)
        pos = pos.copy()
        R = random_rotations(n, rng)
        rest = rng.random(n) < (p.resting_fraction if bottom is None else 1.0)
        nr = int(rest.sum())
        if nr:
            nrm = self.plane.normal
            R[rest] = self.face_down[k][rng.integers(6, size=nr)]  # this model axis points into the table
            R[rest] = exp_so3(nrm[None] * rng.uniform(0, 2 * np.pi, size=(nr, 1))) @ R[rest]
            # drop onto the plane: lowest hull point at height 0
            up = prior.heights(R[rest], nrm)
            low = up.min(axis=1)
            if bottom is not None:
                base = np.full(nr, float(bottom))
            elif seed_height is not None:  # half on the table, half with their top at the seed
                base = np.maximum(0.0, seed_height[rest] - (up.max(axis=1) - low) - 0.003)
                base[rng.random(nr) < 0.5] = 0.0
            else:
                base = np.zeros(nr)
            h = self.plane.height(pos[rest]) - base
            pos[rest] = pos[rest] - (h + low)[:, None] * nrm
        return _poses(R, pos)

    def canonical(self, k: int, cells: np.ndarray, yaws: int | None = None, shift: float = 0.0) -> np.ndarray:
        """Poses (n, 4, 4) of object k over the observed `cells` (m, 3) [m]: each box face down at
        `yaws` turns (default `params.start_yaws`) about the plane normal (a random offset), centred behind the cells' centroid
        (half the radius along the viewing ray) and resting on the plane (6 * yaws poses), plus,
        for each orientation in which the cells rise higher than the object does, one with its top
        at the cells' top (on whatever lies under it: the upper or the lower object of a stack);
        with a `shift` > 0, each of those also `shifted` by it (five times the poses)."""
        prior, nrm = self.priors[k], self.plane.normal
        yaws = self.params.start_yaws if yaws is None else int(yaws)
        c = cells.mean(axis=0)
        centre = c + c / np.linalg.norm(c) * 0.5 * prior.radius
        top = float(self.plane.height(cells).max())
        yaw = self.rng.uniform(0, 2 * np.pi) + np.arange(yaws) * 2 * np.pi / yaws
        R = np.einsum("yij,fjk->yfik", exp_so3(nrm[None] * yaw[:, None]), self.face_down[k]).reshape(-1, 3, 3)
        up = prior.heights(R, nrm)  # hull heights above the centre
        low, extent = up.min(axis=1), up.max(axis=1) - up.min(axis=1)
        stacked = top > extent + 0.015
        R, low = np.concatenate([R, R[stacked]]), np.concatenate([low, low[stacked]])
        base = np.concatenate([np.zeros(len(stacked)), top - extent[stacked]])
        T = _poses(R, centre - (self.plane.height(centre[None])[0] - base + low)[:, None] * nrm)
        return np.concatenate([T, self.shifted(k, T, shift)]) if shift > 0 else T

    def shifted(self, k: int, T: np.ndarray, shift: float) -> np.ndarray:
        """Poses (4 n, 4, 4): each pose of object k in T (n, 4, 4) moved both ways along each of
        its two most level axes, within the plane, by `shift` of the object's half
        extent along that axis: where the cells show only one end of the object, the rest of it
        hidden behind a neighbour, its centre lies that far to one side."""
        R, nrm, hull = T[:, :3, :3], self.plane.normal, self.priors[k].hull
        level = np.argsort(np.abs(np.einsum("nji,j->ni", R, nrm)), axis=1)[:, :2]  # (n, 2) model axes
        half = 0.5 * np.ptp(hull, axis=0)[level]  # (n, 2) [m]
        axis = np.take_along_axis(R, level[:, None, :], axis=2).transpose(0, 2, 1)  # (n, 2, 3) camera frame
        axis -= (axis @ nrm)[..., None] * nrm
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        step = (shift * half)[..., None] * axis  # (n, 2, 3)
        step = np.concatenate([step, -step], axis=1)  # (n, 4, 3)
        out = np.repeat(T[:, None], 4, axis=1)
        out[..., :3, 3] += step
        return out.reshape(-1, 4, 4)

    def reseed(self, k: int, cells: np.ndarray, T: np.ndarray, park: Sequence[int] = ()) -> np.ndarray:
        """Scenes (M, K, 4, 4): object k of scene T (K, 4, 4) re-seeded over the observed `cells`
        (n, 3) [m] (`particles` proposals, `oversample` times more while the `park` objects are
        parked out of view), a fifth at their centroid, the others pushed back along the ray;
        orientations by `orient` (resting ones on the plane or under the seed's height)."""
        p, rng, prior = self.params, self.rng, self.priors[k]
        M = p.particles * (p.oversample if park else 1)
        q = cells[rng.integers(len(cells), size=M)]
        q[: M // 5] = cells.mean(axis=0)
        ray = q / np.linalg.norm(q, axis=1, keepdims=True)
        pos = q + ray * (rng.uniform(0.2, 0.8, size=M) * prior.radius)[:, None] + rng.normal(size=(M, 3)) * 0.005
        cand = np.repeat(T[None], M, axis=0)
        cand[:, k] = self.orient(k, pos, seed_height=self.plane.height(q))
        cand[:, list(park), 0, 3] += PARK
        return cand
