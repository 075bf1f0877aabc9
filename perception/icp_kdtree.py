"""The CPU backend of `perception.icp.SceneICP`: one SciPy KD-tree per model, in the model frame.

The scheme is `icp_reference`'s (each observed point pulls on the nearest camera-facing sample of
any object of its scene within the iteration's distance); only the search is arranged for a CPU:

- each object's samples are put in a KD-tree once, in its model frame, and the observed points
  are carried into that frame (p_model = R^T (p_camera - t)) to be queried: no tree is built per
  scene or iteration, and one query serves every scene of the batch (SciPy's `workers` threads);
- a sample j faces the camera where n_j . p_j + n_j . R^T t < 0 (the camera-frame test n . x < 0
  in the model frame); the nearest sample of all is the nearest camera-facing one whenever it
  faces the camera, else the first facing one of its 8 nearest, else (all 8 face away and the
  farthest is still within reach) the nearest of that pose's facing samples (brute force, or a
  KD-tree of them for many such queries): exactly the nearest camera-facing sample;
- only the (scene, observed point) pairs within reach of an object are queried for it (within
  the distance of its bounding sphere, then of its samples' box in the model frame), and an object that does not move in a
  scene is searched once per call (its samples and the observed points stay put), not once per
  iteration: the multi-start's and the moves' fits move one object against placed ones.

The nearest over all objects is the nearest of the per-object answers. Scenes whose objects all
move (the refinement's and the moves' joint ICP) gain nothing from that and are searched as before:
one KD-tree of the scene's camera-facing samples per scene and iteration. `icp_reference` is the
definition this backend is tested against (tests/test_icp_kdtree.py)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from goalscene.domain.rotations import exp_so3
from goalscene.perception.cpu_launch import cpu_pool, cpu_spans, usable_cores
from goalscene.perception.icp import MIN_KEPT, MIN_ROWS, schedule

NEIGHBOURS = 8  # nearest samples tried where the nearest faces away
BRUTE_FORCE = 20000  # (queries x samples) up to which a pose's facing samples are searched by brute force
PARALLEL_QUERIES = 4096  # queries from which SciPy's query threads pay (all cores: workers=-1)


MIN_SPAN = 20000  # pairs below which a thread's share of the search costs more than it saves


def scene_spans(pb: np.ndarray, threads: int) -> list[tuple[int, int]]:
    """Sorted scene ids `pb` as at most `threads` contiguous (start, stop) runs of whole scenes of
    near-equal size, each of at least MIN_SPAN pairs (one run when there are few)."""
    if len(pb) == 0:
        return []
    # cpu_spans' even slices, each cut moved back to the start of the scene it falls in
    cuts = sorted({0, len(pb), *(int(np.searchsorted(pb, pb[a])) for a, _ in cpu_spans(len(pb), threads, MIN_SPAN))})
    return list(zip(cuts[:-1], cuts[1:]))


class KDTreeICP:
    """Point-to-plane ICP of B scenes of K objects on the CPU (see the module's docstring).

    points, normals: per object, its samples and unit normals (n_k, 3), model frame [m]; radii: per
    object, its bounding radius [m]; observed (N, 3): camera-frame points [m] (already strided);
    workers: SciPy query threads for large queries (-1: all cores)."""

    def __init__(
        self,
        points: Sequence[np.ndarray],
        normals: Sequence[np.ndarray],
        radii: np.ndarray,
        observed: np.ndarray,
        workers: int = -1,
        threads: int | None = None,
    ) -> None:
        from scipy.spatial import cKDTree

        self.points, self.normals = list(points), list(normals)
        self.radii, self.observed, self.workers = np.asarray(radii, dtype=np.float64), observed, int(workers)
        self.threads = usable_cores() if threads is None else max(1, int(threads))
        self.trees = [cKDTree(p) for p in self.points]
        self.facing_offset = [np.einsum("ij,ij->i", n, p) for p, n in zip(self.points, self.normals)]
        self._all = [np.arange(len(p)) for p in self.points]
        self._P, self._N = np.concatenate(self.points), np.concatenate(self.normals)
        self._start = np.cumsum([0] + [len(p) for p in self.points])[:-1]
        self.lo = [p.min(axis=0) for p in self.points]  # the samples' bounding box, model frame [m]
        self.hi = [p.max(axis=0) for p in self.points]

    def __call__(self, T: np.ndarray, n_it: int, max_distance: float, mov: np.ndarray) -> np.ndarray:
        """T (B, K, 4, 4) T_camera_object refined in place and returned; mov (B, K) bool: which
        objects of each scene move. Scenes whose objects all move go to `_per_scene` (one tree of
        their facing samples per scene and iteration: one query per observed point), the others
        to `_per_object` (the objects that stay are searched once)."""
        full = mov.all(axis=1)
        for rows, run in ((np.flatnonzero(full), self._per_scene), (np.flatnonzero(~full), self._per_object)):
            if rows.size:
                T[rows] = run(T[rows], n_it, max_distance, mov[rows])
        return T

    def _per_object(self, T: np.ndarray, n_it: int, max_distance: float, mov: np.ndarray) -> np.ndarray:
        """T refined (see `__call__`): per iteration one query per movable object for all scenes,
        then the normal equations of all (scene, object) pairs by `_step`."""
        pb, pi = self._kept_pairs(T, max_distance, mov)
        if len(pb) == 0:
            return T
        still = self._nearest_all(T, pb, pi, max_distance, ~mov)  # the objects that stay, once
        for dmax in schedule(n_it, max_distance):
            d, owner, j = self._nearest_all(T, pb, pi, float(dmax), mov, start=still)
            ok = (d < dmax) & mov[pb, np.maximum(owner, 0)]
            self._step(T, pb[ok], pi[ok], owner[ok], j[ok], mov)
        return T

    def _per_scene(self, T: np.ndarray, n_it: int, max_distance: float, mov: np.ndarray) -> np.ndarray:
        """T refined (see `__call__`; every object movable): per scene and iteration, a KD-tree of
        the camera-frame samples that face the camera, queried by the scene's kept points."""
        from scipy.spatial import cKDTree

        pb, pi = self._kept_pairs(T, max_distance, mov)
        owner = np.repeat(np.arange(T.shape[1]), [len(p) for p in self.points])
        local = np.arange(len(owner)) - self._start[owner]
        scenes = np.unique(pb)
        kept = np.split(pi, np.searchsorted(pb, scenes[1:]))
        X = np.empty((len(scenes), len(owner), 3))  # camera frame
        facing = np.empty((len(scenes), len(owner)), dtype=bool)
        for dmax in schedule(n_it, max_distance):
            for k, (p, n) in enumerate(zip(self.points, self.normals)):
                RT = np.swapaxes(T[scenes, k, :3, :3], 1, 2)
                sl = slice(self._start[k], self._start[k] + len(p))
                X[:, sl] = p @ RT + T[scenes, k, None, :3, 3]
                facing[:, sl] = np.einsum("bsi,bsi->bs", n @ RT, X[:, sl]) < 0
            lb, lo, ls = [], [], []
            for i, (b, obs_b) in enumerate(zip(scenes.tolist(), kept)):
                vs = np.flatnonzero(facing[i])
                if vs.size == 0:
                    continue
                d, j = cKDTree(X[i, vs]).query(self.observed[obs_b], k=1, distance_upper_bound=dmax)
                ok = np.isfinite(d)
                lb.append(np.full(int(ok.sum()), b))
                lo.append(obs_b[ok])
                ls.append(vs[j[ok]])
            if lb:
                sb, so, ss = np.concatenate(lb), np.concatenate(lo), np.concatenate(ls)
                self._step(T, sb, so, owner[ss], local[ss], mov)
        return T

    def _kept_pairs(self, T: np.ndarray, max_distance: float, mov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(scene, observed point) index pairs worth searching: points within `max_distance` of a
        movable object's bounding sphere (only those can move one), in scenes with at least
        MIN_KEPT of them (the others stay unchanged)."""
        obs = self.observed
        near = np.full((len(T), len(obs)), np.inf)
        for k in range(T.shape[1]):
            rows = np.flatnonzero(mov[:, k])
            if rows.size:
                reach = np.linalg.norm(obs[None] - T[rows, k, None, :3, 3], axis=2) - self.radii[k]
                near[rows] = np.minimum(near[rows], reach)
        keep = near < max_distance
        keep[keep.sum(axis=1) < MIN_KEPT] = False
        pb, pi = np.nonzero(keep)
        return pb, pi

    def _nearest_all(
        self,
        T: np.ndarray,
        pb: np.ndarray,
        pi: np.ndarray,
        dmax: float,
        which: np.ndarray,
        start: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per pair (scene pb, observed point pi; pb sorted): the (distance [m], object, sample)
        of the nearest camera-facing sample closer than `dmax` of the objects `which` (B, K) bool
        marks in that scene, or (inf, -1, -1); nearer than `start`'s answer where given. The pairs
        are split into runs of whole scenes, one per thread (each pair's answer is its own, so
        the result is the same as in one piece)."""
        spans = scene_spans(pb, self.threads)
        if len(spans) <= 1:
            return self._nearest_span(T, pb, pi, dmax, which, start, self.workers)

        def run(a: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            first = None if start is None else (start[0][a:b], start[1][a:b], start[2][a:b])
            return self._nearest_span(T, pb[a:b], pi[a:b], dmax, which, first, 1)

        parts = [job.result() for job in [cpu_pool(self.threads).submit(run, a, b) for a, b in spans]]
        d, k, j = (np.concatenate([p[i] for p in parts]) for i in range(3))
        return d, k, j

    def _nearest_span(
        self,
        T: np.ndarray,
        pb: np.ndarray,
        pi: np.ndarray,
        dmax: float,
        which: np.ndarray,
        start: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        workers: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`_nearest_all` of one run of pairs, SciPy's queries on `workers` threads."""
        if start is None:
            best_d, best_k, best_j = np.full(len(pb), np.inf), np.full(len(pb), -1), np.full(len(pb), -1)
        else:
            best_d, best_k, best_j = (a.copy() for a in start)
        for k in range(T.shape[1]):
            rows = np.flatnonzero(which[pb, k])
            o, t = self.observed[pi[rows]], T[pb[rows], k, :3, 3]
            reach = np.einsum("ij,ij->i", o - t, o - t) < (self.radii[k] + dmax) ** 2  # its bounding sphere
            rows, o, t = rows[reach], o[reach], t[reach]
            R = T[pb[rows], k, :3, :3]
            q = np.einsum("pi,pij->pj", o - t, R)  # R^T (o - t): model frame
            gap = np.maximum(np.maximum(self.lo[k] - q, q - self.hi[k]), 0.0)  # to the samples' box
            inside = np.einsum("ij,ij->i", gap, gap) < dmax * dmax
            rows, q, R, t = rows[inside], q[inside], R[inside], t[inside]
            if rows.size == 0:
                continue
            u = np.einsum("pji,pj->pi", R, t)  # R^T t: the facing test's offset
            d, j = self._nearest_facing(k, q, u, pb[rows], dmax, workers)
            better = d < best_d[rows]
            rows, d, j = rows[better], d[better], j[better]
            best_d[rows], best_k[rows], best_j[rows] = d, k, j
        return best_d, best_k, best_j

    def _query(self, k: int, q: np.ndarray, n: int, dmax: float, workers: int) -> tuple[np.ndarray, np.ndarray]:
        workers = workers if len(q) >= PARALLEL_QUERIES else 1
        return self.trees[k].query(q, k=n, distance_upper_bound=dmax, workers=workers)

    def _facing(self, k: int, j: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Whether samples j of object k face the camera, given R^T t per query (u, broadcast)."""
        jj = np.minimum(j, len(self.points[k]) - 1)
        return self.facing_offset[k][jj] + np.einsum("...i,...i->...", self.normals[k][jj], u) < 0

    def _nearest_facing(
        self, k: int, q: np.ndarray, u: np.ndarray, group: np.ndarray, dmax: float, workers: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per query q (M, 3) in object k's model frame, with its pose's R^T t (M, 3) and an id of
        that pose (`group`, (M,)): the (distance, sample) of the nearest camera-facing sample
        closer than dmax, or (inf, -1). Queries whose nearest sample faces away are answered by
        a KD-tree of their pose's facing samples (one per such pose)."""
        from scipy.spatial import cKDTree

        d, j = self._query(k, q, 1, dmax, workers)
        found = np.isfinite(d)
        j = np.where(found, j, -1)
        bad = np.flatnonzero(found & ~self._facing(k, j, u))
        if bad.size == 0:
            return d, j
        d[bad], j[bad] = np.inf, -1
        n = min(NEIGHBOURS, len(self.points[k]))
        dn, jn = self._query(k, q[bad], n, dmax, workers)
        ok = np.isfinite(dn) & self._facing(k, jn, u[bad, None, :])
        hit, col = ok.any(axis=1), np.argmax(ok, axis=1)
        d[bad[hit]], j[bad[hit]] = dn[hit, col[hit]], jn[hit, col[hit]]
        bad = bad[~hit & np.isfinite(dn[:, -1])]  # all n face away, and a farther one may be in reach
        if bad.size == 0:
            return d, j
        order = bad[np.argsort(group[bad], kind="stable")]
        _, first = np.unique(group[order], return_index=True)
        for rows in np.split(order, first[1:]):
            face = np.flatnonzero(self._facing(k, self._all[k], u[rows[0]]))
            if face.size == 0:
                continue
            if len(rows) * len(face) <= BRUTE_FORCE:
                d2 = ((q[rows, None, :] - self.points[k][face][None]) ** 2).sum(axis=2)
                jf = np.argmin(d2, axis=1)
                df = np.sqrt(d2[np.arange(len(rows)), jf])
                df[df >= dmax] = np.inf
            else:
                df, jf = cKDTree(self.points[k][face]).query(q[rows], k=1, distance_upper_bound=dmax)
            hit = np.isfinite(df)
            d[rows[hit]], j[rows[hit]] = df[hit], face[jf[hit]]
        return d, j

    def _step(
        self, T: np.ndarray, sb: np.ndarray, so: np.ndarray, sk: np.ndarray, sj: np.ndarray, mov: np.ndarray
    ) -> None:
        """One linearised point-to-plane step about each centre for every movable (scene, object)
        with at least MIN_ROWS correspondences (scene sb, observed point so, object sk, sample sj)."""
        if len(sb) == 0:
            return
        K = T.shape[1]
        R, t = T[sb, sk, :3, :3], T[sb, sk, :3, 3]
        s = self._start[sk] + sj  # index into all objects' samples
        src = np.einsum("pij,pj->pi", R, self._P[s]) + t
        nn = np.einsum("pij,pj->pi", R, self._N[s])
        A = np.concatenate([np.cross(src - t, nn), nn], axis=1)  # (M, 6)
        rhs = -np.einsum("ij,ij->i", src - self.observed[so], nn)
        gid = sb * K + sk
        groups, gid = np.unique(gid, return_inverse=True)
        m = np.bincount(gid, minlength=len(groups))
        step = (m >= MIN_ROWS) & mov[groups // K, groups % K]
        if not step.any():
            return
        H = np.empty((len(groups), 6, 6))  # per (scene, object): sum of a a^T, by one bincount per entry
        for r in range(6):
            for c in range(r, 6):
                H[:, r, c] = H[:, c, r] = np.bincount(gid, A[:, r] * A[:, c], len(groups))
        g = np.stack([np.bincount(gid, A[:, r] * rhs, len(groups)) for r in range(6)], axis=1)
        H, g, m = H[step], g[step], m[step]
        H += 1e-6 * m[:, None, None] * np.eye(6)
        x = np.linalg.solve(H, g[..., None])[..., 0]  # (G, 6)
        bq, kq = np.divmod(groups[step], K)
        T[bq, kq, :3, :3] = exp_so3(x[:, :3]) @ T[bq, kq, :3, :3]
        T[bq, kq, :3, 3] += x[:, 3:]
