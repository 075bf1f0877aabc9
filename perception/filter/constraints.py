"""The filter's physical constraints: a hypothesis whose object sinks into the table, into a known
static part (table, shelf, bin: `shapes.StaticSolids`) or into another object beyond a tolerance,
or whose object is out of view (or, with `min_visible` > 0, hidden behind the observed surface), is
infeasible.
`ConstraintKernel` (Warp, one launch per batch) is the one the filter uses; `violation_reference`
(NumPy) is the definition it is tested against; `constrain` turns violations into scores.

Both are conservative, so that a true pose is not rejected: the depth of one object in another
is a lower bound on the translation that separates them, r_b(x) - sdf_a(x) at b's solid probes x
(surface samples at depth r_b = 0 and interior grid nodes at their exact depth r_b inside b:
`ShapePrior.solid`), with sdf_a read from exact signed distances at grid nodes as an upper bound
(`ShapePrior.signed_distance`: never deeper than the meshes' own); the same with the static parts'
exact primitive distances (`StaticSolids.signed_distance`); and the tolerance on sinking into the
table grows with the plane fit's residual (`table_tolerance`: how far below the fitted plane the
observed table itself reaches). The interior probes are what catch a deep overlap: two look-alike
boxes 5 mm apart have every surface point of one within 5 mm of the other's surface. Between
objects they are opt-in (`interior`, `FilterParams.interior_probes`): with them the synthetic
scenes lost accuracy (bench/NOTES.md), so by default that test reads the surface probes alone, as
before them; the static parts always read them all.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from goalscene.domain.types import CameraIntrinsics
from goalscene.perception.filter.params import parked
from goalscene.perception.filter.shapes import ShapePrior, StaticSolids
from goalscene.perception.frames import Frame
from goalscene.perception.support import SupportPlane, depth_points

SEEN_PAST = 0.05  # [m] a reading this far behind an object's surface saw past it (the kernel's too)


class ConstraintKernel:
    """`violation_reference` as one Warp launch (`kernels.constraints.scene_violation`) on `device`,
    tolerating `penetration` [m] into another object or a `static` primitive (None: none) and
    `table` [m] into the plane: the shape priors, static parts, plane and depth uploaded once; per
    call only the poses go over, into buffers made for `capacity` scenes that grow to the largest
    batch seen (no per-iteration allocation beyond that). `interior`: the pairwise test reads the
    interior probes too (`violation_reference`); off, the surface probes alone (the static parts
    always read all the solid probes)."""

    def __init__(
        self,
        priors: Sequence[ShapePrior],
        plane: SupportPlane,
        frame: Frame,
        min_visible: float,
        device: str = "cpu",
        capacity: int = 0,
        *,
        min_observed: float = 0.0,
        penetration: float = 0.01,
        table: float = 0.01,
        static: StaticSolids | None = None,
        interior: bool = False,
    ) -> None:
        import warp as wp

        from goalscene.perception.kernels import constraints as constraint_kernels

        self.wp, self.device = wp, wp.get_device(device)
        self.static = static
        self._kernel = constraint_kernels.scene_violation
        dev, K = self.device, len(priors)

        def starts(parts):
            return wp.array(np.cumsum([0] + [len(x) for x in parts]).astype(np.int32), dtype=wp.int32, device=dev)

        def vec3(parts):
            return wp.array(np.concatenate(parts).astype(np.float32), dtype=wp.vec3, device=dev)

        self.consts = [
            wp.array(np.array([q.radius for q in priors], np.float32), dtype=float, device=dev),
            vec3([q.hull for q in priors]),
            starts([q.hull for q in priors]),
            vec3([q.probe for q in priors]),
            vec3([q.probe_normals for q in priors]),
            starts([q.probe for q in priors]),
            vec3([q.solid for q in priors]),
            wp.array(np.concatenate([q.solid_depth for q in priors]).astype(np.float32), dtype=float, device=dev),
            starts([q.solid for q in priors]),
            pair_ends(priors, interior, dev),
            wp.array(np.concatenate([q.sdf.ravel() for q in priors]).astype(np.float32), dtype=float, device=dev),
            starts([q.sdf.ravel() for q in priors]),
            wp.array(np.array([q.sdf.shape for q in priors], np.int32), dtype=wp.vec3i, device=dev),
            vec3([q.sdf_origin[None] for q in priors]),
            wp.array(np.array([q.sdf_pitch for q in priors], np.float32), dtype=float, device=dev),
            wp.array(np.asarray(frame.depth, np.float32), dtype=float, device=dev),
            wp.array(far_depth(frame.depth), dtype=float, device=dev),
            *static_arrays(static, dev),
        ]
        k = frame.intrinsics
        self.scalars = [
            float(k.fx),
            float(k.fy),
            float(k.cx),
            float(k.cy),
            wp.vec3(*plane.normal.astype(np.float32)),
            float(plane.offset),
            float(min_visible),
            float(min_observed),
            float(table),
            float(penetration),
        ]
        self.K = K
        self._cap = 0
        self.staged = dev.is_cuda  # poses through pinned host buffers and copies (the CPU reads them in place)
        if capacity > 0:  # the buffers up front (pinned allocations are slow), not as batches grow
            self._grow(int(capacity))

    def _grow(self, P: int) -> None:
        wp, dev, K = self.wp, self.device, self.K
        self._cap = P
        pinned = dev.is_cuda
        self._active_host = wp.zeros((P, K), dtype=wp.int32, device="cpu", pinned=pinned)
        self._R_host = wp.zeros((P, K), dtype=wp.mat33, device="cpu", pinned=pinned)
        self._t_host = wp.zeros((P, K), dtype=wp.vec3, device="cpu", pinned=pinned)
        self._out_host = wp.zeros((P, K), dtype=float, device="cpu", pinned=pinned)
        if self.staged:  # device twins; on the CPU the kernel reads and writes the host buffers
            self._R = wp.zeros((P, K), dtype=wp.mat33, device=dev)
            self._t = wp.zeros((P, K), dtype=wp.vec3, device=dev)
            self._out = wp.zeros((P, K), dtype=float, device=dev)
            self._active = wp.zeros((P, K), dtype=wp.int32, device=dev)
        else:
            self._R, self._t, self._out, self._active = self._R_host, self._t_host, self._out_host, self._active_host

    def __call__(self, T: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Worst violation [m] per scene (P,) of poses T (P, K, 4, 4), beyond the tolerances, of
        the objects `active` (P, K) bool in each scene."""
        wp = self.wp
        P = len(T)
        if self._cap < P:
            self._grow(max(P, 2 * self._cap))
        self._R_host.numpy()[:P] = T[:, :, :3, :3]
        self._t_host.numpy()[:P] = T[:, :, :3, 3]
        self._active_host.numpy()[:P] = active
        R, t, act, out = self._R[:P], self._t[:P], self._active[:P], self._out[:P]
        if self.staged:
            wp.copy(self._R, self._R_host, count=P * self.K)
            wp.copy(self._t, self._t_host, count=P * self.K)
            wp.copy(self._active, self._active_host, count=P * self.K)
        wp.launch(
            self._kernel,
            dim=(P, self.K),
            inputs=[R, t, act, *self.consts, *self.scalars],
            outputs=[out],
            device=self.device,
        )
        if self.staged:
            wp.copy(self._out_host, self._out, count=P * self.K)
            wp.synchronize_device(self.device)
        return self._out_host.numpy()[:P].max(axis=1).astype(np.float64)


