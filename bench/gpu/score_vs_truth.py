"""Search or model? Each estimate's constrained score against the ground truth's, per frame and budget.

    python3 bench/gpu/score_vs_truth.py cuda:0 100x60,625x400 FRAME_DIR...

A wrong estimate that scores below the truth is the search's failure (the filter never reached the
truth's basin); one that scores above it is the model's (the likelihood prefers the wrong scene).
Prints a JSON row per (frame, budget); with $OUT set, also $OUT/diag.json.
"""

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from goalscene.perception.filter import ParticleFilterEstimator
from goalscene.perception.frames import load_meshes, read_frame
from goalscene.perception.metrics import add_s, model_points


def main() -> None:
    device = sys.argv[1]
    configs = [tuple(int(v) for v in c.split("x")) for c in sys.argv[2].split(",")]
    rows = []
    for folder in sys.argv[3:]:
        frame = read_frame(Path(folder))
        names = tuple(n for n in frame.ground_truth if n in frame.model_paths)
        meshes = load_meshes(frame, names)
        for particles, iterations in configs:
            est = ParticleFilterEstimator(device=device, particles=particles, iterations=iterations)
            t = time.perf_counter()
            out = est.estimate(frame, names, np.random.default_rng(0))
            wall = time.perf_counter() - t
            pf, res = est.last_filter, est.last_result
            assert pf is not None and res is not None
            T_truth = np.stack([frame.ground_truth[n].matrix for n in names])[None]
            T_est = res.T_camera_objects[None]
            errors = {
                n: round(1000 * add_s(out.get(n).T_camera_object, frame.ground_truth[n], model_points(meshes[n])), 1)
                for n in names
            }
            row = {
                "frame": Path(folder).name,
                "P": particles,
                "N": iterations,
                "wall": round(wall, 2),
                "score": round(float(res.score), 2),
                "rescored": round(float(pf.constrained(T_est, pf.score(T_est))[0]), 2),
                "truth": round(float(pf.constrained(T_truth, pf.score(T_truth))[0]), 2),
                "truth_raw": round(float(pf.score(T_truth)[0]), 2),
                "stages": {k: round(v, 2) for k, v in res.stages.items()},
                "add_s": errors,
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    if os.environ.get("OUT"):
        Path(os.environ["OUT"], "diag.json").write_text(json.dumps(rows))


if __name__ == "__main__":
    main()
