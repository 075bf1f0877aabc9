"""The particle filter as the default perception plugin (entry point "particle-filter")."""

from __future__ import annotations

import numpy as np

from goalscene.domain.errors import PerceptionError
from goalscene.domain.rotations import rotation_angle
from goalscene.domain.types import ObjectEstimate, Pose, SceneEstimate
from goalscene.perception.filter.budget import Clock, Deadline
from goalscene.perception.filter.filter import FilterResult, ParticleFilter
from goalscene.perception.filter.params import FilterParams, Scorer
from goalscene.perception.plugin import PoseEstimator


def spread(particles: np.ndarray, weights: np.ndarray, T_best: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per object (K,): the weighted position standard deviation [m] and mean rotation angle to the
    estimate [rad] over the particle set (P, K, 4, 4)."""
    w = weights / weights.sum()
    pos = particles[:, :, :3, 3]
    mean = np.einsum("p,pki->ki", w, pos)
    sd = np.sqrt(np.einsum("p,pk->k", w, np.sum((pos - mean) ** 2, axis=2)))
    ang = np.einsum("p,pk->k", w, rotation_angle(particles[:, :, :3, :3], T_best[None, :, :3, :3]))
    return sd, ang


class ParticleFilterEstimator(PoseEstimator):
    """The default perception plugin: the scene particle filter (options: FilterParams fields,
    `device`, `scorer` for a custom scoring callable, and `clock` for the time budget's seconds,
    counted from the start of each estimate, set-up included). After an estimate, `last_result` holds
    the filter's `FilterResult` and `last_filter` the filter itself. The known static parts passed
    to `estimate(..., static=...)` are drawn into every hypothesis (`ParticleFilter`'s `static`)."""

    name = "particle-filter"

    def __init__(
        self, *, device: str = "cpu", scorer: Scorer | None = None, clock: Clock | None = None, **options
    ) -> None:
        fields = set(FilterParams.__dataclass_fields__)
        unknown = set(options) - fields
        if unknown:
            from goalscene.domain.errors import UnknownChoiceError, choices_message

            raise UnknownChoiceError(choices_message("particle-filter option", sorted(unknown)[0], sorted(fields)))
        self.params = FilterParams.for_device(device, **options)  # the defaults follow the device
        self.device = device
        self.scorer = scorer
        self.clock = clock
        self.last_result: FilterResult | None = None
        self.last_filter: ParticleFilter | None = None

    def _estimate_static(self, frame, names, rng, progress, static):
        return self._estimate(frame, names, rng, progress, static=static)

    def _estimate(self, frame, names, rng, progress, static=None):
        from goalscene.perception.frames import load_meshes

        deadline = Deadline(self.params.budget, self.clock) if self.clock else Deadline(self.params.budget)
        meshes = load_meshes(frame, names)
        pf = ParticleFilter(
            meshes, names, frame, rng, self.params, scorer=self.scorer, device=self.device, static=static
        )
        res = pf.run(progress, deadline=deadline)
        if not np.isfinite(res.score):
            raise PerceptionError("the particle filter found no feasible scene")
        self.last_result = res
        self.last_filter = pf
        T_wc = frame.T_world_camera if frame.T_world_camera is not None else res.plane.T_camera_support.inverse()
        sd, ang = spread(res.particles, res.weights, res.T_camera_objects)
        objs = []
        for k, n in enumerate(names):
            T_co = Pose(res.T_camera_objects[k])
            objs.append(ObjectEstimate(n, T_co, T_wc @ T_co, float(sd[k]), float(ang[k])))
        return SceneEstimate(tuple(objs), T_wc, float(res.score), res.trace, self.name)
