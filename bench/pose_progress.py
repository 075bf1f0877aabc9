"""How honest the filter's progress is: each report's predicted end against the real one.

    .venv/bin/python -m bench.pose_progress                     # CPU, YCB-Video 000001, the device's defaults
    source bench/gpu/namespace.sh && python3 -m bench.pose_progress --device cuda:0

The filter reports `done / total` in iteration-equivalents over every stage (`filter.budget.
WorkMeter`); a progress bar extrapolates the elapsed time linearly: predicted end = elapsed x
total / done. Printed per report: seconds since the estimate began, the stage, done / total and
the predicted end; at the end, the real end and, per stage, how far the predictions made during it
were off (median and worst |predicted - real| / real). With --budget, the estimate is cut and the
reports run against the clock. Runs with only numpy, scipy, warp and trimesh importable. Results
also go to $OUT/pose_progress.json if $OUT is set.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

YCBV = Path(__file__).resolve().parents[1] / "data" / "ycbv" / "000001"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--frame", type=Path, default=YCBV)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--particles", type=int, default=None, help="default: the device's (FilterParams.for_device)")
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--budget", type=float, default=None, help="time budget [s] (default: none)")
    args = ap.parse_args(argv)

    from bench.pose import _machine
    from goalscene.perception.filter import ParticleFilterEstimator
    from goalscene.perception.frames import read_frame

    frame = read_frame(args.frame)
    names = list(frame.ground_truth)
    options = {"particles": args.particles, "iterations": args.iterations, "budget": args.budget}
    ParticleFilterEstimator(device=args.device, particles=12, iterations=2).estimate(
        frame, names, np.random.default_rng(0)
    )  # warm-up: kernel compilation, graph capture
    reports: list[dict] = []
    t0 = time.perf_counter()

    def progress(done: int, total: int, score: float, *, stage: str = "") -> None:
        t = time.perf_counter() - t0
        reports.append({"t": t, "done": done, "total": total, "stage": stage, "end": t * total / max(done, 1)})

    est = ParticleFilterEstimator(device=args.device, **{k: v for k, v in options.items() if v is not None})
    est.estimate(frame, names, np.random.default_rng(args.seed), progress=progress)
    end = time.perf_counter() - t0
    print(f"# bench.pose_progress on {_machine(args.device)}, device {args.device}, options {options}")
    for r in reports:
        print(f"{r['t']:7.2f} s  {r['stage']:28s} {r['done']:5d}/{r['total']:5d}  predicted end {r['end']:7.2f} s")
    print(f"real end {end:.2f} s; stages { ({k: round(v, 2) for k, v in est.last_result.stages.items()}) }")
    summary = {}
    for stage in dict.fromkeys(r["stage"] for r in reports[:-1] if r["done"] > 0):
        off = [abs(r["end"] - end) / end for r in reports[:-1] if r["stage"] == stage and r["done"] > 0]
        summary[stage] = {"reports": len(off), "median_off": float(np.median(off)), "worst_off": float(max(off))}
        print(
            f"  {stage:28s} {len(off):4d} reports: predicted end off by {100 * np.median(off):5.1f} % "
            f"(median), {100 * max(off):5.1f} % (worst)"
        )
    if os.environ.get("OUT"):
        out = Path(os.environ["OUT"])
        out.mkdir(parents=True, exist_ok=True)
        record = {"device": args.device, "options": options, "end": end, "reports": reports, "summary": summary}
        (out / "pose_progress.json").write_text(json.dumps(record, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
