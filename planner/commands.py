"""`goalscene plan` and `goalscene validate`: thin wrappers over planner's API (`goalscene demo`, the
plan-and-execute loop on the default scene, is execution's).

`plan` and `validate` cross-check the goal scene's sidecar (`<name>.scene.toml`) whenever one
sits beside the problem, with the library's errors (domain.scenefile.load_goal_scene); a bare
PDDL problem is planned with a one-line note that no geometry was checked. With `--json`, every
outcome is one JSON object on stdout, errors as `{"status", "error", "exit_code"}`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

# The engines of planner.engines.ENGINES (a test checks they agree; not imported here, so that
# building the parser loads no planner code).
ENGINE_NAMES = ("fast-downward", "fast-downward-opt", "fast-downward-anytime", "pyperplan")
MAX_TIMEOUT = 86400.0  # [s] planner.planning.MAX_TIMEOUT (a test checks they agree)


def register(subparsers) -> None:
    p = subparsers.add_parser("plan", help="plan for a goal scene and print the validated plan", allow_abbrev=False)
    p.add_argument("problem", help="a PDDL problem file or a shipped scene name (e.g. seed)")
    _add_domain(p)
    p.add_argument("--engine", default="fast-downward", help=f"one of {', '.join(ENGINE_NAMES)}")
    p.add_argument(
        "--timeout",
        type=timeout_seconds,
        default=60.0,
        help=f"wall-clock limit [s] of the whole command: reading, parsing, search, validation (default 60, "
        f"at most {MAX_TIMEOUT:g})",
    )
    p.add_argument("--json", action="store_true", help="print the result (or the error) as one JSON object")
    p.set_defaults(func=cmd_plan)

    v = subparsers.add_parser("validate", help="check a plan file against a goal scene", allow_abbrev=False)
    v.add_argument("problem", help="a PDDL problem file or a shipped scene name")
    v.add_argument("plan", help="a plan file: one (action arg ...) a line")
    _add_domain(v)
    v.add_argument("--json", action="store_true", help="print the verdict (or the error) as one JSON object")
    v.set_defaults(func=cmd_validate)


def _add_domain(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--domain", default=None, help="PDDL domain file (default: the sidecar's, else domain/tabletop.pddl)"
    )


def timeout_seconds(text: str) -> float:
    """argparse type of a planning timeout (plan's --timeout, run's --plan-timeout): a bad value is a
    usage error (exit 2) naming the value."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    if not (math.isfinite(value) and value <= MAX_TIMEOUT):
        raise argparse.ArgumentTypeError(f"at most {MAX_TIMEOUT:g} s, got {text}")
    return value


def result_json(result) -> dict:
    """A PlanResult as a JSON object: status, engine, times [s] and the plan's actions."""
    plan = result.plan
    return {
        "status": result.status.value,
        "engine": result.engine,
        "solve_time": result.solve_time,
        "total_time": result.total_time,
        "length": len(plan) if plan is not None else None,
        "plan": [{"name": a.name, "args": list(a.args)} for a in plan.actions] if plan is not None else None,
        "message": result.message,
    }


def error_json(exc, fields: dict | None = None) -> str:
    """The JSON object of a failed command: `fields` (a result's, if any; status "error" if
    none), the error line and the exit code."""
    return json.dumps({"status": "error", **(fields or {}), "error": str(exc), "exit_code": exc.exit_code}, indent=2)


def _scene_of(problem: str, domain: str | None):
    """(problem path, domain, sidecar check or None, note) for a problem argument.

    With a sidecar beside the problem, its check is returned (run while the planner searches)
    and its `domain` field is the default domain; without one, the note (printed on success, so
    that an error stays one line) says that no geometry was checked.
    """
    from goalscene.domain.scenefile import load_goal_scene, sidecar_path
    from goalscene.planner.planning import sidecar_domain
    from goalscene.problems import resolve_problem

    path = resolve_problem(problem)
    sidecar = sidecar_path(path)
    if not sidecar.is_file():
        return path, domain, None, f"goalscene: note: no sidecar {sidecar.name} beside {path}: no geometry was checked"
    if domain is None:
        domain = sidecar_domain(sidecar)
    return path, domain, lambda: load_goal_scene(path), ""


def cmd_plan(args) -> int:
    from goalscene.domain.errors import GoalsceneError
    from goalscene.planner.planning import plan_problem, raise_for_status

    result = None
    try:
        path, domain, check, note = _scene_of(args.problem, args.domain)
        result = plan_problem(path, domain, args.engine, args.timeout, meanwhile=check)
        raise_for_status(result)
    except GoalsceneError as exc:
        if args.json:
            print(error_json(exc, result_json(result) if result is not None else None))
        raise
    assert result.plan is not None  # raise_for_status passed: SOLVED
    if note:
        print(note, file=sys.stderr)
    if args.json:
        print(json.dumps(result_json(result), indent=2))
    else:
        print(result.plan.to_text() + f"; cost = {len(result.plan)} (unit cost)", flush=True)
    return 0


def cmd_validate(args) -> int:
    from goalscene.domain.errors import GoalsceneError
    from goalscene.planner.validate import check_plan

    try:
        path, domain, check, note = _scene_of(args.problem, args.domain)
        if check is not None:
            check()
        verdict = check_plan(domain, path, args.plan)
    except GoalsceneError as exc:
        if args.json:
            print(error_json(exc))
        raise
    if note:
        print(note, file=sys.stderr)
    if args.json:
        print(json.dumps({"status": "valid", "length": verdict.length, "problem": str(path)}, indent=2))
    else:
        print(f"valid plan: {verdict.length} actions reach the goal of {args.problem}")
    return 0
