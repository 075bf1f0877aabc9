"""ADD-S of a pose estimator on the v2 synthetic benchmark, per category (perception.synthetic_v2).

    .venv/bin/python -m bench.pose_v2 --scenes 3 --particles 50 --iterations 20   # a smoke run
    .venv/bin/python -m bench.pose_v2 --scenes 50 --write-frames .gpu/v2_50       # frames to carry (open3d)
    python3 -m bench.pose_v2 --frames .gpu/v2_50 --device cuda:0                  # on a GPU (no open3d)

Scene i is recipe RECIPES[i % 10] from seed stream [2, seed, i], so any multiple of 10 scenes has
the fixed mix (3 in 10 with an object < 30 % visible, 3 with distractors, 2 with a border cut,
2 with 6-8 objects). Prints one row per category of modelled object (visible fraction, size,
distractors in the scene, border cut, number of objects, sensor, container) with the recall of
ADD-S < 1 cm and < 2 cm and the ADD-S AUC, then all objects; with $OUT set, also
$OUT/pose_v2.json (every object's row and the table).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

ORDER = ("< 30 %", "30-60 %", ">= 60 %", "< 8 cm", "8-15 cm", ">= 15 cm", "no", "yes", "2-5", "6-8")


def categories(label, scene) -> dict[str, str]:
    """The table's categories of one modelled object (`ObjectLabel`) of a scene (`SceneLabels`)."""
    v, s = label.visible_fraction, label.size
    return {
        "visible": "< 30 %" if v < 0.3 else ("30-60 %" if v < 0.6 else ">= 60 %"),
        "size": "< 8 cm" if s < 0.08 else ("8-15 cm" if s < 0.15 else ">= 15 cm"),
        "distractors": "yes" if scene.distractors else "no",
        "border cut": "yes" if label.truncated else "no",
        "objects": "6-8" if scene.many else "2-5",
        "sensor": scene.sensor,
        "in container": "yes" if label.in_container else "no",
        "stacked": "yes" if label.stacked else "no",
    }


def write_scenes(scenes, folder: Path) -> None:
    """Each (name, frame, labels) as a frame folder with its meshes and a labels.json."""
    from goalscene.perception.frames import write_frame

    for name, frame, labels in scenes:
        write_frame(frame, folder / name)
        (folder / name / "labels.json").write_text(json.dumps(labels.to_dict(), indent=1))


def read_scenes(folder: Path) -> list:
    from goalscene.perception.frames import read_frame
    from goalscene.perception.synthetic_v2 import SceneLabels

    out = []
    for d in sorted(p for p in folder.iterdir() if (p / "labels.json").is_file()):
        out.append((d.name, read_frame(d), SceneLabels.from_dict(json.loads((d / "labels.json").read_text()))))
    return out


def table(rows: list[dict]) -> str:
    from goalscene.perception.metrics import summarize

    lines = [f"{'category':14s} {'value':12s} {'n':>4s} {'ADD-S<1cm':>10s} {'ADD-S<2cm':>10s} {'AUC':>6s}"]
    if not rows:
        return "\n".join([*lines, "no objects"])
    for cat in rows[0]["categories"]:
        stats = summarize([{**r, "cat": r["categories"][cat]} for r in rows], key="cat")
        for value, m in sorted(stats.items(), key=lambda kv: (ORDER.index(kv[0]) if kv[0] in ORDER else 99, kv[0])):
            if value != "all":
                lines.append(
                    f"{cat:14s} {value:12s} {int(m['n']):4d} {100 * m['recall_1cm']:9.1f}% "
                    f"{100 * m['recall_2cm']:9.1f}% {100 * m['auc']:5.1f}%"
                )
    m = summarize(rows)["all"]
    lines.append(
        f"{'all':14s} {'':12s} {int(m['n']):4d} {100 * m['recall_1cm']:9.1f}% {100 * m['recall_2cm']:9.1f}% "
        f"{100 * m['auc']:5.1f}%"
    )
    return "\n".join(lines)


