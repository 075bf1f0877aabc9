"""Refinement of picks through grasping's feasibility: ranks skipped, the caller's own check (the next
placement), and a pick whose grasp must suit the place that follows."""

import numpy as np
import pytest
from helpers import write_spec

from goalscene.domain.errors import GraspError
from goalscene.domain.scenefile import load_goal_scene
from goalscene.domain.types import Action, Geometry, ObjectRole, Pose, Scene, SceneObject
from goalscene.execution.fetch import READY
from goalscene.execution.refine import APPROACH_CLEARANCE, Refiner
from goalscene.execution.run import gps_grasps
from goalscene.grasping import first_feasible, rank_grasps, world_checker
from goalscene.problems.loop_scenes import ROW, TOP, Spec


def box_on_table() -> Scene:
    table = SceneObject(
        "table", ObjectRole.SURFACE, Geometry("box", (0.6, 1.2, 0.05)), Pose.from_xyz_rpy((0.85, 0, TOP - 0.025))
    )
    box = SceneObject(
        "box", ObjectRole.MOVABLE, Geometry("box", (0.05, 0.05, 0.10)), Pose.from_xyz_rpy((0.65, 0, TOP + 0.05))
    )
    return Scene((table, box))


def test_first_feasible_skips_ranks_and_asks_the_callers_check():
    scene = box_on_table()
    ranking = rank_grasps(scene, "box")
    checker = world_checker(scene)
    best = first_feasible(ranking, checker, np.random.default_rng(0))
    other = first_feasible(ranking, checker, np.random.default_rng(0), skip={best.rank})
    assert other.rank != best.rank and best.rank not in {r.rank for r in other.rejected}
    asked: list[int] = []

    def check(k: int) -> str:
        asked.append(k)
        return "" if k > best.rank + 3 else "not where it goes next"

    chosen = first_feasible(ranking, checker, np.random.default_rng(0), check=check)
    assert chosen.rank > best.rank + 3 and chosen.rank == asked[-1]
    by_check = [r for r in chosen.rejected if r.kind == "check"]
    assert by_check and all(r.summary == "not where it goes next" and r.rank in asked for r in by_check)
    with pytest.raises(GraspError, match="'box'.*most often not where it goes next"):
        first_feasible(ranking, checker, np.random.default_rng(0), check=lambda k: "not where it goes next")


def test_a_grasp_failure_names_what_stopped_the_candidates_in_reach():
    """Out of reach is the commonest reason wherever most candidates come from beyond the object;
    the message then also names what stopped the rest (the reason a user can act on)."""
    from goalscene.grasping.feasibility import Rejection, _failure_message

    rejected = [Rejection(k, "reach", "the wrist cannot get there") for k in range(5)]
    rejected += [Rejection(5 + k, "check", "the open gripper collides where (put-in ...) puts it") for k in range(3)]
    rejected.append(Rejection(9, "collision", "the gripper's approach hits bin/wall+x", "bin/wall+x"))
    message = _failure_message("b3", rejected, 12)
    assert message == (
        "no feasible grasp for object 'b3': 9 of its 12 candidates tried, most often out of the arm's reach (5); "
        "of those in reach, most often the open gripper collides where (put-in ...) puts it (3)"
    )
    assert _failure_message("b3", rejected[4:], 12).endswith(
        "most often the open gripper collides where (put-in ...) puts it (3)"
    )


@pytest.fixture(scope="module")
def far_slot(tmp_path_factory):
    """Block a at q1 goes to slot `far` at x = 0.86 m, beyond where a top-down grasp can put it."""
    slots = {"q1": ROW["q1"], "q2": ROW["q2"], "far": (0.86, 0.0)}
    spec = Spec("far", "a far slot", {"a": ("block", "q1"), "b": ("block", "q2")}, slots, ["(pose a far)"])
    return load_goal_scene(write_spec(spec, tmp_path_factory.mktemp("far")))


PICK = Action("pick", ("fetch", "a", "table", "q1"))
PLACE = Action("place", ("fetch", "a", "table", "far"))


