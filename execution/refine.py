"""Refinement of each PDDL action into the Fetch's motions: grasps, placements, arm trajectories.

* `pick` / `unstack` / `take-out`: the GPS-ranked grasp candidates (`goalscene.grasping`), in
  rank order, through `grasping.first_feasible` (reach, the gripper alone, collision-checked IK
  at the pre-grasp, the straight approach) with one test of the loop's own: the object, held so,
  must be placeable where the plan's next action puts it (`Refiner.placement_check`). The first
  feasible candidate then gets the OMPL motion (`execution.motion.MotionPlanner`) to its
  pre-grasp, the approach, close, and the straight lift (out of a container: above its walls),
  the object attached; a candidate whose motion fails gives way to the next.
* `place` / `put-in`: the object resting in the slot; `stack`: resting centred on the perceived
  target's top face (`execution.placement.place_pose`). Then the motion to the pre-place pose
  above it, the straight lowering, open, the straight retreat along the approach.

Every trajectory is planned against the current belief (a `Scene` in the world frame: static parts
from the goal scene, movables where perception put them), containers as their floor and walls, and
re-validated densely (`MotionPlanner.validate`) by `Refiner.validate` right before it is sent.
Each `Segment` records the collision world it was planned in (the object held, the contacts
allowed), so the re-check uses the same one. OMPL's searches are seeded from the refiner's `rng`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from goalscene.domain.errors import GoalsceneError, GraspError, MotionError
from goalscene.domain.scenefile import GoalScene
from goalscene.domain.types import Action, Grasp, JointTrajectory, Pose, Scene
from goalscene.execution.backend import GRIPPER_OPEN
from goalscene.execution.collision import CollisionChecker
from goalscene.execution.containers import container_parts
from goalscene.execution.fetch import READY
from goalscene.execution.motion import MotionPlanner
from goalscene.execution.placement import (
    LIFT,
    Held,
    fcl_objects,
    gripper_free,
    lift_height,
    place_pose,
    release_poses,
    support_of,
    translate,
    with_pose,
)
from goalscene.execution.timing import time_parameterize
from goalscene.grasping.feasibility import FeasibilityParams, first_feasible, within_reach
from goalscene.grasping.gripper import PRESHAPE_CLEARANCE, GripperSpec
from goalscene.grasping.ranking import GraspRanking

__all__ = ["PICKS", "PLACES", "GraspSource", "Held", "Refinement", "Refiner", "Segment"]
PICKS = ("pick", "unstack", "take-out")
PLACES = ("place", "stack", "put-in")
STANDOFF = 0.10  # [m] pre-grasp distance back along the approach
# [m] the gap either side of a grasped object that the pre-shaped fingers leave on the way in
# (`grasping.gripper.PRESHAPE_CLEARANCE`); and the gap they open to when they let go of it (it is
# where they put it), which is also their opening while they carry it
APPROACH_CLEARANCE = PRESHAPE_CLEARANCE
RELEASE_CLEARANCE = 0.005
FINGER_LINKS = ("r_gripper_finger_link", "l_gripper_finger_link")  # the links that may touch what they grasp

# the GPS ranking of an object's grasp candidates, best first: (object name, belief Scene in the
# world frame, whether it is the last object the plan picks) -> GraspRanking (robot base frame)
GraspSource = Callable[[str, Scene, bool], GraspRanking]


@dataclass(frozen=True, eq=False)
class Segment:
    """One step of a refined action: an arm `trajectory`, or a `gripper` command ('open' / 'close').

    `held` is what the gripper holds during it; `touching` the scene objects the robot (and what
    it holds) may touch during it (the object being grasped, the support of the object lifted);
    `world`, where the action has changed the belief by then (an object released), the belief it
    was planned in; `opening` [m], the fingers' opening it was planned with (an 'open' step opens
    them to it: a grasp's pre-shape, a release no wider than the grasp's); None: `fingers`."""

    name: str
    trajectory: JointTrajectory | None = None
    gripper: str | None = None
    held: Held | None = None
    touching: tuple[str, ...] = ()
    world: Scene | None = None
    opening: float | None = None

    @property
    def fingers(self) -> float:
        """The fingers' opening [m] during it: `opening`, else `held`'s carrying opening, else fully open."""
        if self.opening is not None:
            return self.opening
        return self.held.opening if self.held is not None else GRIPPER_OPEN


@dataclass(frozen=True, eq=False)
class Refinement:
    """An action refined: its segments in order, the grasp (picks; rank 0 is the best-scored
    candidate), why higher-ranked candidates were rejected, and what is held after it."""

    action: Action
    segments: tuple[Segment, ...]
    grasp: Grasp | None
    grasp_rank: int
    rejected: tuple[str, ...]
    held_after: Held | None
    T_world_placed: Pose | None  # where a placed object is released (places)
    planning_time: float  # [s]


class Refiner:
    """Refines actions of one goal scene. `grasps` ranks grasp candidates; `rng` seeds IK restarts
    and OMPL's searches; `time_limit` [s] bounds each OMPL query; `T_world_base` is the robot's
    base in the world; at most `max_candidates` feasible grasps are tried for their motions."""

    def __init__(
        self,
        goal_scene: GoalScene,
        grasps: GraspSource,
        rng: np.random.Generator,
        time_limit: float = 1.0,
        T_world_base: Pose | None = None,
        max_candidates: int = 8,
    ) -> None:
        self.goal_scene = goal_scene
        self.grasps = grasps
        self.rng = rng
        self.time_limit = time_limit
        self.T_world_base = T_world_base if T_world_base is not None else Pose.identity()
        self.T_base_world = self.T_world_base.inverse()
        self.max_candidates = max_candidates
        self.feasibility = FeasibilityParams(standoff=STANDOFF)
        # the loop pre-shapes the gripper for each grasp (its width, APPROACH_CLEARANCE either side)
        # and releases no wider: a tight bin leaves room for the fingers, not for their full opening
        self.gripper = GripperSpec(clearance=APPROACH_CLEARANCE)

    # --- the collision world ---------------------------------------------------------------------

    def planner(
        self, belief: Scene, held: Held | None = None, touching: Sequence[str] = (), opening: float | None = None
    ) -> MotionPlanner:
        """A motion planner over `belief` (containers as floor and walls) with `held` attached, the
        fingers at `opening` [m] (default: `held`'s carrying opening, or fully open), and the fingers
        (and `held`) allowed to touch the objects `touching` (and their parts); the palm never. Its
        OMPL searches draw their seeds from the refiner's `rng`."""
        if opening is None:
            opening = held.opening if held is not None else GRIPPER_OPEN
        objects = [p for o in belief.objects if held is None or o.name != held.name for p in container_parts(o)]
        checker = CollisionChecker(scene=Scene(tuple(objects)), T_world_base=self.T_world_base)
        if opening != GRIPPER_OPEN:
            checker.set_rest(checker.fetch.configuration(gripper_opening=opening))
        if held is not None:
            checker.attach(held.name, held.geometry, held.T_gripper_object)
        for name in touching:
            for part in checker.object_names:
                if part == name or part.startswith(name + "/"):
                    for link in FINGER_LINKS:
                        checker.allow(link, part)
                    if held is not None:
                        checker.allow(held.name, part)
        return MotionPlanner(checker, rng=self.rng)

    def validate(self, segment: Segment, belief: Scene) -> None:
        """Re-check `segment`'s trajectory densely against `belief` in its own collision world
        (MotionError when it fails; a gripper step passes)."""
        if segment.trajectory is not None:
            world = segment.world if segment.world is not None else belief
            self.planner(world, segment.held, segment.touching, segment.fingers).validate(segment.trajectory.positions)

    # --- actions -----------------------------------------------------------------------------------

    def refine(
        self,
        action: Action,
        belief: Scene,
        q_start: np.ndarray,
        held: Held | None = None,
        next_action: Action | None = None,
        skip: frozenset[int] = frozenset(),
        last: bool = False,
    ) -> Refinement:
        """Refine `action` from arm configuration `q_start` (8,) in `belief` (world frame), holding
        `held`; `next_action` (a placement) must be feasible with the chosen grasp; grasp candidates
        of the ranks in `skip` (failed before) are not tried. Raises MotionError (no grasp,
        placement or motion found) naming the object. `last`: the object is the last the plan picks
        (the grasp score's last-object rule)."""
        t0 = time.perf_counter()
        if action.name in PICKS:
            ref = self._pick(action, belief, np.asarray(q_start, dtype=float), next_action, skip, last)
        elif action.name in PLACES:
            if held is None or held.name != action.args[1]:
                raise MotionError(f"{action}: the gripper does not hold {action.args[1]}")
            ref = self._place(action, belief, np.asarray(q_start, dtype=float), held)
        else:
            raise MotionError(f"{action}: no refinement for action '{action.name}'")
        return dataclasses.replace(ref, planning_time=time.perf_counter() - t0)

    def _pick(
        self,
        action: Action,
        belief: Scene,
        q: np.ndarray,
        next_action: Action | None,
        skip: frozenset[int],
        last: bool,
    ) -> Refinement:
        """The first candidate `grasping.first_feasible` finds (with `placement_check`) whose
        motions refine; one whose motion fails is skipped in the next call, as are the ranks it
        rejected (they would fail again)."""
        name = action.args[1]
        obj = belief.get(name)
        ranking = self.grasps(name, belief, last)
        if len(ranking) == 0:
            raise MotionError(f"{action}: no grasp candidate for {name}")
        free = self.planner(belief)
        check = self.placement_check(ranking, belief, next_action)
        params = dataclasses.replace(self.feasibility, max_candidates=len(ranking))  # every candidate, in rank order
        done, rejected = set(skip), [f"#{k + 1}: failed before" for k in sorted(skip)]
        for _ in range(self.max_candidates):
            try:
                chosen = first_feasible(
                    ranking,
                    free.checker,
                    self.rng,
                    params=params,
                    gripper=self.gripper,
                    q_seed=q,
                    skip=done,
                    check=check,
                )
            except GraspError as exc:
                why = "; ".join([str(exc), *(r for r in rejected if "failed before" not in r)])[:400]
                raise MotionError(f"{action}: none of {len(ranking)} grasps of {name} refines ({why})") from exc
            rejected += [f"#{r.rank + 1}: {r.reason}" for r in chosen.rejected]
            done |= {r.rank for r in chosen.rejected} | {chosen.rank}
            try:
                segments, held = self._pick_with(
                    chosen.grasp, chosen.q_pregrasp, chosen.approach_path, obj, belief, q, chosen.opening
                )
            except GoalsceneError as exc:
                rejected.append(f"#{chosen.rank + 1}: {exc}")
                continue
            return Refinement(action, segments, chosen.grasp, chosen.rank, tuple(rejected), held, None, 0.0)
        reasons = "; ".join(r for r in rejected if "failed before" not in r)[:400]
        raise MotionError(f"{action}: none of {len(ranking)} grasps of {name} refines ({reasons})")

    def placement_check(
        self, ranking: GraspRanking, belief: Scene, next_action: Action | None
    ) -> Callable[[int], str] | None:
        """`first_feasible`'s `check` for a pick followed by `next_action`: why the object, held by
        candidate k, cannot be put where `next_action` puts it ('' if it can) — the open gripper at
        a release pose (FCL, no IK), IK (collisions ignored) there and at the pre-place pose above
        it, then a collision-checked IK with the object attached. None when no placement follows."""
        if next_action is None or next_action.name not in PLACES:
            return None
        obj = belief.get(ranking.object)
        kin = self.planner(Scene(())).kinematics
        rests = release_poses(
            place_pose(
                self.goal_scene,
                next_action,
                belief,
                Held(obj.name, obj.geometry, Pose.identity(), obj.T_world_object.rotation),
            ),
            obj.geometry,
        )
        others = fcl_objects(Scene(tuple(o for o in belief.objects if o.name != obj.name)))
        lower = [
            max(LIFT, lift_height(obj.name, with_pose(belief, Held(obj.name, obj.geometry, Pose.identity()), r), r))
            for r in rests
        ]

        def why(k: int) -> str:
            G = Pose(ranking.T_object_gripper[k])
            opening = _release(float(ranking.widths[k]))
            free = [i for i, r in enumerate(rests) if gripper_free(r @ G, others, STANDOFF, opening)]
            if not free:
                return f"the open gripper collides where {next_action} puts it"
            ends = [(self.T_base_world @ rests[i] @ G, lower[i]) for i in free]
            if not any(
                self._ik_exists(kin, T) and self._ik_exists(kin, _raised(T, dz, self.T_world_base)) for T, dz in ends
            ):
                return f"no IK solution where {next_action} puts it"
            held = Held(obj.name, obj.geometry, G.inverse(), obj.T_world_object.rotation, opening)
            try:
                self._placement(next_action, belief, held, ik_only=True)
            except MotionError as exc:
                return str(exc)
            return ""

        return why

    def _ik_exists(self, kin, T_base_gripper: Pose) -> bool:
        """Whether `T_base_gripper` has an IK solution (collisions ignored): the workspace bound,
        then as many restarts as the pre-grasp's IK gets (one restart missed reachable placements:
        every grasp of a bottle for a slot well within reach was rejected)."""
        if not within_reach(kin.fetch, T_base_gripper.matrix[None])[0]:
            return False
        try:
            kin.solve_ik(T_base_gripper, self.rng, q_seed=READY[0], restarts=self.feasibility.ik_restarts)
            return True
        except MotionError:
            return False

    def _pick_with(
        self,
        grasp: Grasp,
        q_pre: np.ndarray,
        approach: np.ndarray,
        obj,
        belief: Scene,
        q: np.ndarray,
        opening: float = GRIPPER_OPEN,
    ) -> tuple[tuple[Segment, ...], Held]:
        """The segments of picking `obj` with `grasp` from `q`: the fingers pre-shaped to `opening`
        [m], the motion to the feasible pre-grasp `q_pre` (8,), the straight `approach` (N, 8) to the
        grasp (re-checked with the fingers so: nothing, the target included, may touch them on the
        way in), close, lift (MotionError when one fails)."""
        T_wg = obj.T_world_object @ grasp.T_object_gripper
        held = Held(
            obj.name, obj.geometry, grasp.T_object_gripper.inverse(), obj.T_world_object.rotation, _release(grasp.width)
        )
        free = self.planner(belief, opening=opening)
        transit = free.plan(q, q_pre, time_limit=self.time_limit)
        free.validate(approach)
        approach_path = self._timed(approach)
        support = support_of(obj.name, belief)
        carry = self.planner(belief, held, touching=(obj.name, *support))
        lift = lift_height(obj.name, belief, obj.T_world_object)
        lift_path = carry.cartesian_path(approach[-1], self.T_base_world @ translate(T_wg, [0.0, 0.0, lift]))
        segments = (
            Segment("pre-shape", gripper="open", opening=opening),
            Segment("transit", transit, opening=opening),
            Segment("approach", approach_path, opening=opening),
            Segment("close", gripper="close", touching=(obj.name,)),
            Segment("lift", lift_path, held=held, touching=(obj.name, *support)),
        )
        return segments, held

    def _placement(
        self, action: Action, belief: Scene, held: Held, ik_only: bool = False
    ) -> list[tuple[Pose, Pose, np.ndarray]]:
        """Candidate object poses T_world_object for placing `held` by `action`, each with the
        gripper pose and its collision-free IK solution: a list of (T_world_object, T_world_gripper,
        q_place). With `ik_only`, stop at the first (a feasibility check for a grasp)."""
        rest = place_pose(self.goal_scene, action, belief, held)
        planner = self.planner(belief, held, touching=())
        found = []
        for T_obj in release_poses(rest, held.geometry):
            T_wg = T_obj @ held.T_gripper_object.inverse()
            try:
                q = planner.kinematics.solve_ik(
                    self.T_base_world @ T_wg, self.rng, restarts=8, accept=planner.checker.is_valid
                )
            except MotionError:
                continue
            found.append((T_obj, T_wg, q))
            if ik_only:
                return found
        if not found:
            raise MotionError(
                f"{action}: no collision-free reachable placement of {held.name} at "
                f"{np.round(rest.translation, 3).tolist()}"
            )
        return found

    def _place(self, action: Action, belief: Scene, q: np.ndarray, held: Held) -> Refinement:
        rejected: list[str] = []
        target = action.args[2]
        for T_obj, T_wg, q_place in self._placement(action, belief, held):
            try:
                segments = self._place_with(T_obj, T_wg, q_place, target, belief, q, held)
            except GoalsceneError as exc:
                rejected.append(str(exc))
                continue
            return Refinement(action, segments, None, -1, tuple(rejected), None, T_obj, 0.0)
        raise MotionError(f"{action}: no motion places {held.name} ({'; '.join(rejected[:3])})")

    def _place_with(self, T_obj, T_wg, q_place, target, belief, q, held) -> tuple[Segment, ...]:
        lower = max(LIFT, lift_height(held.name, with_pose(belief, held, T_obj), T_obj))
        T_pre = translate(T_wg, [0.0, 0.0, lower])
        carry = self.planner(belief, held)
        lowering = self.planner(belief, held, touching=(target,))
        try:
            q_pre = carry.kinematics.solve_ik(
                self.T_base_world @ T_pre, self.rng, q_seed=q_place, accept=carry.checker.is_valid
            )
            lower_path = lowering.cartesian_path(q_pre, self.T_base_world @ T_wg)
        except MotionError:
            try:  # the straight line up from the placement's own IK branch, followed downwards
                up = lowering.cartesian_path(q_place, self.T_base_world @ T_pre)
                lower_path = self._timed(up.positions[::-1])
                q_pre = up.positions[-1]
            except MotionError:  # last: a collision-checked joint-space move down (not a straight line)
                q_pre = carry.kinematics.solve_ik(
                    self.T_base_world @ T_pre, self.rng, q_seed=q_place, accept=carry.checker.is_valid
                )
                lower_path = lowering.plan(q_pre, q_place, time_limit=self.time_limit)
        transfer = carry.plan(q, q_pre, time_limit=self.time_limit)
        released = with_pose(belief, held, T_obj)
        opening, retreat = self._release(released, held, lower_path.positions[-1], T_wg)
        return (
            Segment("transfer", transfer, held=held),
            Segment("lower", lower_path, held=held, touching=(target,)),
            Segment("open", gripper="open", touching=(held.name,), opening=opening),
            Segment("retreat", retreat, touching=(held.name,), world=released, opening=opening),
        )

    def _release(self, released: Scene, held: Held, q: np.ndarray, T_wg: Pose) -> tuple[float, JointTrajectory]:
        """The fingers' opening [m] at a release and the retreat from it: fully open where the open
        gripper clears everything else there, else `held`'s own opening (a tight bin). The retreat
        may touch the released object, so fingers left close to it can drag it along (a spray
        bottle's head, wider than its grasped neck, was lifted and toppled)."""
        others = fcl_objects(Scene(tuple(o for o in released.objects if o.name != held.name)))
        if held.opening < GRIPPER_OPEN and gripper_free(T_wg, others, STANDOFF, GRIPPER_OPEN):
            try:
                return GRIPPER_OPEN, self._retreat(released, held.name, q, T_wg, GRIPPER_OPEN)
            except MotionError:  # no retreat with the fingers so wide: as the grasp needs
                pass
        return held.opening, self._retreat(released, held.name, q, T_wg, held.opening)

    def _timed(self, path: np.ndarray) -> JointTrajectory:
        fetch = self.planner(Scene(())).fetch
        return time_parameterize(np.asarray(path), fetch.joint_names, fetch.velocity, fetch.acceleration)

    def _retreat(
        self, world: Scene, released: str, q: np.ndarray, T_wg: Pose, opening: float = GRIPPER_OPEN
    ) -> JointTrajectory:
        """The straight retreat from a released object, the fingers at `opening` [m]: back along the
        approach, else straight up, else back and up (the first that is free); else a joint-space
        move up."""
        away = self.planner(world, touching=(released,), opening=opening)
        back = -T_wg.rotation[:, 0]
        up = np.array([0.0, 0.0, 1.0])
        last: MotionError | None = None
        for direction in (back, up, (back + up) / np.linalg.norm(back + up)):
            try:
                return away.cartesian_path(q, self.T_base_world @ translate(T_wg, LIFT * direction))
            except MotionError as exc:
                last = exc
        try:  # last: a collision-checked joint-space move to an IK solution above (not a straight line)
            q_up = away.kinematics.solve_ik(
                self.T_base_world @ translate(T_wg, LIFT * up), self.rng, q_seed=q, accept=away.checker.is_valid
            )
            return away.plan(q, q_up, time_limit=self.time_limit)
        except MotionError:
            assert last is not None
            raise last from None


def _release(width: float) -> float:
    """The fingers' opening [m] when they let go of (and while they carry) an object grasped across
    `width` [m]."""
    return min(width + 2 * RELEASE_CLEARANCE, GRIPPER_OPEN)


def _raised(T_base_gripper: Pose, dz: float, T_world_base: Pose) -> Pose:
    """`T_base_gripper` moved `dz` [m] up the world's vertical."""
    up = T_world_base.inverse().rotation @ np.array([0.0, 0.0, dz])
    return Pose.from_rt(T_base_gripper.rotation, T_base_gripper.translation + up)
