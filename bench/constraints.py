"""The cost of the particle filter's constraint call (`perception.filter.constraints.ConstraintKernel`).

`python -m bench.constraints [--scenes 2048] [--repeats 7] [--device cpu] [--compare REV] [--interior N ...]`: 2048
scenes of 5 objects (the three YCB-Video models of data/ycbv, a box, a cylinder), each turned at
random and placed at random within 8 cm of a point 0.7 m in front of the camera (most pairs within
each other's bounding spheres, so the pairwise test runs), over a flat observed surface at 0.9 m;
prints the median seconds of one call over `--repeats` (after one warm-up), without static parts,
with the interior probes between objects (opt-in: `FilterParams.interior_probes`) and with a table
and an open bin (6 primitives) under them. `--compare REV` also times the host and
kernel modules of git revision REV on the same scenes (no static parts there if REV has none), and
`--interior N ...` priors with N interior probes; every variant is timed in turn, round by round.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _setup(n: int, rng: np.random.Generator):
    import trimesh

    from goalscene.domain.rotations import exp_so3
    from goalscene.domain.types import CameraIntrinsics, Geometry, ObjectRole, Pose, Scene, SceneObject, ShapeKind
    from goalscene.perception.frames import Frame
    from goalscene.perception.support import SupportPlane, support_frame

    models = ROOT / "data" / "ycbv" / "models"
    meshes = [trimesh.load(p, force="mesh") for p in sorted(models.glob("*.obj"))]
    meshes += [trimesh.creation.box(extents=(0.1, 0.06, 0.04)), trimesh.creation.cylinder(0.035, 0.12, sections=48)]
    k = CameraIntrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)
    frame = Frame(depth=np.full((480, 640), 0.9, np.float32), intrinsics=k, T_world_camera=Pose.identity())
    normal = np.array([0.0, 0.0, -1.0])
    plane = SupportPlane(normal, 0.9, 1.0, support_frame(normal, 0.9))
    K = len(meshes)
    T = np.repeat(np.eye(4)[None, None], n, axis=0).repeat(K, axis=1)
    T[:, :, :3, :3] = exp_so3(rng.normal(size=(n * K, 3))).reshape(n, K, 3, 3)
    T[:, :, :3, 3] = np.array([0.0, 0.0, 0.7]) + rng.uniform(-0.08, 0.08, size=(n, K, 3))

    def part(name, kind, size, xyz):
        return SceneObject(name, ObjectRole.SURFACE, Geometry(kind, size), Pose.from_xyz_rpy(np.array(xyz)))

    static = Scene(
        (
            part("table", ShapeKind.BOX, (0.8, 1.2, 0.05), (0.0, 0.0, 0.8)),
            part("bin", ShapeKind.OPEN_BOX, (0.26, 0.18, 0.1, 0.01), (0.0, 0.0, 0.72)),
        )
    )
    return meshes, frame, plane, T, static


def _time(kernels: list, T: np.ndarray, repeats: int) -> list[float]:
    """Median seconds of one call of each kernel, timed in turn `repeats` times (interleaved: the
    shared machine's load drifts), after one warm-up call each."""
    active = np.ones(T.shape[:2], bool)
    for kernel in kernels:
        kernel(T, active)  # warm-up: buffers, module load
    times = np.zeros((repeats, len(kernels)))
    for r in range(repeats):
        for i, kernel in enumerate(kernels):
            t0 = time.perf_counter()
            kernel(T, active)
            times[r, i] = time.perf_counter() - t0
    return [float(x) for x in np.median(times, axis=0)]


@contextlib.contextmanager
def _revision(rev: str):
    """The ConstraintKernel class of git revision `rev`, with that revision's kernel module."""
    import goalscene.perception.kernels as kernels_pkg

    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for name, rel in (
            ("host", "perception/filter/constraints.py"),
            ("kernels", "perception/kernels/constraints.py"),
        ):
            paths[name] = Path(tmp) / f"constraints_{name}_{rev[:12]}.py"
            paths[name].write_text(subprocess.check_output(["git", "show", f"{rev}:{rel}"], cwd=ROOT, text=True))
        spec = importlib.util.spec_from_file_location(paths["kernels"].stem, paths["kernels"])
        assert spec is not None and spec.loader is not None
        old_kernels = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(old_kernels)
        spec = importlib.util.spec_from_file_location(paths["host"].stem, paths["host"])
        assert spec is not None and spec.loader is not None
        old_host = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(old_host)
        key = "goalscene.perception.kernels.constraints"
        new_kernels = importlib.import_module(key)
        sys.modules[key] = old_kernels  # the host binds its kernel module when a ConstraintKernel is made
        kernels_pkg.constraints = old_kernels  # type: ignore[attr-defined]
        try:
            yield old_host.ConstraintKernel
        finally:
            sys.modules[key] = new_kernels
            kernels_pkg.constraints = new_kernels  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--compare", metavar="REV", help="also time this git revision's constraint modules")
    ap.add_argument(
        "--interior", type=int, nargs="*", default=[], help="also time priors with these interior probe counts"
    )
    args = ap.parse_args(argv)
    from goalscene.perception.filter.constraints import ConstraintKernel
    from goalscene.perception.filter.shapes import ShapePrior, static_solids

    meshes, frame, plane, T, static = _setup(args.scenes, np.random.default_rng(0))
    priors = [ShapePrior.of(m, args.device) for m in meshes]
    solids = static_solids(static, frame.T_world_camera)
    common = dict(device=args.device, capacity=args.scenes, penetration=0.01, table=0.01)
    rows = [
        ("working tree, no static parts", ConstraintKernel(priors, plane, frame, 0.5, **common)),
        ("working tree, pairs' interior probes", ConstraintKernel(priors, plane, frame, 0.5, **common, interior=True)),
        (
            f"working tree, {len(solids)} static primitives",
            ConstraintKernel(priors, plane, frame, 0.5, **common, static=solids),
        ),
    ]
    for n in args.interior:
        other = [ShapePrior(m, device=args.device, n_interior=n) for m in meshes]
        kernel = ConstraintKernel(other, plane, frame, 0.5, **common, interior=True)
        rows.append((f"{n} interior probes, no static parts", kernel))
    with contextlib.ExitStack() as stack:
        if args.compare:
            Old = stack.enter_context(_revision(args.compare))
            rows.insert(0, (f"{args.compare} (no static parts)", Old(priors, plane, frame, 0.5, **common)))
        seconds = _time([k for _, k in rows], T, args.repeats)
    print(f"constraint call, {args.scenes} scenes x {len(meshes)} objects, {args.device}, median of {args.repeats}:")
    for (name, _), s in zip(rows, seconds):
        print(f"  {name:40s} {1e3 * s:8.1f} ms")


if __name__ == "__main__":
    main()