def parse_options(items: list[str]) -> dict[str, object]:
    """FIELD=VALUE strings as a dict, each value read as None, a bool, an int or a float (else the string)."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--option wants FIELD=VALUE, got {item!r}")
        value: object = text
        if text in ("None", "True", "False"):
            value = {"None": None, "True": True, "False": False}[text]
        else:
            for kind in (int, float):
                try:
                    value = kind(text)
                    break
                except ValueError:
                    pass
        out[key] = value
    return out


def _write(args: argparse.Namespace, rows: list[dict]) -> str:
    """The table of `rows`, also written with them to $OUT/pose_v2.json where OUT is set."""
    text = table(rows)
    if os.environ.get("OUT"):
        out = Path(os.environ["OUT"]) / "pose_v2.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()}, "rows": rows, "table": text}))
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=10, help="v2 scenes to generate (default 10)")
    ap.add_argument("--seed", type=int, default=0, help="the benchmark's seed (scenes) and the estimator's")
    ap.add_argument("--image-scale", type=float, default=1.0, help="render at this scale of 640x480 (default 1)")
    ap.add_argument("--ycb-models", type=Path, default=None, help="YCB meshes to mix in (e.g. data/ycbv/models)")
    ap.add_argument("--write-frames", type=Path, default=None, help="write the scenes here and stop")
    ap.add_argument("--frames", type=Path, default=None, help="read scenes written by --write-frames")
    ap.add_argument("--estimator", default="particle-filter")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--particles", type=int, default=None)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--resolution", type=float, default=None)
    ap.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a FilterParams field for an A/B run, e.g. min_visible=0.05 (repeatable; int, float, bool, None)",
    )
    ap.add_argument("--only", default=None, help="only the scenes whose name contains one of these (comma-separated)")
    args = ap.parse_args(argv)

    import tempfile

    import numpy as np

    from goalscene.perception.commands import configure_warp
    from goalscene.perception.frames import load_meshes
    from goalscene.perception.metrics import pose_errors
    from goalscene.perception.plugin import load_estimator

    tmp = tempfile.TemporaryDirectory(prefix="pose-v2-")
    if args.frames is not None:
        scenes = read_scenes(args.frames)
    else:
        import trimesh

        from goalscene.perception.synthetic_v2 import v2_scenes

        ycb = None
        if args.ycb_models is not None:
            files = sorted(args.ycb_models.glob("*.obj")) + sorted(args.ycb_models.glob("*.ply"))
            ycb = {f.stem: trimesh.load(f, force="mesh", process=False) for f in files}
        work = args.write_frames or Path(tmp.name)
        scenes = v2_scenes(args.scenes, args.seed, work, ycb_meshes=ycb, image_scale=args.image_scale)
        if args.write_frames is not None:
            write_scenes(scenes, args.write_frames)
            print(f"{len(scenes)} scenes written to {args.write_frames}")
            return 0
    opts = {"particles": args.particles, "iterations": args.iterations, "resolution": args.resolution}
    opts.update(parse_options(args.option))
    if args.only is not None:
        keep = [w for w in args.only.split(",") if w]
        scenes = [s for s in scenes if any(w in s[0] for w in keep)]
    opts = {k: v for k, v in opts.items() if v is not None} if args.estimator == "particle-filter" else {}
    configure_warp(quiet=True)  # stdout for the table
    est = load_estimator(args.estimator, device=args.device, **opts)
    rows: list[dict] = []
    for name, frame, labels in scenes:
        names = [o.name for o in labels.objects]
        t0 = time.perf_counter()
        estimate = est.estimate(frame, names, np.random.default_rng(args.seed))
        seconds = time.perf_counter() - t0
        by_name = {o.name: o for o in labels.objects}
        errs = pose_errors(estimate, frame, load_meshes(frame, names))
        for r in errs:
            rows.append(
                {
                    "scene": name,
                    **r,
                    "seconds": seconds,
                    "score": float(estimate.score),
                    "categories": categories(by_name[r["object"]], labels),
                }
            )
        ok = sum(r["ok"] for r in errs)
        print(f"{name:34s} {ok}/{len(errs)} < 1 cm  {seconds:7.1f} s", flush=True)
        _write(args, rows)  # after every scene: a run cut off by a time limit keeps what it measured
    print(_write(args, rows))
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
