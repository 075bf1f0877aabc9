"""Seconds per scene and ADD-S of the particle filter, on the CPU or a GPU.

    .venv/bin/python -m bench.pose                       # CPU, the real YCB-Video frame
    .venv/bin/python -m bench.pose --device cuda:0       # GPU sweep of particles x iterations
    .venv/bin/python -m bench.pose --synthetic 5         # also 5 synthetic scenes (needs open3d)
    .venv/bin/python -m bench.pose --profile ...         # + where the first run's seconds go (cProfile)
    .venv/bin/python -m bench.pose --config 40x30 --option move_fits=2   # any FilterParams field (A/B)
    .venv/bin/python -m bench.pose --synthetic 20 --write-synthetic .gpu/synth20   # frames to carry

Runs with only numpy, scipy, warp and trimesh importable (no open3d, matplotlib or tqdm): the
support plane, normals and refinement fall back to their NumPy/SciPy paths. A warm-up run (kernel
compilation, CUDA graph capture) is excluded from the timings. Results go to stdout and, if $OUT is
set, to $OUT/pose_bench.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

YCBV = Path(__file__).resolve().parents[1] / "data" / "ycbv" / "000001"  # vendored in the repository
GPU_CONFIGS = ((625, 400), (300, 200), (200, 120), (100, 80), (100, 60))  # on the CPU: the device's defaults


def _machine(device: str) -> str:
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    desc = f"{os.cpu_count()} CPUs, {name}"
    if device.startswith("cuda"):
        import warp as wp

        desc += f"; GPU {wp.get_device(device).name}"
    return desc


class DeviceCalls:
    """Counts and times the filter's device calls (each returns its results to the host, so the time
    of a call includes its synchronisation): the likelihood, the batched ICP, the constraint kernel.
    What remains of a run's seconds is host work: NumPy, Python and set-up."""

    def __init__(self) -> None:
        from goalscene.perception import icp, likelihood
        from goalscene.perception.filter import constraints

        self.targets = {
            "likelihood": (likelihood.SceneLikelihood, "evaluate"),
            "icp": (icp.SceneICP, "__call__"),
            "constraints": (constraints.ConstraintKernel, "__call__"),
        }
        self.calls = dict.fromkeys(self.targets, 0)
        self.seconds = dict.fromkeys(self.targets, 0.0)

    def __enter__(self) -> DeviceCalls:
        self._saved = {}
        for key, (cls, name) in self.targets.items():
            self._saved[key] = original = getattr(cls, name)

            def timed(obj, *a, _f=original, _key=key, **k):
                t = time.perf_counter()
                try:
                    return _f(obj, *a, **k)
                finally:
                    self.calls[_key] += 1
                    self.seconds[_key] += time.perf_counter() - t

            setattr(cls, name, timed)
        return self

    def __exit__(self, *exc) -> None:
        for key, (cls, name) in self.targets.items():
            setattr(cls, name, self._saved[key])


def run_one(
    frame, names, meshes, device: str, particles: int, iterations: int, resolution, seed: int, options=None
) -> dict:
    """One estimate of `frame`'s objects: its seconds, stages, device calls and ADD-S. `options`:
    other FilterParams fields (over the device's defaults)."""
    from goalscene.perception.filter import ParticleFilterEstimator
    from goalscene.perception.metrics import add_s, model_points

    est = ParticleFilterEstimator(
        device=device, particles=particles, iterations=iterations, resolution=resolution, **(options or {})
    )
    with DeviceCalls() as dev:
        t = time.perf_counter()
        out = est.estimate(frame, names, np.random.default_rng(seed))
        wall = time.perf_counter() - t
    errs = {n: add_s(out.get(n).T_camera_object, frame.ground_truth[n], model_points(meshes[n])) for n in names}
    return {
        "particles": particles,
        "iterations": iterations,
        "seed": seed,
        "options": dict(options or {}),
        "seconds": wall,
        "filter_seconds": est.last_result.seconds,
        "stages": est.last_result.stages,
        "device_calls": dev.calls,
        "device_seconds": dev.seconds,
        "add_s_mm": {n: 1000 * e for n, e in errs.items()},
        "all_below_1cm": bool(all(e < 0.01 for e in errs.values())),
    }