def pair_ends(priors: Sequence[ShapePrior], interior: bool, dev):
    """Per object, the end (in the concatenated solid probes) of those the pairwise test reads:
    all of its solid probes with `interior`, else its surface probes alone (they come first)."""
    import warp as wp

    n = [len(q.solid) if interior else len(q.probe) for q in priors]
    start = np.cumsum([0] + [len(q.solid) for q in priors])[:-1]
    return wp.array((start + np.array(n)).astype(np.int32), dtype=wp.int32, device=dev)


def static_arrays(static: StaticSolids | None, dev) -> list:
    """The kernel's static inputs: the primitive count, then their camera -> primitive rotations
    and translations, kinds and sizes (one unused entry where there are none)."""
    import warp as wp

    n = 0 if static is None else len(static)
    R, t = np.zeros((max(n, 1), 3, 3)), np.zeros((max(n, 1), 3))
    kind, size = np.zeros(max(n, 1), np.int32), np.zeros((max(n, 1), 3))
    if static is not None and n:
        R, t, kind, size = static.R, static.t, static.kind, static.size
    return [
        n,
        wp.array(np.asarray(R, np.float32), dtype=wp.mat33, device=dev),
        wp.array(np.asarray(t, np.float32), dtype=wp.vec3, device=dev),
        wp.array(np.asarray(kind, np.int32), dtype=wp.int32, device=dev),
        wp.array(np.asarray(size, np.float32), dtype=wp.vec3, device=dev),
    ]


