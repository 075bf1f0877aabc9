"""The loop when an action does not refine because of its slot: the slot is set aside (not free for
the planner) and the loop replans, unless the goal names the slot or no plan avoids it; and the
PDDL edit behind it (`planner.pddl.without_init_atoms`)."""

from __future__ import annotations

import dataclasses

import pytest
from helpers import run_spec

from goalscene.domain.errors import MotionError
from goalscene.execution.loop import RunStatus
from goalscene.execution.refine import Refiner
from goalscene.planner.frontend import read_domain, read_problem
from goalscene.planner.pddl import Atom, without_init_atoms
from goalscene.problems.loop_scenes import ROW, Spec


def _swap(slots: tuple[str, ...], goal: str = "(on a b)") -> Spec:
    """b on a at q1, the other `slots` free: the goal puts a on b, so b must be parked on a slot."""
    return Spec("swap", "park b", {"a": ("block", "q1"), "b": ("block", "a")}, {k: ROW[k] for k in slots}, [goal])


def _refuse_first_slot(monkeypatch, method: str) -> dict[str, str]:
    """Make `Refiner.<method>` (`_placement`: the pick's check of the next placement fails too;
    `_place`: only the placement itself) raise MotionError for the first slot a place asks for;
    returns {'slot': that slot} once it is known."""
    bad: dict[str, str] = {}
    original = getattr(Refiner, method)

    def refusing(self, action, belief, *args, **kwargs):
        if action.name == "place":
            slot = bad.setdefault("slot", action.args[3])
            if action.args[3] == slot:
                raise MotionError(f"{action}: refused by the test")
        return original(self, action, belief, *args, **kwargs)

    monkeypatch.setattr(Refiner, method, refusing)
    return bad


@pytest.mark.parametrize("method", ["_placement", "_place"])
def test_a_slot_without_a_placement_is_set_aside_and_the_loop_replans(method, monkeypatch, tmp_path):
    """With `_placement` refused the pick before the placement finds no grasp (the failure is
    found at the pick, which refines alone); with `_place` the placement itself fails while b is
    held. Either way the slot is set aside, the next plan parks b elsewhere, and the goal holds."""
    bad = _refuse_first_slot(monkeypatch, method)
    lines: list[str] = []
    result = run_spec(_swap(("q1", "q2", "q3", "q4")), tmp_path, progress=lines.append)
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert result.replans == 1 and len(result.plans) == 2
    slot = bad["slot"]
    assert any(a.args[3:] == (slot,) for a in result.plans[0].actions)
    assert not any(slot in a.args for a in result.plans[1].actions)
    assert not any(slot in s.action for s in result.steps)
    assert any(f"slot {slot} set aside" in line for line in lines), lines
    # nothing was sent for the action that did not refine: b was unstacked once
    assert [s.action for s in result.steps].count("(unstack fetch b a)") == 1


def test_a_slot_the_goal_names_is_not_set_aside(monkeypatch, tmp_path):
    bad = _refuse_first_slot(monkeypatch, "_place")
    spec = Spec("move", "a to q3", {"a": ("block", "q1")}, {k: ROW[k] for k in ("q1", "q2", "q3")}, ["(pose a q3)"])
    result = run_spec(spec, tmp_path)
    assert bad["slot"] == "q3"
    assert result.status is RunStatus.FAILED and result.exit_code == MotionError.exit_code, result.reason
    assert result.replans == 0 and "refused by the test" in result.reason


def test_a_pick_that_fails_for_a_goal_slot_blames_the_placement(monkeypatch, tmp_path):
    """The goal's slot has no placement, so no grasp of the pick before it serves; the pick alone
    refines, so the error names the placement (it named only the pick, whose grasps are fine)."""
    bad = _refuse_first_slot(monkeypatch, "_placement")
    spec = Spec("move", "a to q3", {"a": ("block", "q1")}, {k: ROW[k] for k in ("q1", "q2", "q3")}, ["(pose a q3)"])
    result = run_spec(spec, tmp_path)
    assert bad["slot"] == "q3" and result.exit_code == MotionError.exit_code, result.reason
    assert result.reason.startswith(
        "(place fetch a table q3): a can be picked, but no grasp of it also lets the arm release it there "
        "((pick fetch a table q1) with this placement: none of"
    ), result.reason
    assert not result.steps and result.replans == 0


def test_with_no_replan_left_the_placement_failure_is_the_motion_error(monkeypatch, tmp_path):
    from goalscene.execution.loop import LoopSettings

    _refuse_first_slot(monkeypatch, "_place")
    result = run_spec(_swap(("q1", "q2", "q3", "q4")), tmp_path, settings=LoopSettings(max_replans=0))
    assert result.exit_code == MotionError.exit_code and "refused by the test" in result.reason, result.reason
    assert result.replans == 0


