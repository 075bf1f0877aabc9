"""The perception plugin interface, its registry, and the ground-truth plugin.

A plugin takes a recorded `Frame` and the names of the objects expected in it and returns a
`domain.types.SceneEstimate`. Plugins are discovered through the entry-point group
``goalscene.perception`` (see pyproject.toml), so another estimator can replace the particle
filter without touching this package.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from importlib.metadata import EntryPoint, entry_points
from typing import Protocol

import numpy as np

from goalscene.domain.errors import (
    ObservationError,
    PerceptionError,
    SceneFormatError,
    UnknownChoiceError,
    UnknownObjectError,
    choices_message,
    quoted,
)
from goalscene.domain.sidecar_fields import bounded
from goalscene.domain.types import ObjectEstimate, Pose, Scene, SceneEstimate
from goalscene.perception.frames import Frame

ENTRY_POINT_GROUP = "goalscene.perception"
DEFAULT_ESTIMATOR = "particle-filter"
CHAIN_TOLERANCE = (
    1e-3  # [m] and [rad]: how far an estimate file's T_world_object may be from T_world_camera T_camera_object
)


class Progress(Protocol):
    """What an estimator reports while it works: `progress(done, total, score, stage=...)`.

    `done` and `total` count the work of every stage in one unit the estimator chooses (e.g. filter
    iterations, with the final moves and refinement converted into iteration-equivalents), so that
    done == total only when the estimate is about to return, and an elapsed-time extrapolation is an
    honest time estimate; `total` may be revised as the work becomes known. `score` is the best
    score so far; `stage` (keyword, optional) names the current stage ("search", "joint", "moves",
    "refine"). Every caller's callback accepts `stage`; an estimator may leave it out.
    """

    def __call__(self, done: int, total: int, score: float, *, stage: str = "") -> None: ...


class PoseEstimator(ABC):
    """Estimate every expected object's pose in a frame. Subclasses implement `_estimate`.

    `estimate` validates the request (each name known to the frame; an observation to work on)
    and fills in the world frame; `needs_models` / `needs_ground_truth` say what a plugin reads.
    A plugin that uses the known static scene parts overrides `_estimate_static`.
    """

    name: str = ""
    needs_models: bool = True
    needs_ground_truth: bool = False

    def estimate(
        self,
        frame: Frame,
        object_names: Sequence[str],
        rng: np.random.Generator,
        *,
        progress: Progress | None = None,
        static: Scene | None = None,
    ) -> SceneEstimate:
        """The poses of `object_names` in `frame`. `static`: the known static scene parts (table,
        shelf, bin; world frame, so the frame needs its T_world_camera), for a plugin that uses
        them (`_estimate_static`), ignored by the others; None: only what the frame shows."""
        names = tuple(object_names)
        if not names:
            raise PerceptionError("no objects to estimate: pass at least one name")
        if len(set(names)) != len(names):
            raise PerceptionError(f"object names repeat: {', '.join(names)}")
        known = frame.model_paths if self.needs_models else frame.ground_truth
        for n in names:
            if n not in known:
                what = "with a mesh" if self.needs_models else "with a ground-truth pose"
                valid = list(known) or [f"(no object {what} in this frame)"]
                raise UnknownObjectError(choices_message("object", n, valid))
        if not np.any(frame.depth > 0):
            raise ObservationError("the depth image has no valid pixel")
        if static is not None:
            return self._estimate_static(frame, names, rng, progress, static)
        return self._estimate(frame, names, rng, progress)

    @abstractmethod
    def _estimate(
        self, frame: Frame, names: tuple[str, ...], rng: np.random.Generator, progress: Progress | None
    ) -> SceneEstimate:
        """The estimate for validated `names`."""

    def _estimate_static(
        self, frame: Frame, names: tuple[str, ...], rng: np.random.Generator, progress: Progress | None, static: Scene
    ) -> SceneEstimate:
        """The estimate for validated `names` given the known `static` scene parts (world frame);
        by default they are ignored (`_estimate`)."""
        return self._estimate(frame, names, rng, progress)


def world_camera(frame: Frame, rng: np.random.Generator) -> Pose:
    """T_world_camera: the frame's where known, else a world on the support plane (z up)."""
    if frame.T_world_camera is not None:
        return frame.T_world_camera
    from goalscene.perception.support import fit_support_plane

    return fit_support_plane(frame.depth, frame.intrinsics, rng).T_camera_support.inverse()


class GroundTruthEstimator(PoseEstimator):
    """Returns the frame's ground truth: for simulation and for testing what follows perception."""

    name = "ground-truth"
    needs_models = False
    needs_ground_truth = True

    def __init__(self, **options) -> None:
        self.options = options  # accepts and ignores the filter's options (particles, device, ...)

    def _estimate(self, frame, names, rng, progress):
        T_wc = world_camera(frame, rng)
        objs = tuple(ObjectEstimate(n, frame.ground_truth[n], T_wc @ frame.ground_truth[n], 0.0, 0.0) for n in names)
        if progress is not None:
            progress(1, 1, 0.0)
        return SceneEstimate(objs, T_wc, 0.0, (0.0,), self.name)


