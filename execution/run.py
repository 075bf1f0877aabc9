"""One plan-and-execute run of a goal scene, wired up: the simulated Fetch, the estimator, GPS-ranked
grasps, grounding and the task planner — the library function behind `goalscene run`."""

from __future__ import annotations

import copy
import dataclasses
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from goalscene.domain.errors import UnknownChoiceError, UsageError, choices_message
from goalscene.domain.fileio import read_text
from goalscene.domain.scenefile import Fact, GoalScene, load_goal_scene
from goalscene.domain.types import ObjectRole, Plan, Pose, Scene
from goalscene.execution.loop import Grounded, Loop, LoopSettings, RunResult
from goalscene.execution.refine import GraspSource, Refiner
from goalscene.execution.sim.fetch import SimFetch
from goalscene.perception.plugin import PoseEstimator

BACKENDS = ("sim",)
RETRY_FACTOR = 2  # a re-estimate in doubt runs this many times the particles
# Where a support-plane goal scene (frame = "support") is set before the robot for a run: its
# movables' centre over this point of the robot's world [m], the plane z = 0 at this height [m].
IN_FRONT = (0.7, 0.0)
TABLE_HEIGHT = 0.75


def before_the_robot(goal_scene: GoalScene) -> GoalScene:
    """`goal_scene` in the robot's world: a support-plane scene set on a table before the robot
    (its movables' centre at `IN_FRONT`, its plane at `TABLE_HEIGHT`); a world-frame one as it is."""
    if goal_scene.frame == "world":
        return goal_scene
    movables = [o.T_world_object.translation[:2] for o in goal_scene.initial.objects if o.role is ObjectRole.MOVABLE]
    centre = np.mean(movables, axis=0) if movables else np.zeros(2)
    x, y = np.asarray(IN_FRONT) - centre
    return goal_scene.moved(Pose.from_xyz_rpy([x, y, TABLE_HEIGHT]))


def hand_empty_at_the_end(goal_scene: GoalScene) -> GoalScene:
    """`goal_scene` with `(handempty R)` added to its goal for each robot R, unless the goal says
    what a hand holds (`has`, `handempty`): a desired scene is objects where they stand, so a run
    does not end with an object in the gripper that the goal never asked it to hold (a plan that
    only clears objects may otherwise stop after a pick)."""
    if any(f.predicate in ("has", "handempty") for f in goal_scene.goal):
        return goal_scene
    robots = sorted({f.args[0] for f in goal_scene.init if f.predicate in ("has", "handempty")})
    return dataclasses.replace(goal_scene, goal=goal_scene.goal + tuple(Fact("handempty", (r,)) for r in robots))


def gps_grasps(T_world_base: Pose | None = None, hand_picked: Mapping[str, Sequence] | None = None) -> GraspSource:
    """Grasp candidates ranked by the seed's grasp pose score (`grasping.ranking.rank_grasps`);
    the objects in `hand_picked` (object -> its geometry's sidecar `grasps` rows, `GoalScene.grasps`)
    get those instead of generated ones, as `goalscene grasps` gives them."""
    from goalscene.grasping.ranking import GraspRanking, rank_grasps

    rows = {n: np.array(r, dtype=float) for n, r in hand_picked.items()} if hand_picked else None

    def source(name: str, belief: Scene, last: bool) -> GraspRanking:
        return rank_grasps(belief, name, T_world_base=T_world_base, last=last, hand_picked=rows)

    return source


def load_run_scene(problem: str | Path) -> GoalScene:
    """The goal scene `problem` (a .pddl path or shipped name), its problem also checked against its
    domain by the planner front end, as `plan` checks it (the :domain name, predicates, types): a
    mistake is named in the user's file and line before the robot starts, not later in a step's
    grounded problem."""
    from goalscene.domain.scenefile import sidecar_path
    from goalscene.planner.planning import load_task, sidecar_domain
    from goalscene.problems import resolve_problem

    path = resolve_problem(problem)
    sidecar = sidecar_path(path)
    load_task(path, sidecar_domain(sidecar) if sidecar.is_file() else None)  # the PDDL first, as `plan` reads it
    return load_goal_scene(path)


def ground_step(belief: Scene, goal_scene: GoalScene, holding: str | None, step_dir: Path | None) -> Grounded:
    """Ground `belief` (`perception.grounding.ground`), write the grounded problem to `step_dir` and
    read it back as the goal scene to plan and refine with (its new pose symbols included); with no
    `step_dir`, into a new temporary folder (the planner reads the problem file later), left to the
    caller to remove (`run_scene` grounds into its own scratch folder instead)."""
    from goalscene.perception.grounding import RobotState, ground
    from goalscene.perception.grounding.report import WarningKind

    poses = {o.name: o.T_world_object for o in belief.objects if o.role is ObjectRole.MOVABLE and o.name != holding}
    grounded = ground(poses, goal_scene, RobotState(holding=holding))
    facts = frozenset(grounded.init)
    warnings = tuple(str(w) for w in grounded.warnings)
    impossible = tuple(w.message for w in grounded.warnings if w.kind is WarningKind.IMPOSSIBLE)
    folder = step_dir if step_dir is not None else Path(tempfile.mkdtemp(prefix="goalscene-step-"))
    pddl, _ = grounded.write(folder)
    scene = load_goal_scene(pddl)
    return Grounded(belief, facts, scene, None, 0.0, warnings, impossible=impossible)


