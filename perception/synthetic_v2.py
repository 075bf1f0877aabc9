"""The harder synthetic benchmark (v2): seeded scenes with what real scenes contain.

2-8 modelled objects of 4-25 cm in contact (side by side, stacked, leaning), unmodelled
distractors (spheres, cones, capsules, tori, convex blobs: shapes the estimator is not told of),
an open container holding objects, heavy occlusion, objects cut by the image border, and three
sensors: a PrimeSense (570 px), YCB-Video's Xtion (1066 px), both with `synthetic.NoiseModel`, and
a Kinect v1 as in Linemod-Occluded (572 px, `KinectV1Noise`: depth noise growing as z^2,
disparity quantisation, whole-millimetre depths, holes). Every sensor is a structured-light one:
pixels the projector (7.5 cm beside the camera) cannot light get no depth.

The mix is fixed by `RECIPES`, one per scene index modulo 10: of every 10 scenes 3 have an object
less than 30 % visible (`occluded`), 3 have distractors, 2 an object cut by the image border, 2
have 6-8 modelled objects; the other recipes forbid what they do not ask for (no distractor, no
border cut, every object at least 30 % visible; the 6-8 object recipe that is not `occluded`
allows occlusion, as such piles cannot avoid it). `SceneLabels` holds per-object labels for the
per-category table: visible fraction, border cut, size, stacked, in the container.

Modules: `synthetic_v2_tabletop` (the objects and their placement), `synthetic_v2_render` (ray
casting, visible fractions, border cuts), `synthetic_v2_sensors` (the cameras, the Kinect v1 noise,
the projector's shadow); this one holds the recipes, the labels and the scenes made of them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception.frames import Frame, ObjectInfo
from goalscene.perception.synthetic import NoiseModel, _look_at, degrade
from goalscene.perception.synthetic_v2_render import View, cast, raycaster, view_stats
from goalscene.perception.synthetic_v2_sensors import SENSORS, degrade_kinect, projector_shadow
from goalscene.perception.synthetic_v2_tabletop import Arrangement, arrange

HEAVY_OCCLUSION = 0.3  # an object less visible than this makes a scene `occluded`
MIN_VISIBLE = 0.12  # every modelled object shows at least this much (else nobody can estimate it)
V2_STREAM = 2  # scene i of seed s is drawn from default_rng([V2_STREAM, s, i])


@dataclass(frozen=True)
class Recipe:
    """What one kind of v2 scene holds: modelled objects (lo, hi), distractors (lo, hi), whether an
    object must be < 30 % visible (`occluded`; when False, all must be >= 30 % unless
    `allow_occlusion`), cut by the border, in a container; the chance of stacking; the sensor."""

    name: str
    objects: tuple[int, int]
    distractors: tuple[int, int] = (0, 0)
    occluded: bool = False
    allow_occlusion: bool = False
    border: bool = False
    container: bool = False
    stack: float = 0.25
    sensor: str = "primesense"


RECIPES: tuple[Recipe, ...] = (
    Recipe("plain", (2, 5), stack=0.35),
    Recipe("occluded", (3, 5), occluded=True, sensor="kinect_v1"),
    Recipe("occluded-distractors", (3, 5), (1, 3), occluded=True, sensor="xtion_ycbv"),
    Recipe("distractors-container", (2, 4), (1, 2), container=True, sensor="kinect_v1"),
    Recipe("border", (2, 5), border=True, sensor="xtion_ycbv"),
    Recipe("many", (6, 8), allow_occlusion=True),
    Recipe("many-occluded", (6, 8), occluded=True, sensor="kinect_v1"),
    Recipe("distractors-border", (2, 4), (1, 3), border=True),
    Recipe("container-stack", (2, 4), container=True, stack=0.5, sensor="xtion_ycbv"),
    Recipe("stack", (2, 5), stack=0.6, sensor="kinect_v1"),
)


@dataclass(frozen=True)
class ObjectLabel:
    """One modelled object of a v2 scene: visible fraction, cut by the border, size (largest
    extent [m]), resting on another object rather than the table, inside the container."""

    name: str
    visible_fraction: float
    truncated: bool
    size: float
    stacked: bool
    in_container: bool


@dataclass(frozen=True)
class SceneLabels:
    """The labels of one v2 scene (JSON round trip by `to_dict` / `from_dict`)."""

    recipe: str
    sensor: str
    distractors: int
    container: bool
    objects: tuple[ObjectLabel, ...]

    @property
    def occluded(self) -> bool:
        return any(o.visible_fraction < HEAVY_OCCLUSION for o in self.objects)

    @property
    def border(self) -> bool:
        return any(o.truncated for o in self.objects)

    @property
    def many(self) -> bool:
        return len(self.objects) >= 6

    def to_dict(self) -> dict:
        return {**asdict(self), "objects": [asdict(o) for o in self.objects]}

    @classmethod
    def from_dict(cls, d: dict) -> SceneLabels:
        objs = tuple(ObjectLabel(**o) for o in d["objects"])
        return cls(d["recipe"], d["sensor"], int(d["distractors"]), bool(d["container"]), objs)


def _acceptable(view: View, recipe: Recipe) -> bool:
    """Whether `view` shows what `recipe` asks for: every object at least `MIN_VISIBLE`, one below
    `HEAVY_OCCLUSION` exactly when required (or allowed), a border cut exactly when required."""
    v = view.visible
    if v.min() < MIN_VISIBLE:
        return False
    if recipe.occluded and not v.min() < HEAVY_OCCLUSION:
        return False
    if not recipe.occluded and not recipe.allow_occlusion and v.min() < HEAVY_OCCLUSION:
        return False
    return bool(view.truncated.any()) == recipe.border


def _propose_view(rng: np.random.Generator, arr: Arrangement, recipe: Recipe, k: CameraIntrinsics) -> Pose:
    """A camera looking at the modelled objects from a distance that frames them; low for
    `occluded` recipes; panned to put one object on the left or right border for `border` ones."""
    centres = np.array([arr.poses[n][:3, 3] for n in arr.modelled])
    centre = centres.mean(axis=0)
    centre[2] = 0.03
    reach = float(np.max(np.linalg.norm(centres[:, :2] - centre[:2], axis=1))) + 0.08
    half_fov = min(np.arctan(k.width / 2 / k.fx), np.arctan(k.height / 2 / k.fy))
    dist = float(np.clip(reach / np.sin(half_fov) * rng.uniform(1.0, 1.25), 0.45, 1.6))
    el = np.radians(rng.uniform(18, 35) if recipe.occluded else rng.uniform(35, 65))
    az = rng.uniform(0, 2 * np.pi)
    eye = centre + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    T_wc = _look_at(eye, centre + np.array([*rng.normal(size=2) * 0.01, 0.0]))
    if recipe.border:
        p = T_wc.inverse().apply(centres[int(rng.integers(len(centres)))][None])[0]
        u_t = (k.width if rng.random() < 0.5 else 0.0) + rng.uniform(-0.06, 0.06) * k.width
        delta = np.arctan2(p[0], p[2]) - np.arctan((u_t - k.cx) / k.fx)
        c, s = np.cos(delta), np.sin(delta)
        T_wc = T_wc @ Pose.from_rt(np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), np.zeros(3))
    return T_wc


def synthetic_frame_v2(
    rng: np.random.Generator,
    out_dir: str | Path,
    recipe: Recipe,
    *,
    ycb_meshes: dict | None = None,
    image_scale: float = 1.0,
    views: int = 40,
    arrangements: int = 8,
) -> tuple[Frame, SceneLabels]:
    """A seeded v2 frame of `recipe` and its labels; the modelled objects' meshes go to `out_dir`.

    The frame knows the camera pose (world = table, z up), the ground truth and `object_info` of
    the modelled objects only: distractors and the container are in the depth, not in the frame.
    Up to `views` camera poses for each of up to `arrangements` table tops are tried until one
    meets the recipe (RuntimeError if none does)."""
    k = SENSORS[recipe.sensor].scaled(image_scale) if image_scale != 1.0 else SENSORS[recipe.sensor]
    k_stats = k.scaled(0.5) if k.width >= 320 else k
    for _ in range(arrangements):
        arr = arrange(rng, recipe, ycb_meshes)
        world = [(m.vertices @ arr.poses[n][:3, :3].T + arr.poses[n][:3, 3], m.faces) for n, m in arr.meshes.items()]
        centre = np.mean([arr.poses[n][:3, 3] for n in arr.modelled], axis=0)
        table = np.array([[-3.0, -3.0, 0], [3.0, -3.0, 0], [3.0, 3.0, 0], [-3.0, 3.0, 0]]) + [centre[0], centre[1], 0]
        world.append((table, np.array([[0, 1, 2], [0, 2, 3]])))
        scene = raycaster(world)
        alone = [raycaster([w]) for w in world[: len(arr.modelled)]]
        for _ in range(views):
            view = view_stats(scene, alone, k_stats, _propose_view(rng, arr, recipe, k_stats))
            if _acceptable(view, recipe):
                return _finish(rng, arr, recipe, view, world, scene, k, Path(out_dir))
    raise RuntimeError(f"no view of a {recipe.name!r} scene met its recipe in {arrangements} x {views} tries")


def _finish(
    rng: np.random.Generator,
    arr: Arrangement,
    recipe: Recipe,
    view: View,
    world: list,
    scene,
    k: CameraIntrinsics,
    out_dir: Path,
) -> tuple[Frame, SceneLabels]:
    """The frame seen from `view` (the sensor's noise and projector shadow applied), the modelled
    objects' meshes written to `out_dir`, and the scene's labels."""
    clean, ids = cast(scene, k, view.T_wc)
    shadow = projector_shadow(scene, clean, k, view.T_wc)
    if recipe.sensor == "kinect_v1":
        depth = degrade_kinect(clean, rng)
    else:
        depth = degrade(clean, ids, len(world) - 1, rng, NoiseModel())
    depth[shadow] = 0.0
    out_dir.mkdir(parents=True, exist_ok=True)
    T_cw = view.T_wc.inverse()
    gt, paths, info, labels = {}, {}, {}, []
    for j, name in enumerate(arr.modelled):
        mesh = arr.meshes[name]
        p = out_dir / f"{name}.ply"
        mesh.export(p)
        paths[name] = p
        gt[name] = T_cw @ Pose(arr.poses[name])
        vis, trunc = float(view.visible[j]), bool(view.truncated[j])
        info[name] = ObjectInfo(vis, trunc, int(np.count_nonzero(ids == j)))
        size = float(np.max(mesh.extents))
        labels.append(ObjectLabel(name, vis, trunc, size, name in arr.stacked, name in arr.in_container))
    frame = Frame(depth, k, view.T_wc, gt, paths, {}, source=f"synthetic-v2:{recipe.name}", object_info=info)
    return frame, SceneLabels(recipe.name, recipe.sensor, arr.distractors, arr.container, tuple(labels))


def v2_scenes(
    n: int, seed: int, workdir: str | Path, *, ycb_meshes: dict | None = None, image_scale: float = 1.0
) -> list[tuple[str, Frame, SceneLabels]]:
    """`n` v2 scenes: scene i of recipe RECIPES[i % 10], drawn from default_rng([V2_STREAM, seed, i])
    (so scene i is the same whatever n is); (label, frame, labels) each."""
    out = []
    for i in range(n):
        recipe = RECIPES[i % len(RECIPES)]
        rng = np.random.default_rng([V2_STREAM, seed, i])
        frame, labels = synthetic_frame_v2(
            rng, Path(workdir) / f"v2_{seed}_{i:03d}", recipe, ycb_meshes=ycb_meshes, image_scale=image_scale
        )
        out.append((f"v2-{seed}-{i:03d}-{recipe.name}", frame, labels))
    return out
