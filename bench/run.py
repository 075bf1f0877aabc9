"""The plan-and-execute success table: seeded goal scenes run on the simulated Fetch.

    python -m bench.run                                   # every loop scene + seed, seed 0, the particle filter
    python -m bench.run --scenes seed,move1 --seeds 0,1 --estimator ground-truth
    python -m bench.run --particles 50 --iterations 40 --device cuda:0 --csv bench/results/loop.csv

Prints one row per run (scene, seed, success, actions, replans, grasp retries, perception s,
total s; the first estimate's seconds and the median re-perception's; the largest position error
[mm] of the first estimate and of the later ones against the simulator's truth) and the success
rate; `--csv` appends the rows to a file (bench/results/) with the estimator, device, machine and
code version (the commit, "+changes" for a working tree that differs from it). Each run's folder
goes under `--runs` (default: a temporary directory, removed).
"""

from __future__ import annotations

import argparse
import csv
import platform
import tempfile
import time
from pathlib import Path

COLUMNS = (
    "scene",
    "seed",
    "success",
    "actions",
    "replans",
    "grasp_retries",
    "perception_s",
    "total_s",
    "first_s",
    "reperceive_s",
    "first_mm",
    "tracked_mm",
    "reason",
)
CSV_FIELDS = (*COLUMNS, "estimator", "device", "machine", "code", "stamp")


def csv_header_problem(path: Path) -> str:
    """Why rows cannot be appended to the CSV file `path` ('' if they can): an existing file
    whose header is not `CSV_FIELDS` (an older bench.run's) would get rows under the wrong
    columns."""
    if not path.exists():
        return ""
    with path.open(newline="") as f:
        header = next(csv.reader(f), None)
    if header is None or tuple(header) == CSV_FIELDS:
        return ""
    return f"{path} has other columns ({', '.join(header)}); append to a new file"


def default_scenes() -> list[str]:
    from goalscene.problems.loop_scenes import specs

    return ["seed", *(s.name for s in specs())]


def estimate_errors(run_dir: Path) -> tuple[float, float]:
    """The largest position error [mm] of the first estimate and of every later one, against the
    simulator's truth (each step's estimate.json and truth.json); NaN where absent."""
    import json

    import numpy as np

    first, later = float("nan"), []
    for step in sorted(run_dir.glob("step-*")):
        est, truth = step / "estimate.json", step / "truth.json"
        if not (est.is_file() and truth.is_file()):
            continue
        t = json.loads(truth.read_text())
        errs = [
            1e3 * float(np.linalg.norm(np.array(o["T_world_object"])[:3, 3] - np.array(t[o["name"]])[:3, 3]))
            for o in json.loads(est.read_text())["objects"]
        ]
        if step.name == "step-00":
            first = max(errs)
        else:
            later.append(max(errs))
    return first, (max(later) if later else float("nan"))


def code_version() -> str:
    """The checkout's commit, '+changes' when the working tree differs from it ('' outside git)."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError):
        return ""
    return head.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def row(result, seed: int, run_dir: Path) -> dict:
    import numpy as np

    first_mm, tracked_mm = estimate_errors(run_dir)
    times = [s.perception_time for s in result.steps]
    first = result.extra.get("first_perception_s")  # the first view's estimates (a fresh one later is not)
    return {
        "scene": result.scene,
        "seed": seed,
        "success": int(result.exit_code == 0),
        "actions": len(result.steps),
        "replans": result.replans,
        "grasp_retries": result.grasp_retries,
        "perception_s": round(result.perception_time, 2),
        "total_s": round(result.total_time, 1),
        "first_s": round(first if first is not None else result.perception_time - sum(times), 2),
        "reperceive_s": round(float(np.median(times)), 2) if times else float("nan"),
        "first_mm": round(first_mm, 1),
        "tracked_mm": round(tracked_mm, 1),
        "reason": result.reason[:120],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.run", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenes", default=None, help="comma-separated scene names (default: seed and the loop scenes)")
    p.add_argument("--seeds", default="0", help="comma-separated world seeds (default 0)")
    p.add_argument("--estimator", default="particle-filter")
    p.add_argument("--device", default="cpu")
    p.add_argument("--particles", type=int, default=None, help="default: goalscene run's loop budget")
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--csv", default=None, help="append the rows to this CSV file")
    p.add_argument("--runs", default=None, help="keep each run's folder under this directory")
    args = p.parse_args(argv)
    if args.csv and (problem := csv_header_problem(Path(args.csv))):
        p.error(problem)  # before the runs, not after them

    from goalscene.execution.commands import RUN_ITERATIONS, RUN_PARTICLES
    from goalscene.execution.run import run_scene

    scenes = args.scenes.split(",") if args.scenes else default_scenes()
    seeds = [int(s) for s in args.seeds.split(",")]
    options: dict = {}
    if args.estimator == "particle-filter":
        options = {"particles": args.particles or RUN_PARTICLES, "iterations": args.iterations or RUN_ITERATIONS}
    tmp = tempfile.TemporaryDirectory(prefix="bench-run-") if args.runs is None else None
    runs = Path(args.runs) if args.runs else Path(tmp.name)  # type: ignore[union-attr]
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
    machine = f"{platform.node()} {platform.processor() or platform.machine()}"
    code = code_version()
    print(" ".join(f"{c:>12}" for c in COLUMNS[:-1]) + "  reason", flush=True)
    rows = []
    for scene in scenes:
        for seed in seeds:
            result = run_scene(
                scene,
                seed=seed,
                device=args.device,
                estimator=args.estimator,
                estimator_options=options,
                out=runs / f"{scene}-seed{seed}",
            )
            r = row(result, seed, runs / f"{scene}-seed{seed}")
            rows.append(r)
            print(" ".join(f"{r[c]!s:>12}" for c in COLUMNS[:-1]) + f"  {r['reason']}", flush=True)
    ok = sum(r["success"] for r in rows)
    print(
        f"# {ok}/{len(rows)} runs reached the goal ({100 * ok / max(1, len(rows)):.0f} %); estimator "
        f"{args.estimator} {options or ''} on {args.device}; {machine}; code {code or '?'}; {stamp}"
    )
    if args.csv:
        path = Path(args.csv)
        new = not path.exists() or path.stat().st_size == 0
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
            if new:
                w.writeheader()
            for r in rows:
                w.writerow(
                    {
                        **r,
                        "estimator": f"{args.estimator} {options or ''}".strip(),
                        "device": args.device,
                        "machine": machine,
                        "code": code,
                        "stamp": stamp,
                    }
                )
    if tmp is not None:
        tmp.cleanup()
    return 0 if ok == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
