"""`goalscene ground`: a recorded frame (or an earlier estimate) grounded into a PDDL problem.

A thin wrapper over `grounding.ground`: run the perception plugin on FRAME (perceive's options)
or read `--poses`, ground the estimate for the goal scene `--goal`, and write DIR/problem.pddl,
DIR/problem.scene.toml and DIR/problem.png (the scene graph over the observed depth).
`goalscene plan DIR/problem.pddl` plans it.
"""

from __future__ import annotations

import sys
from pathlib import Path

from goalscene.perception.commands import add_estimator_options, estimator_from_args, run_estimator


def register(subparsers) -> None:
    p = subparsers.add_parser("ground", help="ground a frame's objects into the PDDL problem of a goal scene")
    p.add_argument("frame", help="a frame folder (frame.json + depth), or BOP_SCENE_DIR:IMAGE_ID")
    p.add_argument("--goal", required=True, help="the goal scene: problems/NAME.pddl or a shipped scene's name")
    p.add_argument("--out", required=True, type=Path, help="the folder for problem.pddl, its sidecar and a PNG")
    p.add_argument("--poses", type=Path, default=None, help="ground this `perceive` estimate (JSON) instead")
    add_estimator_options(p)
    p.set_defaults(func=cmd_ground)


def _read_estimate(path: Path):
    from goalscene.domain.errors import SceneFormatError
    from goalscene.domain.fileio import parse_json, read_text
    from goalscene.perception.plugin import estimate_from_dict

    data = parse_json(read_text(path), path)
    if not isinstance(data, dict):
        raise SceneFormatError(f"{path}: expected a JSON object (a `goalscene perceive` estimate)")
    return estimate_from_dict(data, source=str(path))


def _models_to_perceive(goal_scene) -> list[str]:
    """The perception models of the goal scene's movables, once each."""
    from goalscene.domain.errors import PerceptionError
    from goalscene.domain.types import ObjectRole

    models: dict[str, list[str]] = {}
    for o in goal_scene.initial.objects:
        if o.role is ObjectRole.MOVABLE:
            models.setdefault(goal_scene.model_of(o.name), []).append(o.name)
    for model, objs in models.items():
        if len(objs) > 1:
            raise PerceptionError(
                f"objects {', '.join(objs)} share model {model!r}: the estimator takes each model once; "
                "estimate them elsewhere and pass --poses"
            )
    return list(models)


def cmd_ground(args) -> int:
    from goalscene.domain.fileio import check_not_inputs, check_writable
    from goalscene.domain.scenefile import load_goal_scene, sidecar_path
    from goalscene.perception.frames import check_outputs, load_frame
    from goalscene.perception.grounding import GroundedProblem, ground
    from goalscene.perception.grounding.drawing import scene_graph_png
    from goalscene.problems import resolve_problem

    goal_scene = load_goal_scene(resolve_problem(args.goal))
    png = args.out / "problem.png"
    for path in (*GroundedProblem.paths(args.out), png):  # a folder in the way: before any perception
        check_writable(path)
    frame = load_frame(args.frame)
    outputs = (*GroundedProblem.paths(args.out), png)
    check_outputs(frame, *outputs)
    meshes = [o.geometry.mesh for o in goal_scene.initial.objects if o.geometry.mesh is not None]
    goal = resolve_problem(args.goal)
    check_not_inputs(outputs, [goal, sidecar_path(goal), *meshes, *([args.poses] if args.poses else [])])
    if args.poses is not None:
        estimate = _read_estimate(args.poses)
    else:
        names = _models_to_perceive(goal_scene)
        estimate = run_estimator(estimator_from_args(args), frame, names, args.seed, args.quiet, label="ground")
    which = "world" if frame.T_world_camera is not None else "support"
    problem = ground(estimate, goal_scene, frame=which)
    picture = scene_graph_png(problem, frame.depth, frame.intrinsics, estimate.T_world_camera)
    pddl, sidecar = problem.write(args.out, extra=[(png, lambda p: p.write_bytes(picture))])
    for w in problem.warnings:
        print(f"goalscene: warning: {w}", file=sys.stderr)
    print(f"{pddl}: {len(problem.init)} facts, {len(problem.new_poses)} new pose symbols, frame {problem.frame}")
    print(f"{sidecar}\n{png}")
    return 0
