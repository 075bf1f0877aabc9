"""The grasping subcommand: `goalscene grasps ESTIMATE_OR_SCENE`.

A thin wrapper over `goalscene.grasping`: ranks every movable's grasp candidates (or one
object's), finds each one's first feasible grasp, prints the ranked tables (or JSON) and writes a
Figure-3-style PNG. The input is a `perceive` estimate (JSON; `--models` names the folder of its
meshes, `<object>.obj|.ply|.stl`) or a goal scene (a shipped name or a .pddl path; its initial
world is used). An estimate whose world is the fitted support plane (its objects' lowest points
at z = 0, as `perceive` writes for a frame without a camera pose), and a goal scene written in
that frame (`frame = "support"`), get a Fetch placed facing the objects
(`grasping.world.facing_robot`); otherwise the world is the robot's base frame.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from goalscene.perception.commands import non_negative_int

SUPPORT_FRAME_TOLERANCE = 0.03  # [m] lowest points this close to z = 0: the world is the support plane's


def register(subparsers) -> None:
    p = subparsers.add_parser("grasps", help="rank grasp candidates (the seed's GPS) and find the first feasible one")
    p.add_argument(
        "input", metavar="ESTIMATE_OR_SCENE", help="a perceive estimate (.json), or a goal scene name or .pddl"
    )
    p.add_argument(
        "--object", action="append", metavar="O", help="only this object (repeatable; default every movable)"
    )
    p.add_argument("--last", metavar="O", help="the last object the plan picks (its S_dobj is 1)")
    p.add_argument(
        "--gone",
        action="append",
        default=[],
        metavar="O",
        help="an object already taken away (repeatable): not counted",
    )
    p.add_argument("--top", type=_positive, default=10, metavar="K", help="rows shown per object (default 10)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--models", type=Path, metavar="DIR", help="the estimate's meshes, DIR/<object>.obj|.ply|.stl")
    p.add_argument(
        "--png", type=Path, help="where the picture goes (default: beside the estimate, or ./<scene>-grasps.png)"
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the IK restarts (>= 0, default 0)")
    p.add_argument(
        "--cache",
        type=Path,
        default=None,
        metavar="DIR",
        help="keep generated LGPs here, per model content (default $XDG_CACHE_HOME/goalscene/lgp, or ~/.cache/...)",
    )
    p.add_argument("--no-cache", action="store_true", help="keep generated LGPs in memory only")
    p.set_defaults(func=cmd_grasps)


def cache_dir(args) -> Path | None:
    """Where generated LGPs are kept between runs: `--cache`, else the user's cache folder."""
    import os

    from goalscene.perception.frames import make_folder

    if args.no_cache:
        return None
    if args.cache is not None:
        return make_folder(args.cache, "cannot keep LGPs in --cache")
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "goalscene" / "lgp"


