"""The plan-and-execute loop: observe, perceive, ground, plan; per action refine, execute, observe,
perceive, ground again — replanning until the goal scene holds.

`Loop.run` drives one goal scene on one `RobotBackend`:

1. the goal scene's reach is checked (`check_reach`): an object or slot beyond the arm is an error,
   as is a table or container that the robot stands inside (`check_body_clear`),
   as is a goal slot that needs a box or cylinder on another face (`placement.check_orientations`);
2. from the observe pose (torso up, arm out of the camera's view) the head looks at the centre of
   the objects' extent, the depth frame is perceived (a `PoseEstimator` plugin), the belief
   (static parts known, movables where perceived, the held object in the gripper) is grounded into
   facts (`perception.grounding`) and planned for (`planner`); an estimate that grounding finds
   impossible (an object off every support, floating, interpenetrating) or that puts an object
   out of reach is made again afresh, once, with a larger budget — a perception failure stays one
   (PerceptionError), it does not become an unreachable placement later;
3. each action is refined (`execution.refine`), every trajectory re-validated densely against the
   belief and sent; a grasp that closes on nothing (or lifts nothing) is backed out of and retried
   with the next candidate (at most `max_grasp_retries`), then the scene is perceived afresh and
   replanned for; an action that does not refine because of its slot (a placement there, or the
   one after a pick that refines alone, has no reachable collision-free release) sets that slot
   aside and replans with it not free, unless the goal names the slot;
4. after each action the scene is observed and grounded again; when the facts differ from what the
   action should have left (`execution.strips.expected_after`, compared up to freshly named pose
   symbols) the loop replans from the new facts (at most `max_replans`);
5. it stops when the goal facts hold as perceived — and checks them on the backend's true world
   where it has one (a simulator) — or on a clear failure, with its reason and exit code.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from goalscene.domain.errors import ExecutionError, GoalsceneError, MotionError, PerceptionError, UnsolvableGoalError
from goalscene.domain.scenefile import Fact, GoalScene
from goalscene.domain.types import Action, ObjectRole, Plan, Pose, Scene, SceneEstimate, SceneObject
from goalscene.execution.backend import GRIPPER_OPEN, HOLDING_MIN_OPENING, RobotBackend
from goalscene.execution.fetch import READY
from goalscene.execution.records import Grounded, LoopSettings, RunResult, RunStatus, StepRecord, progress_line
from goalscene.execution.refine import PICKS, PLACES, RELEASE_CLEARANCE, Held, Refinement, Refiner, Segment
from goalscene.execution.strips import expected_after, goal_holds, normalised
from goalscene.execution.tracking import BeliefTracker, Perceived
from goalscene.perception.plugin import PoseEstimator

OBSERVE = READY[0]  # the arm raised to the robot's left, out of the head camera's view of the table


# grounding: (belief, goal scene, held object name, step folder) -> Grounded (without the timings)
Grounder = Callable[[Scene, GoalScene, str | None, Path | None], Grounded]
# the task planner: (grounded goal scene, settings, step folder) -> Plan
TaskPlanner = Callable[[Grounded, LoopSettings, Path | None], Plan]


SLOT_PLACES = ("place", "put-in")  # the placements into a slot: (action ?r ?o ?support ?slot)


def _listed(facts, limit: int = 600) -> str:
    """The on/in/pose facts of a state, sorted, as one line (cut at `limit` characters)."""
    text = " ".join(sorted(str(f) for f in facts if f.predicate in ("on", "in", "pose", "has")))
    return text if len(text) <= limit else text[:limit] + " ..."


class NotRefined(Exception):
    """`Refiner.refine` found no refinement of an action (its MotionError is `error`): `Loop.run`
    sets the slot at fault aside and replans, or raises `error`. Control flow inside the loop."""

    def __init__(self, error: MotionError) -> None:
        super().__init__(str(error))
        self.error = error


class GraspsFailed(Exception):
    """Every grasp tried for a pick held nothing: `Loop.run` catches it, perceives afresh and
    replans (the replanning limit's ExecutionError, exit 14, ends it). Control flow inside the
    loop, not an error kind of its own: it never leaves `run`. `grasps`: how many were tried."""

    def __init__(self, message: str, grasps: int) -> None:
        super().__init__(message)
        self.grasps = grasps


def view_centre(world: Scene, names: tuple[str, ...]) -> np.ndarray:
    """Where the head looks to see the objects `names` of `world` (3,) [m, world frame]: the centre
    of their positions' bounding box (not their mean, which a cluster on one side pulls over and
    so pushes a lone object on the other side out of the view)."""
    p = np.array([world.get(n).T_world_object.translation for n in names])
    return 0.5 * (p.min(axis=0) + p.max(axis=0))


class Loop:
    """One plan-and-execute run of `goal_scene` on `backend` (see the module docstring).

    `estimator` perceives; `ground` and `plan` are the grounding and task-planning steps
    (defaults: `perception.grounding` and `planner`); `refiner` refines actions; `truth`, where
    given, returns the true world (a simulator's) for the final check; `out` is the run folder
    (`execution.report.RunFolder`) or None; `progress` receives one line per action;
    `after_action(step)` runs after each action, before its observation (a disturbance from outside,
    in experiments); `retry_estimator` re-estimates an estimate in doubt (default `estimator`, with
    the generator's next seed)."""

    def __init__(
        self,
        goal_scene: GoalScene,
        backend: RobotBackend,
        estimator: PoseEstimator,
        refiner: Refiner,
        rng: np.random.Generator,
        *,
        ground: Grounder,
        plan: TaskPlanner,
        settings: LoopSettings | None = None,
        truth: Callable[[], Scene] | None = None,
        out=None,
        progress: Callable[[str], None] | None = None,
        after_action: Callable[[int], None] | None = None,
        retry_estimator: PoseEstimator | None = None,
    ) -> None:
        self.goal_scene = goal_scene
        self.backend = backend
        self.estimator = estimator
        self.refiner = refiner
        self.rng = rng
        self.ground = ground
        self.plan = plan
        self.settings = settings or LoopSettings()
        self.truth = truth
        self.out = out
        self.progress = progress or (lambda line: None)
        self.after_action = after_action
        self.held: Held | None = None
        self.declared = frozenset(goal_scene.poses)
        self.movables = tuple(o.name for o in goal_scene.initial.objects if o.role is ObjectRole.MOVABLE)
        self.static = tuple(o for o in goal_scene.initial.objects if o.role is not ObjectRole.MOVABLE)
        self.tracker = BeliefTracker(
            estimator, Scene(self.static), {o.name: o.geometry for o in goal_scene.initial.objects}
        )
        self.retry_estimator = retry_estimator or estimator
        self._retry: BeliefTracker | None = None
        self.perception_time = 0.0  # [s] every estimate of the run so far (a failed one's included)
        self.set_aside: dict[str, str] = {}  # slot -> why: not free for the planner from then on

    # --- perception and grounding -------------------------------------------------------------------

    def held_pose(self) -> Pose:
        """T_world_object of the held object, from the arm's forward kinematics."""
        assert self.held is not None
        T_bg = self.refiner.planner(self.goal_scene.initial).kinematics.forward(self.backend.joint_state().arm)
        return self.backend.T_world_base @ T_bg @ self.held.T_gripper_object

    def observe(self, step: int, prior: Scene | None, moved: tuple[str, ...] = (), fresh: bool = False) -> Grounded:
        """Look, perceive (tracked from `prior`, the expected world, where the view agrees, the
        objects in `moved` refined; with `fresh`, afresh with `retry_estimator`'s budget, look-alikes
        named by `prior`), ground. An estimate in doubt (`_ground`) is made again, once,
        afresh with the larger budget of `retry_estimator`: an estimate that stays impossible is a
        PerceptionError (exit 12) — a perception failure, not a motion failure later on — and an
        object still off every support after step 0 an ExecutionError (the world left the model)."""
        names = tuple(n for n in self.movables if self.held is None or n != self.held.name)
        look = prior if prior is not None else self.goal_scene.initial
        self.backend.look_at(view_centre(look, names or self.movables))
        frame = self.backend.observe(self.out.model_paths(self.goal_scene) if self.out is not None else None)
        t0 = time.perf_counter()
        expected = {n: (prior or self.goal_scene.initial).get(n).T_world_object for n in names}
        if not names:  # the only movable is in the gripper: nothing to perceive
            assert frame.T_world_camera is not None
            perceived = Perceived(SceneEstimate((), frame.T_world_camera, 0.0), "none", 0.0)
        elif fresh:  # the belief proved wrong (grasps that held nothing)
            perceived = self._retry_tracker().estimate(frame, names, self.rng, None, expected)
        elif prior is None:  # the first view: estimated afresh (identities of look-alikes from the declared world)
            perceived = self.tracker.estimate(frame, names, self.rng, None, expected)
        else:
            perceived = self.tracker.estimate(frame, names, self.rng, expected, moved=moved)
        seconds = time.perf_counter() - t0
        self.perception_time += seconds
        g, doubt = self._ground(step, perceived, names)
        if doubt and names:
            how = "again, with the larger budget" if fresh else "afresh with a larger budget"
            self.progress(f"      re-estimating {how} ({doubt})")
            t1 = time.perf_counter()
            perceived = self._retry_tracker().estimate(frame, names, self.rng, None, expected)
            seconds += time.perf_counter() - t1
            self.perception_time += time.perf_counter() - t1
            g, doubt = self._ground(step, perceived, names)
            if g is None and step > 0:  # e.g. an object fallen off every declared support
                raise ExecutionError(f"the scene left the goal scene's model after step {step}: {doubt}")
            if g is None or g.impossible:
                raise PerceptionError(
                    f"the estimate stays impossible after a re-estimate with a larger budget: {doubt}"
                )
        elif g is None:
            raise ExecutionError(f"the scene left the goal scene's model after step {step}: {doubt}")
        g = Grounded(
            g.belief, g.facts, g.goal_scene, perceived.estimate, seconds, g.warnings, perceived.mode, g.impossible
        )
        if self.out is not None:
            self.out.write_observation(step, frame, g)
            if self.truth is not None:  # for evaluation only: the estimator never reads it
                self.out.write_truth(step, self.truth())
        return g

    def _ground(self, step: int, perceived: Perceived, names: tuple[str, ...]) -> tuple[Grounded | None, str]:
        """The grounded belief of `perceived` (static parts, the perceived `names`, the held object
        in the gripper) and why it is in doubt ('' if it is not): grounding found an object off every
        support (no Grounded then) or an impossible estimate (floating, interpenetrating), or an
        estimate made afresh puts an object out of the arm's reach."""
        estimate = perceived.estimate
        objects = list(self.static)
        for o in self.goal_scene.initial.objects:
            if o.name in names:
                objects.append(SceneObject(o.name, o.role, o.geometry, estimate.get(o.name).T_world_object))
            elif self.held is not None and o.name == self.held.name:
                objects.append(SceneObject(o.name, o.role, o.geometry, self.held_pose()))
        belief = Scene(tuple(objects))
        step_dir = self.out.step_dir(step) if self.out is not None else None
        try:
            g = self.ground(belief, self.goal_scene, self.held.name if self.held else None, step_dir)
        except PerceptionError as exc:
            return None, str(exc)
        if g.impossible:
            return g, "; ".join(g.impossible)
        if perceived.mode == "global":
            far = [n for n in names if not self._reachable(belief.get(n).T_world_object.translation)]
            if far:
                return g, f"{', '.join(far)} perceived out of the arm's reach"
        return g, ""

    def _reachable(self, p_world: np.ndarray) -> bool:
        from goalscene.execution.reach import reachable

        p_base = self.backend.T_world_base.inverse().apply(np.asarray(p_world, dtype=float)[None])[0]
        return reachable(self.refiner.planner(Scene(())).kinematics, p_base, np.random.default_rng(0))

    def _retry_tracker(self) -> BeliefTracker:
        if self._retry is None:
            geometries = {o.name: o.geometry for o in self.goal_scene.initial.objects}
            self._retry = BeliefTracker(self.retry_estimator, Scene(self.static), geometries)
        return self._retry

    def true_facts(self) -> frozenset[Fact] | None:
        if self.truth is None:
            return None
        return self.ground(self.truth(), self.goal_scene, self.held.name if self.held else None, None).facts

    # --- acting -------------------------------------------------------------------------------------

    def send(self, segment: Segment, belief: Scene) -> bool:
        """Re-validate and send one segment; a 'close' returns whether it closed on something."""
        self.refiner.validate(segment, belief)
        if segment.trajectory is not None:
            self.backend.execute(segment.trajectory)
        elif segment.gripper == "close":
            return self.backend.close_gripper()
        elif segment.gripper == "open":
            self.backend.open_gripper(segment.fingers)
        return True

    def back_out(self, approach: Segment, belief: Scene) -> None:
        """Open to `approach`'s opening and retrace it back to its pre-grasp (after a grasp that
        closed on nothing)."""
        from goalscene.execution.timing import time_parameterize

        self.backend.open_gripper(approach.fingers)
        assert approach.trajectory is not None
        fetch = self.backend.fetch
        path = approach.trajectory.positions[::-1]
        timed = time_parameterize(path, fetch.joint_names, fetch.velocity, fetch.acceleration)
        back = Segment("back-out", timed, touching=approach.touching, opening=approach.fingers)
        self.send(back, belief)

    def _as_held(self, held: Held | None) -> Held | None:
        """`held` as the fingers hold it: they stop where the object stops them, which may be wider
        than the grasp's pair (a pad meets a shoulder of the object first). Where the grasp's
        release would open them less than RELEASE_CLEARANCE beyond that (or not at all: it would
        close them on the object), they let go of it RELEASE_CLEARANCE either side wider than they
        are; otherwise `held` as it is."""
        if held is None:
            return None
        closed_at = self.backend.joint_state().gripper
        if closed_at + RELEASE_CLEARANCE <= held.opening:  # the grasp's release opens them enough
            return held
        return dataclasses.replace(held, opening=min(GRIPPER_OPEN, closed_at + 2 * RELEASE_CLEARANCE))

    def to_observe_pose(self, world: Scene) -> None:
        """Move the arm out of the camera's view (the raised hub `OBSERVE`) before observing, unless
        no motion gets it there (then the arm's pixels stay masked)."""
        from goalscene.domain.errors import MotionError, PlanningTimeoutError

        planner = self.refiner.planner(world, self.held)
        try:
            traj = planner.plan(self.backend.joint_state().arm, OBSERVE, time_limit=self.settings.motion_time_limit)
        except (MotionError, PlanningTimeoutError):
            return
        self.send(Segment("observe", traj, held=self.held, world=world), world)

    def act(
        self, step: int, action: Action, g: Grounded, next_action: Action | None, last: bool = False
    ) -> tuple[Refinement, int]:
        """Refine and execute `action`, retrying a grasp that closes on nothing (or lifts nothing)
        with the next candidate; the refinement carried out and the number of retries. `last`: no
        later pick."""
        failed: set[int] = set()
        self.refiner.goal_scene = g.goal_scene
        while True:
            try:
                ref = self.refiner.refine(
                    action,
                    g.belief,
                    self.backend.joint_state().arm,
                    self.held,
                    next_action,
                    frozenset(failed),
                    last=last,
                )
            except MotionError as exc:
                if failed:  # grasps held nothing before: the belief is in doubt, not the slot
                    raise GraspsFailed(
                        f"{action}: {len(failed)} grasps of {action.args[1]} held nothing and no other refines",
                        len(failed),
                    ) from exc
                raise NotRefined(exc) from exc
            if self.out is not None:
                self.out.write_refinement(step, ref, len(failed))
            ok = True
            for k, seg in enumerate(ref.segments):
                if not self.send(seg, g.belief):
                    self.back_out(ref.segments[k - 1], g.belief)
                    ok = False
                    break
            if ok and ref.held_after is not None and self.backend.joint_state().gripper <= HOLDING_MIN_OPENING:
                self.backend.open_gripper(ref.held_after.opening)  # it closed on the object but lifted nothing
                ok = False
            if ok:
                self.held = self._as_held(ref.held_after)
                self.to_observe_pose(self._expected_world(g.belief, ref))
                if self.out is not None and ref.grasp is not None:
                    T_wo = g.belief.get(action.args[1]).T_world_object
                    self.out.note_grasp(step, action.args[1], T_wo @ ref.grasp.T_object_gripper)
                return ref, len(failed)
            failed.add(ref.grasp_rank)
            if len(failed) > self.settings.max_grasp_retries:
                raise GraspsFailed(
                    f"{action}: {len(failed)} grasps of {action.args[1]} closed on nothing or left it behind",
                    len(failed),
                )

    # --- the run --------------------------------------------------------------------------------------

    def run(self, seed: int = 0) -> RunResult:
        """Run to the goal or a clear failure; never raises a GoalsceneError (it is the result's)."""
        t0 = time.perf_counter()
        state = _RunState()
        try:
            reason = self._run(state)
            status, code = RunStatus.SUCCEEDED, 0
        except GoalsceneError as exc:
            reason, status, code = str(exc), RunStatus.FAILED, exc.exit_code
        try:
            truth = self.true_facts()
            goal_true = None if truth is None else goal_holds(self.goal_scene.goal, truth)
        except PerceptionError:  # the true world itself has an object off every support
            goal_true = False
        if status is RunStatus.SUCCEEDED and goal_true is False:
            status, code = RunStatus.FAILED, ExecutionError.exit_code
            reason = "the goal holds as perceived but not in the true world"
        result = RunResult(
            self.goal_scene.name,
            status,
            reason,
            code,
            tuple(state.steps),
            tuple(state.plans),
            state.replans,
            sum(s.grasp_retries for s in state.steps) + state.abandoned_grasps,
            self.perception_time,
            time.perf_counter() - t0,
            state.goal_perceived,
            goal_true,
            {"seed": seed, "first_perception_s": state.first_perception},
        )
        if self.out is not None:
            self.out.write_result(result)
        return result

    def _run(self, state: _RunState) -> str:
        from goalscene.execution.placement import check_orientations
        from goalscene.execution.reach import check_body_clear, check_reach

        check_body_clear(self.goal_scene, self.backend.T_world_base, (self.backend.joint_state().arm, OBSERVE))
        check_reach(self.goal_scene, self.backend.T_world_base)
        check_orientations(self.goal_scene)
        self.to_observe_pose(self.goal_scene.initial)  # the first view too: torso up, arm out of view
        g = self.observe(0, None)
        state.first_perception = g.perception_time
        if goal_holds(self.goal_scene.goal, g.facts):
            state.goal_perceived = True
            return "the goal already holds"
        queue = self._replan(state, g, 0)
        step = 0
        while True:
            if not queue:
                queue = self._replan(state, g, step, "the plan ran out before the goal holds")
            action = queue.pop(0)
            step += 1
            if step > self.settings.max_actions:
                raise ExecutionError(f"more than {self.settings.max_actions} actions without reaching the goal")
            last = not any(a.name in PICKS for a in queue)
            try:
                ref, retries = self.act(step, action, g, queue[0] if queue else None, last)
            except GraspsFailed as exc:  # the belief is likely wrong there: perceive afresh, replan
                state.abandoned_grasps += exc.grasps
                self.to_observe_pose(g.belief)
                g = self.observe(step, g.belief, fresh=True)
                queue = self._replan(state, g, step, f"{exc}; perceived afresh")
                continue
            except NotRefined as exc:  # no grasp was tried: the world is as g has it
                placing = self._placement_at_fault(action, queue[0] if queue else None, g, last)
                slot = self._spare_slot(queue[0] if action.name in PICKS else action) if placing else None
                if slot is None or state.replans >= self.settings.max_replans:  # no replan left: the motion error
                    if placing and action.name in PICKS:  # say that it is the placement, not the pick
                        detail = str(exc.error).removeprefix(f"{action}: ")
                        raise MotionError(
                            f"{queue[0]}: {action.args[1]} can be picked, but no grasp of it also lets the arm "
                            f"release it there ({action} with this placement: {detail})"
                        ) from None
                    raise exc.error from None
                if action.name in SLOT_PLACES:
                    why = f"{action} does not refine"
                else:
                    why = f"no grasp of {action.args[1]} that {action} finds lets {queue[0]} release it"
                self.set_aside[slot] = why
                step -= 1
                queue = self._replan(state, g, step, f"{why}; slot {slot} set aside")
                continue
            if self.after_action is not None:
                self.after_action(step)
            expected = expected_after(g.facts, action, self.goal_scene.domain)
            prior = self._expected_world(g.belief, ref)
            g_next = self.observe(step, prior, (action.args[1],))
            have = normalised(g_next.facts, self.declared)
            want = normalised(expected, self.declared)
            unexpected, missing = sorted(map(str, have - want)), sorted(map(str, want - have))
            done = goal_holds(self.goal_scene.goal, g_next.facts)
            replan = bool(unexpected or missing) and not done
            record = StepRecord(
                step,
                str(action),
                ref.grasp_rank if action.name in PICKS else None,
                retries,
                ref.planning_time,
                sum(s.trajectory.duration for s in ref.segments if s.trajectory is not None),
                g_next.perception_time,
                g_next.perception_mode,
                tuple(unexpected),
                tuple(missing),
                replan,
            )
            state.steps.append(record)
            self.progress(progress_line(record, len(queue)))
            g = g_next
            if done:
                state.goal_perceived = True
                return f"the goal holds after {step} actions"
            if replan:
                queue = self._replan(
                    state, g, step, f"facts differ from the expected: {', '.join(unexpected + missing)}"
                )

    def _placement_at_fault(self, action: Action, next_action: Action | None, g: Grounded, last: bool) -> bool:
        """Whether `action`, found without a refinement in `g`'s belief, failed for a placement's
        sake: a placement itself, or a pick before a placement that refines alone (no grasp also
        releases the object where the next action puts it)."""
        if action.name not in PICKS:
            return action.name in PLACES
        if next_action is None or next_action.name not in PLACES:
            return False
        try:
            self.refiner.refine(action, g.belief, self.backend.joint_state().arm, self.held, None, last=last)
        except MotionError:
            return False
        return True

    def _spare_slot(self, place: Action) -> str | None:
        """The slot of `place` that the planner may do without (set aside after its placement
        failed), or None: a stack or a container without a slot, a slot the goal names, one set
        aside before."""
        if place.name not in SLOT_PLACES:
            return None
        slot = place.args[3]
        if slot in self.set_aside or any(slot in f.args for f in self.goal_scene.goal):
            return None
        return slot

    def _replan(self, state: _RunState, g: Grounded, step: int, why: str = "") -> list[Action]:
        if state.plans:
            state.replans += 1
            if state.replans > self.settings.max_replans:
                raise ExecutionError(f"replanning limit ({self.settings.max_replans}) reached; last: {why}")
            self.progress(f"      replanning ({why})")
        if self.set_aside:
            g = dataclasses.replace(g, set_aside=frozenset(self.set_aside))
        try:
            plan = self.plan(g, self.settings, self.out.step_dir(step) if self.out is not None else None)
        except UnsolvableGoalError as exc:
            if not self.set_aside:
                if not state.plans:
                    raise
                raise UnsolvableGoalError(  # the world as perceived after an action: say when and why
                    f"replanning after action {step} ({why}): {exc}; perceived: {_listed(g.facts)}"
                ) from None
            aside = "; ".join(f"{q}: {why}" for q, why in self.set_aside.items())
            raise MotionError(
                f"no plan reaches the goal without the slot{'s' * (len(self.set_aside) > 1)} set aside ({aside})"
            ) from None
        state.plans.append(plan)
        if self.out is not None:
            self.out.write_plan(len(state.plans) - 1, plan)
        if not plan.actions:
            raise ExecutionError("the planner returned an empty plan for an unmet goal")
        return list(plan.actions)

    def _expected_world(self, belief: Scene, ref: Refinement) -> Scene:
        """The belief as the action should have left it: a placed object at its release pose
        (p(x_t | x_t-1, u_t-1) with the action's own effect), the rest where they were."""
        objs = []
        for o in belief.objects:
            if ref.T_world_placed is not None and o.name == ref.action.args[1]:
                objs.append(SceneObject(o.name, o.role, o.geometry, ref.T_world_placed))
            else:
                objs.append(o)
        return Scene(tuple(objs))


@dataclass
class _RunState:
    steps: list[StepRecord] = field(default_factory=list)
    plans: list[Plan] = field(default_factory=list)
    replans: int = 0
    goal_perceived: bool = False
    first_perception: float | None = None  # [s] the first view's estimate(s)
    abandoned_grasps: int = 0  # grasps that held nothing in picks given up on (no step records them)
