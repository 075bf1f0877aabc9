"""`goalscene eval-pose`: ADD / ADD-S of an estimator on recorded frames and seeded synthetic
scenes (a table, a CSV), or on every target image of a BOP split (the BOP challenge CSV, recall
and AUC per object)."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from goalscene.perception.cmd_options import (
    budget_cut,
    check_device,
    check_unique_objects,
    data_notes,
    estimator_from_args,
    run_estimator,
)
from goalscene.perception.frames import atomic_write


def evaluate(frames: list, est, *, objects=None, seed: int = 0, quiet: bool = True) -> list[dict]:
    """Rows (frame, object, add, add_s, ok, seconds, cut) of `est` on (label, Frame) pairs; `cut`: the
    stage a time budget cut ("": none)."""
    import time

    from goalscene.domain.errors import UnknownObjectError, choices_message
    from goalscene.perception.frames import load_meshes
    from goalscene.perception.metrics import pose_errors

    rows = []
    for label, frame in frames:
        names = list(objects) if objects else list(frame.ground_truth)
        for n in names:
            if n not in frame.ground_truth:
                raise UnknownObjectError(choices_message("object with ground truth", n, list(frame.ground_truth)))
        t = time.perf_counter()
        estimate = run_estimator(est, frame, names, seed, quiet, label)
        dt = time.perf_counter() - t
        for r in pose_errors(estimate, frame, load_meshes(frame, names)):
            rows.append({"frame": label, **r, "seconds": dt, "cut": budget_cut(est)})
    return rows


def synthetic_frames(n: int, seed: int, workdir: Path, ycb_models: Path | None = None) -> list:
    """`n` seeded synthetic (label, Frame) pairs, scene i from numpy's default_rng([seed, i])."""
    import numpy as np
    import trimesh

    from goalscene.perception.synthetic import synthetic_frame

    ycb = None
    if ycb_models is not None:
        from goalscene.domain.errors import InputFileError

        files = sorted(Path(ycb_models).glob("*.obj")) + sorted(Path(ycb_models).glob("*.ply"))
        if not files:
            raise InputFileError(f"no .obj/.ply meshes in {ycb_models}")
        ycb = {f.stem: trimesh.load(f, force="mesh", process=False) for f in files}
    out = []
    for i in range(n):
        frame = synthetic_frame(
            np.random.default_rng([seed, i]), Path(workdir) / f"synth_{seed}_{i:03d}", ycb_meshes=ycb
        )
        out.append((f"synth-{seed}-{i:03d}", frame))
    return out


def format_table(rows: list[dict]) -> str:
    lines = [f"{'frame':28s} {'object':22s} {'ADD [mm]':>9s} {'ADD-S [mm]':>11s} {'<1cm':>5s} {'time [s]':>9s}"]
    for r in rows:
        lines.append(
            f"{r['frame']:28s} {r['object']:22s} {r['add'] * 1000:9.1f} {r['add_s'] * 1000:11.1f} "
            f"{'yes' if r['ok'] else 'no':>5s} {r['seconds']:9.1f}"
        )
    if rows:
        ok = sum(r["ok"] for r in rows)
        lines.append(f"ADD-S < 1 cm: {ok}/{len(rows)} objects ({100.0 * ok / len(rows):.0f} %)")
        cut = sorted({r["frame"] for r in rows if r.get("cut")})
        if cut:
            lines.append(f"cut by the time budget: {len(cut)} of {len({r['frame'] for r in rows})} frames")
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict]) -> None:
    import csv

    def w(p: Path) -> None:
        with p.open("w", newline="") as fh:
            wr = csv.DictWriter(
                fh, fieldnames=["frame", "object", "add", "add_s", "ok", "seconds", "cut"], extrasaction="ignore"
            )
            wr.writeheader()
            wr.writerows(rows)

    atomic_write(path, w)