def _positive(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if k < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {k}")
    return k


def load_world(arg: str, models: Path | None):
    """(Scene, T_world_base, hand-picked grasp rows by object, label, default PNG path, note)."""
    from goalscene.domain.errors import InputFileError, SceneFormatError, UsageError
    from goalscene.domain.types import Pose

    path = Path(arg)
    if models is not None and not models.is_dir():
        raise InputFileError(f"--models {models}: no such folder")
    if path.suffix != ".json" and models is not None:
        raise UsageError("--models is for an estimate (.json); a goal scene names its own meshes")
    if path.suffix == ".json":
        if models is None:
            raise UsageError("an estimate needs --models DIR (the folder of its objects' meshes)")
        from goalscene.domain.fileio import parse_json, read_text
        from goalscene.domain.types import ObjectRole
        from goalscene.grasping.world import facing_robot, lowest_and_footprint, scene_from_estimate
        from goalscene.perception.plugin import estimate_from_dict

        data = parse_json(read_text(path), path)
        if not isinstance(data, dict):
            raise SceneFormatError(f"{path}: expected a JSON object (a `goalscene perceive` estimate)")
        estimate = estimate_from_dict(data, source=str(path))
        if not estimate.objects:
            raise SceneFormatError(f"{path}: the estimate has no objects")
        scene = scene_from_estimate(estimate, _model_geometries(estimate, models))
        low, _, _ = lowest_and_footprint([o for o in scene.objects if o.role is ObjectRole.MOVABLE])
        if abs(low) <= SUPPORT_FRAME_TOLERANCE:
            T_wb = facing_robot(scene, estimate.T_world_camera.rotation[:, 2])
            note = "the estimate's world is its support plane: the Fetch is placed facing the objects"
        else:
            T_wb, note = Pose.identity(), ""
        return scene, T_wb, {}, path.name, path.with_suffix(".grasps.png"), note
    import numpy as np

    from goalscene.domain.scenefile import load_goal_scene
    from goalscene.problems import resolve_problem

    gs = load_goal_scene(resolve_problem(arg))
    hand_picked = {name: np.array(rows) for name, rows in gs.grasps.items()}
    T_wb, note = Pose.identity(), ""
    if gs.frame == "support":
        from goalscene.grasping.world import SUPPORT_FRAME_VIEW, facing_robot

        T_wb = facing_robot(gs.initial, SUPPORT_FRAME_VIEW)
        note = "the scene is in its support plane's frame: the Fetch is placed facing the objects"
    return gs.initial, T_wb, hand_picked, gs.name, Path(f"{gs.name}-grasps.png"), note


def _model_geometries(estimate, models: Path) -> dict:
    from goalscene.domain.errors import InputFileError
    from goalscene.domain.types import Geometry, ShapeKind

    out = {}
    for o in estimate.objects:
        found = [models / f"{o.name}{ext}" for ext in (".obj", ".ply", ".stl") if (models / f"{o.name}{ext}").is_file()]
        if not found:
            raise InputFileError(f"no mesh {o.name}.obj|.ply|.stl in {models}")
        out[o.name] = Geometry(ShapeKind.MESH, mesh=found[0])
    return out


def _approach_word(a, up) -> str:
    c = float(a @ up)
    return "top" if c < -0.8 else "below" if c > 0.8 else "side" if abs(c) < 0.3 else "slant"


def _rows(ranking, chosen, top: int) -> list[dict]:
    status = {r.rank: r.reason for r in (chosen.rejected if chosen is not None else ())}
    show = list(range(min(top, len(ranking))))
    if chosen is not None and chosen.rank >= top:
        show.append(chosen.rank)
    rows = []
    for k in show:
        a = ranking.approach(k)
        if chosen is not None and k == chosen.rank:
            st = "chosen"
        else:
            st = status.get(k, "not tried")
        rows.append(
            {
                "rank": k + 1,
                "gps": float(ranking.gps[k]),
                "s_dsupp": float(ranking.terms[k, 0]),
                "s_dobj": float(ranking.terms[k, 1]),
                "s_h": float(ranking.terms[k, 2]),
                "approach": a.round(4).tolist(),
                "approach_kind": _approach_word(a, ranking.support.normal),
                "width": float(ranking.widths[k]),
                "status": st,
            }
        )
    return rows


def _print_table(ranking, chosen, rows: list[dict], error: str) -> None:
    last = ", last picked" if ranking.last else ""
    sup = ranking.support.name or "a plane"
    print(f"{ranking.object}: {len(ranking)} candidates at {len(set(ranking.lgp.tolist()))} LGPs, on {sup}{last}")
    print(f"  {'rank':>4} {'GPS':>6} {'S_dsupp':>7} {'S_dobj':>6} {'S_H':>5}  {'approach':24} {'width':>6}  status")
    for r in rows:
        a = " ".join(f"{v:+.2f}" for v in r["approach"])
        print(
            f"  {r['rank']:>4} {r['gps']:6.3f} {r['s_dsupp']:7.3f} {r['s_dobj']:6.3f} {r['s_h']:5.3f}  "
            f"{r['approach_kind']:5} {a:18} {1000 * r['width']:4.0f}mm  {r['status']}"
        )
    if error:
        print(f"  -> {error}")


def _chosen_json(c) -> dict | None:
    if c is None:
        return None
    return {
        "rank": c.rank + 1,
        "gps": c.grasp.score,
        "terms": list(c.grasp.terms),
        "width": c.grasp.width,
        "opening": c.opening,
        "T_object_gripper": c.grasp.T_object_gripper.to_list(),
        "T_base_gripper": c.T_base_gripper.to_list(),
        "T_base_pregrasp": c.T_base_pregrasp.to_list(),
        "q_pregrasp": c.q_pregrasp.tolist(),
        "q_grasp": c.q_grasp.tolist(),
    }


def cmd_grasps(args) -> int:
    import numpy as np

    from goalscene.domain.errors import GraspError, UnknownObjectError, UsageError, choices_message
    from goalscene.domain.fileio import check_not_inputs, check_writable
    from goalscene.domain.scenefile import sidecar_path
    from goalscene.domain.types import Scene
    from goalscene.grasping import first_feasible, rank_grasps, world_checker
    from goalscene.grasping.gripper import PRESHAPE_CLEARANCE, GripperSpec

    preshaped = GripperSpec(clearance=PRESHAPE_CLEARANCE)  # the fingers as `run` opens them for a grasp
    from goalscene.grasping.figure import write_figure
    from goalscene.grasping.ranking import movable_names
    from goalscene.perception.frames import make_folder

    if args.last is not None and args.last in args.gone:
        raise UsageError(f"--last {args.last} contradicts --gone {args.last}: an object taken away is not picked last")
    cache = cache_dir(args)
    if args.png is not None:  # checked before the ranking, not after it
        check_writable(args.png)
        make_folder(args.png.parent, f"cannot write {args.png}")
    scene, T_wb, hand_picked, label, default_png, note = load_world(args.input, args.models)
    inputs = [Path(args.input), *[o.geometry.mesh for o in scene.objects if o.geometry.mesh is not None]]
    if Path(args.input).suffix != ".json":  # a goal scene, by path or by name
        from goalscene.problems import resolve_problem

        problem = resolve_problem(args.input)
        inputs += [problem, sidecar_path(problem)]
    if args.models is not None:
        inputs += [p for p in args.models.iterdir() if p.is_file()]
    check_not_inputs([args.png or default_png], inputs, "--png")
    for n in [*(args.object or []), *args.gone, *([args.last] if args.last else [])]:
        scene.get(n)  # UnknownObjectError listing the objects
    present = [n for n in movable_names(scene) if n not in args.gone]
    names = args.object or present
    for n in names:
        if n not in present:
            raise UnknownObjectError(choices_message("movable object still present", n, present))
    checker = world_checker(Scene(tuple(o for o in scene.objects if o.name not in args.gone)), T_wb)
    rankings, chosen, report, failures = [], {}, [], []
    for name in names:
        ranking = rank_grasps(
            scene,
            name,
            T_world_base=T_wb,
            last=name == args.last,
            present=present,
            hand_picked=hand_picked,
            cache_dir=cache,
        )
        rankings.append(ranking)
        c, error = None, ""
        try:
            c = first_feasible(ranking, checker, np.random.default_rng(args.seed), gripper=preshaped)
            chosen[name] = c
        except GraspError as exc:
            error = str(exc)
            failures.append(exc)
        rows = _rows(ranking, c, args.top)
        report.append(
            {
                "object": name,
                "support": ranking.support.name,
                "last": ranking.last,
                "chosen": _chosen_json(c),
                "candidates": rows,
                "error": error,
            }
        )
        if not args.json:
            _print_table(ranking, c, rows, error)
    png = args.png or default_png
    write_figure(png, rankings, chosen, title=label)
    if args.json:
        print(json.dumps({"input": args.input, "png": str(png), "objects": report}, indent=2))
    else:
        if note:
            print(f"goalscene: note: {note}", file=sys.stderr)
        print(f"picture: {png}")
    if failures:
        raise GraspError(
            failures[0].args[0]
            if len(failures) == 1
            else f"{len(failures)} objects have no feasible grasp: {failures[0]}"
        )
    return 0