def available_estimators() -> dict[str, EntryPoint]:
    """name -> entry point of every installed perception plugin."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def load_estimator(name: str = DEFAULT_ESTIMATOR, **options) -> PoseEstimator:
    """Instantiate the plugin `name` with `options` (UnknownChoiceError listing the installed ones)."""
    eps = available_estimators()
    if name not in eps:
        raise UnknownChoiceError(choices_message("estimator", name, list(eps)))
    cls = eps[name].load()
    if not (isinstance(cls, type) and issubclass(cls, PoseEstimator)):
        raise UnknownChoiceError(f"estimator {name!r} ({eps[name].value}) is not a PoseEstimator")
    est = cls(**options)
    est.name = est.name or name
    return est


def estimate_to_dict(est: SceneEstimate) -> dict:
    """A JSON-ready dict of a SceneEstimate (transforms as 4x4 nested lists, metres, radians)."""
    return {
        "estimator": est.estimator,
        "score": est.score,
        "T_world_camera": est.T_world_camera.to_list(),
        "objects": [
            {
                "name": o.name,
                "T_camera_object": o.T_camera_object.to_list(),
                "T_world_object": o.T_world_object.to_list(),
                "spread_translation": o.spread_translation,
                "spread_rotation": o.spread_rotation,
            }
            for o in est.objects
        ],
        "trace": list(est.trace),
    }


def estimate_from_dict(d: dict, source: str = "estimate") -> SceneEstimate:
    """The inverse of `estimate_to_dict`: a SceneFormatError (one line, starting with `source`,
    e.g. the file's path) names a missing or bad field, or the object whose pose is not a rigid
    transform (non-finite, or a rotation off orthonormal: `Pose`)."""

    def pose(value, what: str) -> Pose:
        try:
            T = Pose(value)
        except (TypeError, ValueError) as exc:
            raise SceneFormatError(f"{source}: {what}: not a rigid transform ({exc})") from None
        bounded(tuple(T.translation.tolist()), f"{source}: {what} translation")
        return T

    def number(table: dict, key: str, where: str) -> float:
        try:
            return _finite(table[key])
        except (TypeError, ValueError):
            raise SceneFormatError(
                f"{source}: {where}field '{key}' must be a finite number, got {quoted(table[key])}"
            ) from None

    def trace(value) -> tuple[float, ...]:
        if not isinstance(value, list):
            raise SceneFormatError(f"{source}: field 'trace' must be a list of numbers, got {quoted(value)}")
        return tuple(number({"trace": v}, "trace", "an entry of ") for v in value)

    def name(o) -> str:
        if not isinstance(o.get("name"), str) or not o["name"]:
            raise SceneFormatError(
                f"{source}: an object's 'name' must be a non-empty string, got {quoted(o.get('name'))}"
            )
        return o["name"]

    if not isinstance(d, dict):
        raise SceneFormatError(f"{source}: expected a JSON object (a `goalscene perceive` estimate)")
    if "objects" not in d:
        raise SceneFormatError(f"{source}: missing field 'objects'")
    if not isinstance(d["objects"], list):
        raise SceneFormatError(f"{source}: field 'objects' must be a list")
    if not all(isinstance(o, dict) for o in d["objects"]):
        raise SceneFormatError(f"{source}: every entry of 'objects' must be an object")
    try:
        objs = tuple(
            ObjectEstimate(
                name(o),
                pose(o["T_camera_object"], f"object {o['name']!r} T_camera_object"),
                pose(o["T_world_object"], f"object {o['name']!r} T_world_object"),
                number(o, "spread_translation", f"object {o['name']!r} "),
                number(o, "spread_rotation", f"object {o['name']!r} "),
            )
            for o in d["objects"]
        )
        T_world_camera = pose(d["T_world_camera"], "T_world_camera")
        for o in objs:
            _check_chain(o, T_world_camera, source)
        names = [o.name for o in objs]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise SceneFormatError(f"{source}: object {', '.join(map(repr, repeated))} is listed more than once")
        estimator = d.get("estimator", "")
        if not isinstance(estimator, str):
            raise SceneFormatError(f"{source}: field 'estimator' must be a string, got {quoted(estimator)}")
        return SceneEstimate(objs, T_world_camera, number(d, "score", ""), trace(d.get("trace", [])), estimator)
    except KeyError as exc:
        raise SceneFormatError(f"{source}: missing field {exc.args[0]!r}") from None


def _check_chain(o: ObjectEstimate, T_world_camera: Pose, source: str) -> None:
    """SceneFormatError unless `o`'s two poses agree: T_world_object = T_world_camera T_camera_object
    within CHAIN_TOLERANCE (a file edited in one of them only, or two estimates spliced together)."""
    chained = T_world_camera @ o.T_camera_object
    off = chained.inverse() @ o.T_world_object
    shift = float(np.linalg.norm(off.translation))
    turn = float(np.arccos(np.clip((np.trace(off.rotation) - 1.0) / 2.0, -1.0, 1.0)))
    if shift > CHAIN_TOLERANCE or turn > CHAIN_TOLERANCE:
        raise SceneFormatError(
            f"{source}: object {o.name!r}: T_world_object is not T_world_camera @ T_camera_object "
            f"(off by {1e3 * shift:.1f} mm, {np.degrees(turn):.2f} deg)"
        )


def _finite(value) -> float:
    """`value` as a float; ValueError unless finite."""
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{value!r} is not a finite number")
    return x