def test_a_goal_that_needs_the_set_aside_slot_is_the_motion_error(monkeypatch, tmp_path):
    """Only q2 is free to park b: set aside, no plan remains; the failure stays a motion error
    (exit 13) and says so, not a planner's 'unsolvable'."""
    _refuse_first_slot(monkeypatch, "_place")
    result = run_spec(_swap(("q1", "q2")), tmp_path)
    assert result.status is RunStatus.FAILED and result.exit_code == MotionError.exit_code, result.reason
    assert (
        result.reason
        == "no plan reaches the goal without the slot set aside (q2: (place fetch b table q2) does not refine)"
    )


_PROBLEM = """; a comment (free q1) that stays out of the written text
(define (problem p) (:domain tabletop)
  (:objects fetch - robot  table - surface  a - movable  q1 q2 - pose-symbol  top block - geometry-symbol)
  (:init (handempty fetch) (geom table top) (geom a block) (pose-on q1 table) (pose-on q2 table)
         (on a table) (pose a q1) (clear a) (FREE q2))
  (:goal (and (pose a q2) (free q1))))
"""


def test_init_atoms_are_taken_out_of_init_only_and_the_rest_reads_back_the_same():
    from goalscene.domain import TABLETOP_DOMAIN

    domain = read_domain(TABLETOP_DOMAIN.read_text(), "domain")
    before = read_problem(_PROBLEM, "p", domain)
    text = without_init_atoms(_PROBLEM, frozenset({Atom("free", ("q2",)), Atom("free", ("q1",))}), "p")
    after = read_problem(text, "p", domain)
    assert after.init == before.init - {Atom("free", ("q2",))}
    assert after.goal == before.goal and after.objects == before.objects and after.name == before.name
    assert read_problem(without_init_atoms(_PROBLEM, frozenset(), "p"), "p", domain) == before


def test_a_pick_that_fails_alone_sets_no_slot_aside(monkeypatch, tmp_path):
    """No grasp of b refines at all: the fault is not the slot's, so no slot is set aside and the
    pick's motion error ends the run at once (before: every slot in turn, then a replanning limit)."""
    original = Refiner._pick

    def no_grasp_of_b(self, action, *args, **kwargs):
        if action.args[1] == "b":
            raise MotionError(f"{action}: no grasp, by the test")
        return original(self, action, *args, **kwargs)

    monkeypatch.setattr(Refiner, "_pick", no_grasp_of_b)
    result = run_spec(_swap(("q1", "q2", "q3", "q4")), tmp_path)
    assert result.status is RunStatus.FAILED and result.exit_code == MotionError.exit_code, result.reason
    assert result.replans == 0 and "no grasp, by the test" in result.reason and not result.steps


_TOWERS = """(define (problem towers) (:domain tabletop)
  (:objects fetch - robot  table tray - surface  b1 b2 b3 b4 c1 c2 - movable
            s1 s2 s3 s4 s5 r1 r2 r3 - pose-symbol  top board block tin - geometry-symbol)
  (:init (handempty fetch) (geom table top) (geom tray board) (geom b1 block) (geom b2 block) (geom b3 block)
         (geom b4 block) (geom c1 tin) (geom c2 tin) (flat-top block)
         (pose-on s1 table) (pose-on s2 table) (pose-on s3 table) (pose-on s4 table) (pose-on s5 table)
         (pose-on r1 tray) (pose-on r2 tray) (pose-on r3 tray)
         (on b1 table) (pose b1 s1) (on b2 b1) (clear b2) (on b3 table) (pose b3 s2) (on b4 b3) (clear b4)
         (on c1 table) (pose c1 s3) (clear c1) (on c2 table) (pose c2 s4) (clear c2)
         (free s5) (free r1) (free r2) (free r3))
  (:goal (and (on b1 b2) (on b3 b4) (on c1 tray) (on c2 tray))))
"""


def test_the_loop_plans_with_the_anytime_engine_by_default(tmp_path):
    """Two towers turned over and two cans moved: LAMA-first's plan has 18 actions (it builds a
    tower, takes it down again and parks a block on the tray); the loop's default engine finds the
    12 of the lower bound. Before, the loop planned with LAMA-first."""
    from types import SimpleNamespace

    from goalscene.domain import TABLETOP_DOMAIN
    from goalscene.execution.records import LoopSettings
    from goalscene.execution.run import plan_step
    from goalscene.planner import RUN_ENGINE, plan_problem

    (tmp_path / "towers.pddl").write_text(_TOWERS)
    assert len(plan_problem(tmp_path / "towers.pddl", engine="fast-downward").plan.actions) == 18
    grounded = SimpleNamespace(
        goal_scene=SimpleNamespace(problem=tmp_path / "towers.pddl", domain=TABLETOP_DOMAIN), set_aside=frozenset()
    )
    # the default engine with a generous budget: the search stops once its plan is as short as the
    # lower bound (12), so a loaded machine cannot make the figure flaky
    settings = LoopSettings(plan_timeout=120.0)
    assert settings.engine == RUN_ENGINE
    assert len(plan_step(grounded, settings, None).actions) == 12  # type: ignore[arg-type]
    aside = SimpleNamespace(goal_scene=grounded.goal_scene, set_aside=frozenset({"s5", "r3"}))
    plan = plan_step(aside, settings, None)  # type: ignore[arg-type]
    assert not any({"s5", "r3"} & set(a.args) for a in plan.actions)


