"""`goalscene run` and `goalscene demo`: the plan-and-execute loop on a goal scene, and on the default
one (what `make demo` runs) — thin wrappers over `execution.run.run_scene`."""

from __future__ import annotations

import sys

# The loop's perception budget where --particles / --iterations are not given: a first estimate
# and one per action must fit a run on a CPU (perceive's own defaults, 625 x 400, take minutes).
RUN_PARTICLES = 50
RUN_ITERATIONS = 40


DEMO_OUT = "runs/demo"  # the demo's run folder (make demo's)
OTHER_ENGINES_TIMEOUT = 60.0  # [s] a plan's limit for an engine that is not anytime (plan's own default)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="plan and execute a goal scene on the simulated Fetch: perceive, ground, plan, act, re-perceive, replan",
    )
    p.add_argument("problem", help="a goal scene: a PDDL problem file (with its .scene.toml) or a shipped name")
    _add_run_options(p, "the run folder (default runs/<scene>-seed<S>)")
    p.set_defaults(func=cmd_run)

    d = subparsers.add_parser(
        "demo",
        help="plan and execute the default goal scene (seed) on the simulated Fetch, as make demo does; "
        f"the report goes to {DEMO_OUT}",
    )
    _add_run_options(d, f"the run folder (default {DEMO_OUT})")
    d.set_defaults(func=cmd_demo)


def _add_run_options(p, out_help: str) -> None:
    from goalscene.perception.commands import add_estimator_options, non_negative_int
    from goalscene.planner.commands import ENGINE_NAMES, timeout_seconds
    from goalscene.planner.engines import RUN_ENGINE, RUN_TIMEOUT

    add_estimator_options(p)
    p.add_argument(
        "--engine",
        default=RUN_ENGINE,
        help=f"the task planner, one of {', '.join(ENGINE_NAMES)} (default {RUN_ENGINE})",
    )
    p.add_argument(
        "--plan-timeout",
        type=timeout_seconds,
        default=None,
        metavar="SECONDS",
        help=f"each plan's time limit (default {RUN_TIMEOUT:g} s for {RUN_ENGINE}, which returns its best plan "
        f"by then, {OTHER_ENGINES_TIMEOUT:g} s for the others)",
    )
    p.add_argument("--backend", default="sim", help="the robot backend: sim (MuJoCo, the default)")
    p.add_argument("--out", default=None, metavar="DIR", help=out_help)
    p.add_argument(
        "--max-replans", type=non_negative_int, default=5, metavar="N", help="replanning limit, >= 0 (default 5)"
    )


def cmd_demo(args) -> int:
    """`goalscene run seed --out runs/demo` (any option of run's but the scene)."""
    from goalscene.problems import DEFAULT_SCENE

    args.problem = DEFAULT_SCENE
    args.out = args.out or DEMO_OUT
    return cmd_run(args)


def cmd_run(args) -> int:
    from pathlib import Path

    from goalscene.execution.loop import LoopSettings
    from goalscene.execution.run import load_run_scene, run_scene
    from goalscene.perception.commands import check_device, data_notes, estimator_from_args
    from goalscene.perception.frames import make_folder
    from goalscene.planner.engines import RUN_ENGINE, RUN_TIMEOUT, get_engine

    check_device(args.device)
    get_engine(args.engine)  # an unknown engine too
    plan_timeout = args.plan_timeout or (RUN_TIMEOUT if args.engine == RUN_ENGINE else OTHER_ENGINES_TIMEOUT)
    if args.estimator == "particle-filter":
        args.particles = args.particles or RUN_PARTICLES
        args.iterations = args.iterations or RUN_ITERATIONS
    estimator = estimator_from_args(args)  # an unknown estimator is an error before anything is written
    load_run_scene(args.problem)  # so is a bad goal scene: no run folder is made for it
    out = Path(args.out) if args.out else Path("runs") / f"{Path(args.problem).stem}-seed{args.seed}"
    make_folder(out, "cannot create the run folder")
    with data_notes():  # the simulator's warnings too, one line each (not MuJoCo's MUJOCO_LOG.TXT)
        result = run_scene(
            args.problem,
            seed=args.seed,
            estimator=estimator,
            backend=args.backend,
            out=out,
            settings=LoopSettings(max_replans=args.max_replans, engine=args.engine, plan_timeout=plan_timeout),
            progress=lambda line: print(line, flush=True),
        )
    print(
        f"{result.scene}: {result.status.value}: {result.reason}; {len(result.steps)} actions, "
        f"{result.replans} replans, {result.grasp_retries} grasp retries, perception {result.perception_time:.1f} s, "
        f"total {result.total_time:.1f} s; report: {out / 'report.png'}",
        flush=True,
    )
    if result.exit_code:
        print(f"goalscene: error: {result.reason}", file=sys.stderr)
    return result.exit_code