def cmd_eval_pose(args) -> int:
    from goalscene.domain.errors import UsageError
    from goalscene.domain.fileio import check_writable, make_folder
    from goalscene.perception.frames import check_outputs, load_frame

    check_device(args.device)
    check_unique_objects(args.objects)
    if args.csv is not None:  # a folder in the way is found before the estimates, not after them
        check_writable(args.csv)
    if args.split is not None:
        return _eval_bop(args)
    if args.targets is not None:
        raise UsageError("--targets needs --split (a BOP dataset folder and its split)")
    if not args.frames and args.synthetic <= 0:
        raise UsageError("nothing to evaluate: give frames and/or --synthetic N (N >= 1)")
    if args.workdir is not None:
        make_folder(args.workdir, "cannot create the --workdir folder")
    with data_notes():
        frames = [(str(f), load_frame(f)) for f in args.frames]
    for _, frame in frames if args.csv is not None else ():
        check_outputs(frame, args.csv, option="--csv")
    est = estimator_from_args(args)
    with tempfile.TemporaryDirectory(prefix="goalscene-synth-") as tmp:
        if args.synthetic > 0:
            frames += synthetic_frames(args.synthetic, args.seed, args.workdir or Path(tmp), args.ycb_models)
        rows = evaluate(frames, est, objects=args.objects, seed=args.seed, quiet=args.quiet)
    print(format_table(rows))
    if args.csv is not None:
        write_csv(args.csv, rows)
    return 0


def format_bop_summary(errors: list[dict]) -> str:
    """Per BOP object and overall: instances, recall of ADD-S < 1 cm and < 2 cm, ADD-S AUC (0-10 cm)."""
    from goalscene.perception.metrics import summarize

    lines = [f"{'object':12s} {'n':>5s} {'ADD-S<1cm':>10s} {'ADD-S<2cm':>10s} {'AUC':>7s}"]
    for key, m in summarize(errors, key="obj_id").items():
        name = key if key == "all" else f"obj_{int(key):06d}"
        lines.append(
            f"{name:12s} {int(m['n']):5d} {100 * m['recall_1cm']:9.1f}% {100 * m['recall_2cm']:9.1f}% "
            f"{100 * m['auc']:6.1f}%"
        )
    return "\n".join(lines)


def _eval_bop(args) -> int:
    """`eval-pose DATASET --split NAME`: every target image, a BOP CSV, recall and AUC."""
    from tqdm import tqdm

    from goalscene.domain.errors import UsageError
    from goalscene.perception.bop import dataset_targets
    from goalscene.perception.bop_eval import evaluate_split, write_bop_csv

    if len(args.frames) != 1 or args.synthetic or args.objects:
        raise UsageError("--split takes one BOP dataset folder, and no --synthetic or --objects")
    dataset = Path(args.frames[0]).resolve()
    if args.csv is not None and any(
        Path(args.csv).resolve().is_relative_to(dataset / part) for part in (args.split, "models")
    ):
        raise UsageError(f"--csv {args.csv}: write the results outside the dataset's {args.split}/ and models/ folders")
    with data_notes():
        targets = dataset_targets(args.frames[0], args.split, args.targets)
    if not targets:
        from goalscene.domain.errors import SceneFormatError

        raise SceneFormatError(f"{args.frames[0]}: its {args.split} split has no image with targets or ground truth")
    est = estimator_from_args(args)
    bar = tqdm(total=len(targets), desc="images", unit="image", file=sys.stderr, disable=args.quiet, position=0)

    cut: list[str] = []  # the images whose estimate the time budget cut

    def run(frame, names, label):
        estimate = run_estimator(est, frame, names, args.seed, args.quiet, label, position=1)
        if budget_cut(est):
            cut.append(label)
        return estimate

    def progress(done: int, total: int, label: str) -> None:
        bar.total = total
        bar.update(done - bar.n)

    try:
        with data_notes():
            result = evaluate_split(args.frames[0], args.split, run, targets=targets, progress=progress)
    finally:
        bar.close()
    if args.csv is not None:
        write_bop_csv(args.csv, result.results)
    print(f"{result.images} images, {len(result.results)} estimates" + (f", written to {args.csv}" if args.csv else ""))
    if cut:
        print(f"cut by the time budget: {len(cut)} of {result.images} images")
    if result.errors:
        print(format_bop_summary(list(result.errors)))
    else:
        print("no ground truth in this split: no recall computed")
    return 0