def test_a_pick_that_runs_out_of_grasps_after_empty_closes_perceives_afresh(monkeypatch, tmp_path):
    """Every grasp closes on air (8 cm short), and after the first no other candidate refines: the
    belief is in doubt, not the next placement's slot, so the loop perceives afresh and replans
    (here into its replanning limit) and sets no slot aside."""
    import dataclasses

    import numpy as np

    from goalscene.domain.errors import ExecutionError
    from goalscene.execution.loop import LoopSettings
    from goalscene.execution.run import gps_grasps

    short = np.eye(4)
    short[0, 3] = -0.08
    ranked = gps_grasps()

    def short_grasps(name, belief, last):
        r = ranked(name, belief, last)
        return dataclasses.replace(
            r, T_base_gripper=r.T_base_gripper @ short, T_object_gripper=r.T_object_gripper @ short
        )

    original = Refiner.refine

    def one_candidate(self, action, belief, q, held=None, next_action=None, skip=frozenset(), last=False):
        if skip:
            raise MotionError(f"{action}: no other grasp, by the test")
        return original(self, action, belief, q, held, next_action, skip, last)

    monkeypatch.setattr(Refiner, "refine", one_candidate)
    lines: list[str] = []
    result = run_spec(
        _swap(("q1", "q2", "q3", "q4")),
        tmp_path,
        grasps=short_grasps,
        settings=LoopSettings(max_replans=0),
        progress=lines.append,
    )
    assert result.exit_code == ExecutionError.exit_code, result.reason
    assert "held nothing and no other refines; perceived afresh" in result.reason
    assert not any("set aside" in line for line in lines), lines


def test_a_run_does_not_end_holding_what_the_goal_never_asked_for(tmp_path):
    """A goal that only clears a block is met by one unstack, which leaves the other block in the
    gripper; `run` asks for the hand to be empty too (unless the goal says what it holds), so the
    block is put down and the scene ends with every object standing."""
    from goalscene.domain.scenefile import Fact, load_goal_scene
    from goalscene.execution.run import hand_empty_at_the_end

    result = run_spec(_swap(("q1", "q2"), "(clear a)"), tmp_path)
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert [s.action.split()[0] for s in result.steps] == ["(unstack", "(place"]
    scene = load_goal_scene(tmp_path / "swap.pddl")
    assert hand_empty_at_the_end(scene).goal == (*scene.goal, Fact("handempty", ("fetch",)))
    held = dataclasses.replace(scene, goal=(Fact("has", ("fetch", "a")),))
    assert hand_empty_at_the_end(held).goal == held.goal  # the goal says what the hand holds: as it is


def test_the_release_opens_wider_than_the_fingers_stopped():
    """The fingers stop where the object stops them, which may be wider than the grasp's pair (a
    bottle's neck grasped, a pad meeting its shoulder): the release opening is then taken from
    where they are (+ RELEASE_CLEARANCE either side), since the grasp's own (narrower) would close
    them on the object and the place would never let it go (the helper's meshes: exit 14)."""
    from types import SimpleNamespace

    from goalscene.domain.types import Geometry, Pose, ShapeKind
    from goalscene.execution.backend import GRIPPER_OPEN
    from goalscene.execution.loop import Loop
    from goalscene.execution.placement import Held
    from goalscene.execution.refine import RELEASE_CLEARANCE

    held = Held("bottle", Geometry(ShapeKind.BOX, (0.03, 0.03, 0.2)), Pose.identity(), opening=0.04)
    loop = Loop.__new__(Loop)
    for closed_at, opening in (
        (0.0465, 0.0465 + 2 * RELEASE_CLEARANCE),  # stopped wider than the release: it would close them
        (0.037, 0.037 + 2 * RELEASE_CLEARANCE),  # the release would open them 3 mm only
        (0.028, 0.04),  # where the grasp said, or near it: as it was
        (0.034, 0.04),
        (0.099, GRIPPER_OPEN),
    ):
        loop.backend = SimpleNamespace(joint_state=lambda c=closed_at: SimpleNamespace(gripper=c))  # type: ignore[assignment]
        assert loop._as_held(held).opening == pytest.approx(opening)
    assert loop._as_held(None) is None


def test_a_release_in_the_open_opens_the_fingers_fully(tmp_path):
    """Where the open gripper clears everything else, the fingers open fully to let go (the retreat
    may touch the released object, so fingers left 5 mm from it dragged a spray bottle up by its
    head and toppled it); in a tight bin they open only as wide as the slot allows (test_preshape)."""
    import json

    from goalscene.execution.backend import GRIPPER_OPEN

    spec = Spec("move", "a to q3", {"a": ("block", "q1")}, {k: ROW[k] for k in ("q1", "q2", "q3")}, ["(pose a q3)"])
    result = run_spec(spec, tmp_path)
    assert result.status is RunStatus.SUCCEEDED, result.reason
    place = json.loads((tmp_path / "run" / "step-02" / "action.json").read_text())
    opening = {s["name"]: s.get("opening") for s in place["segments"]}["open"]
    assert opening == pytest.approx(GRIPPER_OPEN)