def _profile(frame, names, meshes, device, particles, iterations, resolution, seed, options=None) -> str:
    """The cumulative seconds of the filter's parts in one run (cProfile), as text; also written to
    $OUT/pose_profile.txt."""
    import cProfile
    import io
    import pstats

    prof = cProfile.Profile()
    prof.enable()
    run_one(frame, names, meshes, device, particles, iterations, resolution, seed, options)
    prof.disable()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf)
    stats.sort_stats("cumulative").print_stats(r"perception|warp.*(launch|synchronize|capture|Mesh|zeros|array)", 50)
    stats.sort_stats("tottime").print_stats(25)  # where the host's own seconds go
    text = f"# profile of {particles}x{iterations} seed {seed} on {device}\n" + buf.getvalue()
    if os.environ.get("OUT"):
        Path(os.environ["OUT"]).mkdir(parents=True, exist_ok=True)
        (Path(os.environ["OUT"]) / "pose_profile.txt").write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument(
        "--frame",
        type=Path,
        action="append",
        default=None,
        help="a frame folder with ground truth (repeatable; default: YCB-Video 000001); the first "
        "gets --seeds runs, the others one",
    )
    ap.add_argument(
        "--config",
        action="append",
        default=None,
        metavar="PxN",
        help="particles x iterations, e.g. 625x400 (repeatable; default: a sweep on a GPU, the CPU's defaults)",
    )
    ap.add_argument(
        "--resolution", type=float, default=None, help="likelihood image scale (default: auto, ~140 px focal)"
    )
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a FilterParams field for every run, e.g. move_fits=2 (repeatable; int, float, bool, None)",
    )
    ap.add_argument("--synthetic", type=int, default=0, help="also N synthetic scenes (seed 0..N-1; needs open3d)")
    ap.add_argument("--profile", action="store_true", help="profile the first timed run (its seconds are inflated)")
    ap.add_argument(
        "--write-synthetic",
        type=Path,
        default=None,
        metavar="DIR",
        help="with --synthetic N: write the N scenes as frame folders DIR/synth-0-NNN (meshes in "
        "DIR/_meshes) and stop, e.g. to carry them to a GPU machine without open3d",
    )
    ap.add_argument(
        "--unpadded",
        action="store_true",
        help="A/B: launch every batch at its own size (a CUDA graph per size, as before perception.graphs)",
    )
    args = ap.parse_args(argv)
    from bench.pose_v2 import parse_options

    options = parse_options(args.option)
    if args.unpadded:
        from goalscene.perception import icp, likelihood

        icp.padded_size = likelihood.padded_size = lambda n, cap=None: n

    from goalscene.perception.frames import load_meshes, read_frame

    frames = [(str(f), read_frame(f)) for f in (args.frame or [YCBV])]
    if args.synthetic:
        import tempfile

        from goalscene.perception.commands import synthetic_frames

        tmp = (
            Path(tempfile.mkdtemp(prefix="bench-pose-"))
            if args.write_synthetic is None
            else args.write_synthetic / "_meshes"
        )
        made = synthetic_frames(args.synthetic, 0, tmp, YCBV.parent / "models")
        if args.write_synthetic is not None:
            from goalscene.perception.frames import write_frame

            for label, frame in made:
                print(write_frame(frame, args.write_synthetic / label))
            return 0
        frames += made
    if args.config:
        configs = [tuple(int(x) for x in c.lower().split("x")) for c in args.config]
    else:
        from goalscene.perception.filter.params import FilterParams

        cpu = FilterParams.for_device("cpu")  # its other fields (beam, ...) apply on the CPU whatever the config
        configs = GPU_CONFIGS if args.device.startswith("cuda") else ((cpu.particles, cpu.iterations),)

    label0, f0 = frames[0]
    names0 = list(f0.ground_truth)
    meshes0 = load_meshes(f0, names0)
    run_one(f0, names0, meshes0, args.device, 20, 4, args.resolution, 0)  # warm-up: compile, capture

    machine = _machine(args.device)
    print(f"# bench.pose on {machine}, device {args.device}" + (f", options {options}" if options else ""))
    results = []
    for label, frame in frames:
        names = list(frame.ground_truth)
        meshes = load_meshes(frame, names)
        for P, N in configs:
            for seed in range(args.seeds if label == label0 else 1):
                if args.profile and not results:
                    print(_profile(frame, names, meshes, args.device, P, N, args.resolution, seed, options))
                r = run_one(frame, names, meshes, args.device, P, N, args.resolution, seed, options)
                r["frame"] = label
                results.append(r)
                errs = " ".join(f"{n}={e:.1f}" for n, e in r["add_s_mm"].items())
                stages = " ".join(f"{k} {v:.2f}" for k, v in r["stages"].items())
                stages += " | " + " ".join(
                    f"{k} {r['device_calls'][k]}x {v:.2f}" for k, v in r["device_seconds"].items()
                )
                print(
                    f"{label:40s} P={P:4d} N={N:4d} seed={seed} {r['seconds']:7.2f} s  ADD-S [mm] {errs}"
                    f"  {'OK' if r['all_below_1cm'] else 'MISS'}  [{stages}]",
                    flush=True,
                )
                if os.environ.get("OUT"):  # after every run: a cut-off run keeps what it measured
                    Path(os.environ["OUT"]).mkdir(parents=True, exist_ok=True)
                    (Path(os.environ["OUT"]) / "pose_runs.json").write_text(
                        json.dumps({"machine": machine, "device": args.device, "results": results}, indent=2)
                    )
    summary = {}
    for P, N in configs:
        rs = [r for r in results if (r["particles"], r["iterations"]) == (P, N)]
        per_obj = [e for r in rs for e in r["add_s_mm"].values()]
        summary[f"{P}x{N}"] = {
            "median_seconds": float(np.median([r["seconds"] for r in rs])),
            "scenes_all_below_1cm": f"{sum(r['all_below_1cm'] for r in rs)}/{len(rs)}",
            "objects_below_1cm": f"{sum(e < 10 for e in per_obj)}/{len(per_obj)}",
        }
        others = [e for r in rs if r["frame"] != label0 for e in r["add_s_mm"].values()]
        if others:
            summary[f"{P}x{N}"]["other_frames_objects_below_1cm"] = f"{sum(e < 10 for e in others)}/{len(others)}"
        print(
            f"{P}x{N}: median {summary[f'{P}x{N}']['median_seconds']:.2f} s per scene, "
            f"scenes all < 1 cm {summary[f'{P}x{N}']['scenes_all_below_1cm']}, "
            f"objects < 1 cm {summary[f'{P}x{N}']['objects_below_1cm']}"
            + (f" (frames after the first: {summary[f'{P}x{N}']['other_frames_objects_below_1cm']})" if others else "")
        )
    out_dir = os.environ.get("OUT")
    if out_dir:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "pose_bench.json").write_text(
            json.dumps({"machine": machine, "device": args.device, "results": results, "summary": summary}, indent=2)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