def violation_reference(
    priors: Sequence[ShapePrior],
    plane: SupportPlane,
    frame: Frame,
    T: np.ndarray,
    min_visible: float,
    penetration: float,
    table: float | None = None,
    static: StaticSolids | None = None,
    interior: bool = False,
    min_observed: float = 0.0,
) -> np.ndarray:
    """Worst penetration per scene (P,) of scenes T (P, K, 4, 4) beyond its tolerance: into the
    table beyond `table` [m] (default `penetration`), into a `static` primitive or between objects
    beyond `penetration` [m] (the greatest own depth minus the other's signed distance over one's
    solid probes: a lower bound on the separating translation, with the other's
    `ShapePrior.signed_distance` never below the exact one), or 1 for an object out of view or
    hidden (less than `min_visible` of it visible) or put where the sensor saw nothing or saw past
    it (less than `min_observed` of it borne out: `observed_fraction`); objects parked out of view
    (`parked`) are
    exempt. Between objects, the interior probes count only with `interior` (else the surface
    probes alone: the depth of one's surface in the other, as before the interior probes;
    `FilterParams.interior_probes`). NumPy, slow: the definition `ConstraintKernel` is tested
    against."""
    table = penetration if table is None else table
    P, K = T.shape[:2]
    worst = np.zeros(P)
    nrm = plane.normal
    kin = frame.intrinsics
    far = far_depth(frame.depth)
    active = ~parked(T)
    for k, prior in enumerate(priors):
        # the expected objects are in view: the centre projects into the image
        c = T[:, k, :3, 3]
        z = np.maximum(c[:, 2], 1e-6)
        u, v = kin.fx * c[:, 0] / z + kin.cx, kin.fy * c[:, 1] / z + kin.cy
        out = (c[:, 2] <= 0) | (u < 0) | (u > kin.width) | (v < 0) | (v > kin.height)
        bad = out | (visible_fraction(prior, kin, frame.depth, T[:, k], far) < min_visible)
        bad |= observed_fraction(prior, kin, frame.depth, T[:, k]) < min_observed
        hull = np.einsum("pij,hj->phi", T[:, k, :3, :3], prior.hull) + T[:, k, None, :3, 3]
        sink = np.maximum(-(hull @ nrm + plane.offset).min(axis=1) - table, 0.0)
        if static is not None and len(static):
            x = np.einsum("pij,sj->psi", T[:, k, :3, :3], prior.solid) + T[:, k, None, :3, 3]
            fixed = (prior.solid_depth[None, :, None] - static.signed_distance(x)).max(axis=(1, 2))
            sink = np.maximum(sink, fixed - penetration)
        m = active[:, k]
        worst[m] = np.maximum(worst[m], np.maximum(bad[m] * 1.0, sink[m]))
    for a in range(K):
        for b in range(K):
            if a == b:
                continue
            ra, rb = priors[a].radius, priors[b].radius
            near = np.linalg.norm(T[:, a, :3, 3] - T[:, b, :3, 3], axis=1) < ra + rb
            near &= active[:, a] & active[:, b]
            if not np.any(near):
                continue
            Ta, Tb = T[near, a], T[near, b]
            n = len(priors[b].solid) if interior else len(priors[b].probe)
            pts = np.einsum("pij,mj->pmi", Tb[:, :3, :3], priors[b].solid[:n]) + Tb[:, None, :3, 3]
            local = np.einsum("pji,pmj->pmi", Ta[:, :3, :3], pts - Ta[:, None, :3, 3])
            own = priors[b].solid_depth[:n]
            depth = (own - priors[a].signed_distance(local, own)).max(axis=1) - penetration
            worst[near] = np.maximum(worst[near], depth)
    return worst


def table_tolerance(
    frame: Frame, plane: SupportPlane, least: float, band: float = 0.03, quantile: float = 0.95, stride: int = 2
) -> float:
    """The tolerated sinking [m] into the fitted `plane`: how far below it the observed table
    itself reaches (the `quantile` of the depths below the plane of the depth points less than
    `band` [m] below it, every `stride`-th pixel), at least `least` [m] and at most `band`. A
    resting object's lowest point lies on the observed surface, which a noisy, tilted or bowed
    plane fit leaves that far below the plane; the floor behind the table lies deeper than `band`."""
    h = plane.height(depth_points(frame.depth, frame.intrinsics, stride))
    below = -h[(h < 0) & (h > -band)]
    if len(below) < 50:
        return float(least)
    return float(np.clip(np.quantile(below, quantile), least, band))