def test_a_pick_takes_the_grasp_that_the_next_placement_allows(far_slot):
    refiner = Refiner(far_slot, gps_grasps(), np.random.default_rng(0))
    alone = refiner.refine(PICK, far_slot.initial, READY[0])
    picked = refiner.refine(PICK, far_slot.initial, READY[0], next_action=PLACE)
    assert picked.grasp_rank > alone.grasp_rank
    assert any(f"where {PLACE} puts it" in r for r in picked.rejected)
    assert [s.name for s in picked.segments] == ["pre-shape", "transit", "approach", "close", "lift"]
    assert picked.segments[0].opening == pytest.approx(picked.grasp.width + 2 * APPROACH_CLEARANCE)
    q = picked.segments[-1].trajectory.positions[-1]
    placed = refiner.refine(PLACE, far_slot.initial, q, held=picked.held_after)
    assert [s.name for s in placed.segments] == ["transfer", "lower", "open", "retreat"]
    assert np.hypot(*(placed.T_world_placed.translation[:2] - [0.86, 0.0])) < 1e-6
    for segment in (*picked.segments, *placed.segments):  # what the loop re-checks before sending
        refiner.validate(segment, far_slot.initial)


def test_ranks_that_failed_before_are_not_tried_again(far_slot):
    refiner = Refiner(far_slot, gps_grasps(), np.random.default_rng(0))
    first = refiner.refine(PICK, far_slot.initial, READY[0])
    again = refiner.refine(PICK, far_slot.initial, READY[0], skip=frozenset({first.grasp_rank}))
    assert again.grasp_rank != first.grasp_rank
    assert f"#{first.grasp_rank + 1}: failed before" in again.rejected


def test_the_placement_check_finds_the_ik_a_thorough_search_finds():
    """The check's IK (collisions ignored) at the release and pre-place poses is a cheap test,
    but not one that rejects a grasp a thorough search can put there: spray2 of the seed scene
    to a slot well within reach (its one-restart IK rejected every grasp there, no pick refined)."""
    import dataclasses

    from goalscene.domain.errors import MotionError
    from goalscene.execution.placement import LIFT, place_pose, release_poses
    from goalscene.execution.refine import Held, _raised
    from goalscene.problems import resolve_problem

    seed = load_goal_scene(resolve_problem("seed"))
    scene = dataclasses.replace(seed, poses={**seed.poses, "q-right": Pose.from_xyz_rpy((0.80, -0.35, 0.75))})
    belief = scene.initial
    refiner = Refiner(scene, gps_grasps(), np.random.default_rng(0))
    ranking = gps_grasps()("spray2", belief, False)
    place = Action("place", ("fetch", "spray2", "table", "q-right"))
    check = refiner.placement_check(ranking, belief, place)
    assert check is not None
    obj = belief.get("spray2")
    (rest,) = release_poses(
        place_pose(scene, place, belief, Held("spray2", obj.geometry, Pose.identity())), obj.geometry
    )
    kin = refiner.planner(Scene(())).kinematics

    def thorough(T: Pose) -> bool:
        try:
            kin.solve_ik(T, np.random.default_rng(1), q_seed=READY[0], restarts=30)
            return True
        except MotionError:
            return False

    wrong = []
    for k in range(12):
        if "no IK solution where" in check(k):
            T = refiner.T_base_world @ rest @ Pose(ranking.T_object_gripper[k])
            if thorough(T) and thorough(_raised(T, LIFT, refiner.T_world_base)):
                wrong.append(k)
    assert not wrong, wrong


def test_a_ranking_whose_every_candidate_is_skipped_says_so():
    """Not "has no grasp candidate" (it has): the caller skipped them all (they failed before; the
    first 60 are looked at, FeasibilityParams.max_candidates)."""
    scene = box_on_table()
    ranking = rank_grasps(scene, "box")
    checker = world_checker(scene)
    with pytest.raises(GraspError, match=rf"'box': none of its {len(ranking)} candidates tried, 60 skipped"):
        first_feasible(ranking, checker, np.random.default_rng(0), skip=set(range(len(ranking))))
    with pytest.raises(GraspError, match=r"'box': \d+ of its \d+ candidates tried, 2 skipped, most often not here"):
        first_feasible(ranking, checker, np.random.default_rng(0), skip={0, 1}, check=lambda k: "not here")
