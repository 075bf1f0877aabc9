"""The v2 benchmark's table tops: the objects (modelled, distractors, an open container) and their
placement on the table (z = 0) in contact (side by side, stacked, leaning), none interpenetrating,
with the per-object support labels (stacked, in the container).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from goalscene.perception.synthetic import _Placer, ycb_picks

if TYPE_CHECKING:
    from goalscene.perception.synthetic_v2 import Recipe


def modelled_pool(rng: np.random.Generator, ycb_meshes: dict | None, count: int) -> dict:
    """`count` named meshes [m]: YCB meshes where given (at most count - 1, each once), then boxes
    (4-25 cm edges) and cylinders (5-12 cm across, 5-25 cm tall)."""
    import trimesh

    out = ycb_picks(rng, ycb_meshes, count)
    i = 0
    while len(out) < count:
        tall = rng.random() < 0.25  # now and then a pitcher-sized one
        if rng.random() < 0.6:
            ext = rng.uniform(0.04, 0.12, size=3)
            if tall:
                ext[rng.integers(3)] = rng.uniform(0.16, 0.25)
            out[f"box_{i}"] = trimesh.creation.box(extents=ext)
        else:
            h = rng.uniform(0.15, 0.25) if tall else rng.uniform(0.05, 0.12)
            out[f"cylinder_{i}"] = trimesh.creation.cylinder(radius=rng.uniform(0.025, 0.06), height=h, sections=48)
        i += 1
    return out


def distractor_pool(rng: np.random.Generator, count: int) -> dict:
    """`count` unmodelled meshes [m] of 4-14 cm: spheres, cones, capsules, tori, convex blobs."""
    import trimesh

    out = {}
    for i in range(count):
        kind = int(rng.integers(5))
        if kind == 0:
            m = trimesh.creation.icosphere(subdivisions=3, radius=rng.uniform(0.025, 0.05))
        elif kind == 1:
            m = trimesh.creation.cone(radius=rng.uniform(0.03, 0.06), height=rng.uniform(0.05, 0.12), sections=32)
        elif kind == 2:
            m = trimesh.creation.capsule(height=rng.uniform(0.03, 0.08), radius=rng.uniform(0.02, 0.035))
        elif kind == 3:
            r = rng.uniform(0.03, 0.05)
            m = trimesh.creation.torus(r, r * rng.uniform(0.3, 0.5))
        else:
            m = trimesh.Trimesh(rng.normal(size=(24, 3)) * rng.uniform(0.02, 0.04, size=3)).convex_hull
        out[f"distractor_{i}"] = m
    return out


def open_container(inner: np.ndarray, height: float, wall: float = 0.006, floor: float = 0.005):
    """An open box [m]: a floor on z = 0..floor and four walls to `height`, inner size (x, y)."""
    import trimesh

    ix, iy = float(inner[0]), float(inner[1])
    parts = [
        trimesh.creation.box(
            (ix + 2 * wall, iy + 2 * wall, floor), trimesh.transformations.translation_matrix([0, 0, floor / 2])
        )
    ]
    for sx, sy, ex, ey in (
        (1, 0, wall, iy + 2 * wall),
        (-1, 0, wall, iy + 2 * wall),
        (0, 1, ix, wall),
        (0, -1, ix, wall),
    ):
        c = [sx * (ix + wall) / 2, sy * (iy + wall) / 2, height / 2]
        parts.append(trimesh.creation.box((ex, ey, height), trimesh.transformations.translation_matrix(c)))
    return trimesh.util.concatenate(parts)


class _ScenePlacer(_Placer):
    """`synthetic._Placer` that also takes fixed meshes (the container) and lifts placed ones."""

    def _rebuild(self) -> None:
        from scipy.spatial import cKDTree

        self._tree = cKDTree(np.vstack([p for _, _, p in self.placed]))

    def add_fixed(self, name: str, mesh, T: np.ndarray) -> None:
        self.placed.append((name, T, self._apply(T, self._samples(mesh))))
        self._rebuild()

    def lift(self, names: list[str], dz: float) -> None:
        for i, (n, T, pts) in enumerate(self.placed):
            if n in names:
                T = T.copy()
                T[2, 3] += dz
                self.placed[i] = (n, T, pts + [0.0, 0.0, dz])
        self._rebuild()

    def pose(self, name: str) -> np.ndarray:
        return next(T for n, T, _ in self.placed if n == name)

    def points(self, name: str) -> np.ndarray:
        return next(p for n, _, p in self.placed if n == name)


@dataclass
class Arrangement:
    """Meshes [m] and world poses of one v2 table top; `modelled` first in `meshes`."""

    meshes: dict
    poses: dict
    modelled: list[str]
    distractors: int
    container: bool
    stacked: set[str]
    in_container: set[str]


def arrange(rng: np.random.Generator, recipe: Recipe, ycb_meshes: dict | None) -> Arrangement:
    """Place the recipe's objects on the table (z = 0), in contact, none interpenetrating."""
    n = int(rng.integers(recipe.objects[0], recipe.objects[1] + 1))
    nd = int(rng.integers(recipe.distractors[0], recipe.distractors[1] + 1))
    models, others = modelled_pool(rng, ycb_meshes, n), distractor_pool(rng, nd)
    placer = _ScenePlacer(rng)
    inside: list[str] = []
    floor, inner_box = 0.005, None
    if recipe.container:
        inside = list(models)[: int(rng.integers(1, min(2, n) + 1))]
        for name in inside:
            placer.place(name, models[name], "side")
        pts = np.vstack([placer.points(nm) for nm in inside])
        lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
        inner = hi - lo + 2 * rng.uniform(0.008, 0.02)
        height = max(0.03, float(rng.uniform(0.4, 0.8) * pts[:, 2].max()))
        placer.lift(inside, floor)
        T = np.eye(4)
        T[:2, 3] = 0.5 * (lo + hi)
        others = {"container": open_container(inner, height, floor=floor), **others}
        placer.add_fixed("container", others["container"], T)
        inner_box = (T[:2, 3] - inner / 2, T[:2, 3] + inner / 2, height)
    rest = [nm for nm in models if nm not in inside] + [nm for nm in others if nm != "container"]
    meshes = {**models, **others}
    p_stack = recipe.stack
    for i in rng.permutation(len(rest)):
        name = rest[int(i)]
        mode = "side"
        if placer.placed:
            mode = str(rng.choice(["side", "stack", "lean"], p=[0.75 * (1 - p_stack), p_stack, 0.25 * (1 - p_stack)]))
        placer.place(name, meshes[name], mode)
    poses = {nm: placer.pose(nm) for nm in meshes}
    stacked, in_container = support_labels({nm: placer.points(nm) for nm in models}, inner_box, floor, set(inside))
    return Arrangement(meshes, poses, list(models), nd, recipe.container, stacked, in_container)


def support_labels(
    points: dict[str, np.ndarray],
    inner_box: tuple | None,
    floor: float = 0.005,
    inside: frozenset[str] | set[str] = frozenset(),
) -> tuple[set[str], set[str]]:
    """(stacked, in container) of objects given by their world surface points (n, 3) [m]: in the
    container where placed there (`inside`) or where the centroid lies within the container's inner
    box ((x0, y0), (x1, y1), wall height) below its rim; stacked where the lowest point is more
    than 4 mm above what it would rest on (the table at z = 0, or the container's `floor`)."""
    in_container, stacked = set(inside), set()
    for nm, pts in points.items():
        c = pts.mean(axis=0)
        if inner_box is not None and np.all(c[:2] > inner_box[0]) and np.all(c[:2] < inner_box[1]):
            if pts[:, 2].min() < inner_box[2]:
                in_container.add(nm)
        base = floor if nm in in_container else 0.0
        if pts[:, 2].min() > base + 0.004:
            stacked.add(nm)
    return stacked, in_container