def visible_fraction(
    prior: ShapePrior, kin: CameraIntrinsics, depth: np.ndarray, T: np.ndarray, far: np.ndarray | None = None
) -> np.ndarray:
    """Per pose (P,) of one object (T (P, 4, 4) T_camera_object), the fraction of its camera-facing
    probe points on a reading of `depth` (H, W) [m] that the observed surface does not hide: `far`
    (default `depth` itself; the filter's: `far_depth`) no more than 1.5 cm in front of them; 0
    where no probe point lands on a valid reading."""
    r = _probe_readings(prior, kin, depth, T)
    surface = r.reading if far is None else far[r.v, r.u]
    seen = r.on_reading & (surface > r.points[..., 2] - 0.015)
    return seen.sum(axis=1) / np.maximum(r.on_reading.sum(axis=1), 1)


def far_depth(depth: np.ndarray) -> np.ndarray:
    """The farthest reading (H, W) float32 [m] of each pixel's 3 x 3 neighbourhood of `depth`
    (0: none). The visibility test reads it, so that a true object's visible sliver beside an
    occluder's edge, where a probe rounds to the occluder's pixel or the sensor's edge shadow ate
    the pixel, still counts as seen (v2's 15-20 % visible objects had 6.6-7.5 % of their probes
    unhidden by the raw depth, below `min_visible`; 16-18 % by this)."""
    from scipy.ndimage import maximum_filter

    return maximum_filter(np.asarray(depth, np.float32), size=3, mode="nearest")


def observed_fraction(prior: ShapePrior, kin: CameraIntrinsics, depth: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Per pose (P,) of one object (T (P, 4, 4)), the fraction of its camera-facing probe points in
    the image that the observed `depth` bears out: a reading there, at most `SEEN_PAST` behind the probe
    (1 where none lands in the image). Where the sensor returned nothing (beyond its range, a void
    past the table's far end) or saw past the object's surface, the object is not: put there, it
    would explain no pixel and cost little. A true object shows on most of its surface, and no
    reading lies behind it."""
    r = _probe_readings(prior, kin, depth, T)
    borne = r.on_reading & (r.reading < r.points[..., 2] + SEEN_PAST)
    return np.where(r.in_view.any(axis=1), borne.sum(axis=1) / np.maximum(r.in_view.sum(axis=1), 1), 1.0)


class _Readings(NamedTuple):
    """Of poses (P, ...) of one object's M probe points: which are camera-facing and in the image
    (P, M), which of those land on a reading (P, M), the reading under each (P, M) [m, 0 where
    none or out of the image], the probes (P, M, 3) [m, camera frame] and their pixels u, v (P, M),
    clipped into the image."""

    in_view: np.ndarray
    on_reading: np.ndarray
    reading: np.ndarray
    points: np.ndarray
    u: np.ndarray
    v: np.ndarray


def _probe_readings(prior: ShapePrior, kin: CameraIntrinsics, depth: np.ndarray, T: np.ndarray) -> _Readings:
    """Where the probe points of object poses T (P, 4, 4) land on the observed `depth` (H, W) [m]."""
    x = np.einsum("pij,mj->pmi", T[:, :3, :3], prior.probe) + T[:, None, :3, 3]
    n = np.einsum("pij,mj->pmi", T[:, :3, :3], prior.probe_normals)
    facing = np.einsum("pmi,pmi->pm", n, x) < 0
    z = np.maximum(x[..., 2], 1e-6)
    u = np.rint(kin.fx * x[..., 0] / z + kin.cx).astype(np.int64)
    v = np.rint(kin.fy * x[..., 1] / z + kin.cy).astype(np.int64)
    inside = (x[..., 2] > 0) & (u >= 0) & (u < kin.width) & (v >= 0) & (v < kin.height)
    u, v = np.clip(u, 0, kin.width - 1), np.clip(v, 0, kin.height - 1)
    d = np.where(inside, depth[v, u], 0.0)
    in_view = facing & inside
    return _Readings(in_view, in_view & (d > 0), d, x, u, v)


def constrain(lw: np.ndarray, violation: np.ndarray, parts: Sequence | None = None) -> np.ndarray:
    """Log-likelihoods lw (P,) with the infeasible scenes (violation (P,) > 0 [m]) at -inf, or,
    where all of them are infeasible, lowered by 1e6 per metre of violation (so that they still
    rank); with `parts` (slices or index arrays), each part of the batch on its own."""
    out = np.where(violation > 0, -np.inf, lw)
    for sl in parts or [slice(None)]:
        if np.all(violation[sl] > 0):
            out[sl] = lw[sl] - 1e6 * violation[sl]
    return out