def larger_budget(estimator: PoseEstimator, factor: int = RETRY_FACTOR) -> PoseEstimator:
    """The estimator for a re-estimate in doubt: a copy of `estimator` with `factor` times its
    particles where it has a particle budget (the particle filter's `params.particles`), else
    `estimator` itself (the re-estimate then differs by its seed only)."""
    params = getattr(estimator, "params", None)
    if params is None or not dataclasses.is_dataclass(params) or not hasattr(params, "particles"):
        return estimator
    bigger = copy.copy(estimator)
    bigger.params = dataclasses.replace(params, particles=factor * params.particles)  # type: ignore[attr-defined, type-var]
    return bigger


def plan_step(grounded: Grounded, settings: LoopSettings, step_dir: Path | None) -> Plan:
    """Plan from a grounded goal scene (its problem file) with the settings' engine and timeout; the
    slots `grounded.set_aside` are not free for the planner."""
    from goalscene.planner.pddl import Atom, without_init_atoms
    from goalscene.planner.planning import PDDLInput, PDDLSource, plan_problem, raise_for_status

    g = grounded.goal_scene
    problem: PDDLInput = g.problem
    if grounded.set_aside:
        text = without_init_atoms(
            read_text(g.problem), frozenset(Atom("free", (q,)) for q in grounded.set_aside), str(g.problem)
        )
        problem = PDDLSource(text, f"{g.problem} (slots {', '.join(sorted(grounded.set_aside))} set aside)")
    result = raise_for_status(plan_problem(problem, g.domain, settings.engine, settings.plan_timeout))
    assert result.plan is not None
    return result.plan


def run_scene(
    problem: str | Path,
    *,
    seed: int = 0,
    device: str = "cpu",
    estimator: str | PoseEstimator = "particle-filter",
    estimator_options: dict | None = None,
    backend: str = "sim",
    out: str | Path | None = None,
    settings: LoopSettings | None = None,
    grasps: GraspSource | None = None,
    progress: Callable[[str], None] | None = None,
    perturb: bool = True,
    after_action: Callable[[SimFetch, int], None] | None = None,
) -> RunResult:
    """Run goal scene `problem` (a .pddl path or shipped name) on `backend` ('sim') from a world
    perturbed by `seed` (see `execution.sim.perturb`), perceiving with `estimator` on `device`;
    the run folder goes to `out` (None: no files); `after_action(sim, step)` may disturb the world
    after an action (experiments, tests). Returns the RunResult (failures included)."""
    from goalscene.execution.report import RunFolder
    from goalscene.execution.sim.perturb import perturbed_world
    from goalscene.perception.plugin import load_estimator

    settings = settings or LoopSettings()
    if seed < 0:  # numpy's default_rng takes no negative seed
        raise UsageError(f"the seed must be a non-negative integer, got {seed}")
    if backend not in BACKENDS:
        raise UnknownChoiceError(choices_message("backend", backend, BACKENDS))
    goal_scene = hand_empty_at_the_end(before_the_robot(load_run_scene(problem)))
    rng = np.random.default_rng(seed)
    world = perturbed_world(goal_scene, rng) if perturb else goal_scene.initial
    sim = SimFetch(world, np.random.default_rng([seed, 1]))
    if isinstance(estimator, str):
        options = dict(estimator_options or {})
        if estimator != "ground-truth":
            options.setdefault("device", device)
        est = load_estimator(estimator, **options)
    else:
        est = estimator
    refiner = Refiner(
        goal_scene,
        grasps or gps_grasps(sim.T_world_base, goal_scene.grasps),
        np.random.default_rng([seed, 2]),
        settings.motion_time_limit,
        sim.T_world_base,
    )
    scratch = tempfile.TemporaryDirectory(prefix="goalscene-run-") if out is None else None

    def ground(belief: Scene, scene: GoalScene, holding: str | None, step_dir: Path | None) -> Grounded:
        if step_dir is None and scratch is not None:  # no run folder: each step's problem in the scratch folder
            step_dir = Path(tempfile.mkdtemp(dir=scratch.name))
        return ground_step(belief, scene, holding, step_dir)

    folder = RunFolder(out) if out is not None else None
    loop = Loop(
        goal_scene,
        sim,
        est,
        refiner,
        np.random.default_rng([seed, 3]),
        ground=ground,
        plan=plan_step,
        settings=settings,
        truth=sim.true_scene,
        out=folder,
        progress=progress,
        after_action=None if after_action is None else (lambda step: after_action(sim, step)),
        retry_estimator=larger_budget(est),
    )
    try:
        return loop.run(seed)
    except BaseException:  # stopped before its result (an error, Ctrl-C): the earlier run comes back
        if folder is not None:
            folder.abandon()
        raise
    finally:
        if scratch is not None:
            scratch.cleanup()
