"""The loop when the world does not do what the plan expected: an object moved behind the robot's
back (replanning), a placement that tips over (noticed), a goal out of reach (error and exit code),
an impossible estimate (made again; a perception error if it stays impossible)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_spec as run
from helpers import write_spec

from goalscene.cli import main
from goalscene.domain.errors import ExecutionError, MotionError, PerceptionError, UnknownChoiceError
from goalscene.domain.types import ObjectEstimate, Pose, SceneEstimate
from goalscene.execution.loop import RunStatus
from goalscene.execution.run import run_scene
from goalscene.perception.plugin import GroundTruthEstimator
from goalscene.problems.loop_scenes import ROW, TOP, Spec

# a to q3; after the first action (a picked) a hand puts b into q3
_MOVED = Spec(
    "moved",
    "replanning",
    {"a": ("block", "q1"), "b": ("block", "q2")},
    {k: ROW[k] for k in ("q1", "q2", "q3", "q4")},
    ["(pose a q3)"],
)


def _b_into_q3(sim, step):
    if step == 1:
        x, y = ROW["q3"]
        sim.move_object("b", Pose.from_xyz_rpy([x, y, TOP + 0.025]))


def test_an_object_moved_between_two_actions_makes_the_loop_replan(tmp_path):
    """After a is picked, a hand puts b into a's goal slot q3: the facts differ ((free q3) is gone),
    the loop replans (b out of the way first) and still reaches the goal."""
    result = run(_MOVED, tmp_path, after_action=_b_into_q3)
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert result.replans >= 1
    first = result.steps[0]
    assert first.replanned and "(free q3)" in first.missing
    assert len(result.plans) == 1 + result.replans
    assert result.goal_true


def test_a_placement_that_tips_over_is_noticed(tmp_path):
    """The table is moved left so that the goal slot qe lies at its right edge: the released block's
    centre of mass is 1 cm beyond the edge, it tips off onto the floor; perception sees it gone
    (the facts the place should have made are missing) and the loop stops with a reason."""
    slots = {"q1": (0.62, 0.18), "q2": (0.62, 0.06), "qe": (0.62, -0.06)}
    spec = Spec("edge", "a bad slot", {"a": ("block", "q1"), "b": ("block", "q2")}, slots, ["(pose a qe)"])
    problem = write_spec(spec, tmp_path)
    sidecar = tmp_path / "edge.scene.toml"
    text = sidecar.read_text()
    assert "xyz = [0.8500, 0.0000, 0.7250]" in text
    sidecar.write_text(text.replace("xyz = [0.8500, 0.0000, 0.7250]", "xyz = [0.8500, 0.5500, 0.7250]"))
    result = run_scene(problem, seed=1, estimator="ground-truth", out=tmp_path / "run")
    assert [s.action for s in result.steps][-1:] == ["(pick fetch a table q1)"], result.reason
    assert result.status is RunStatus.FAILED and result.goal_true is False
    # the block fell to the floor, which the goal scene does not declare: the perceived scene has an
    # object off every support, so the loop stops with the execution failure (README: exit 14)
    assert result.exit_code == ExecutionError.exit_code == 14, result.reason
    assert "after step" in result.reason and "a is off every support" in result.reason


def test_a_goal_out_of_reach_fails_first_with_its_exit_code(tmp_path):
    far = {"q1": ROW["q1"], "q2": ROW["q2"], "far": (1.20, 0.0)}
    spec = Spec("far", "out of reach", {"a": ("block", "q1"), "b": ("block", "q2")}, far, ["(pose a far)"])
    result = run_scene(write_spec(spec, tmp_path), estimator="ground-truth")
    assert result.status is RunStatus.FAILED
    assert result.exit_code == MotionError.exit_code == 13
    assert "out of the arm's reach: far at x = 1.20 m" in result.reason
    assert not result.steps  # nothing was tried
    code = main(["run", str(tmp_path / "far.pddl"), "--estimator", "ground-truth", "--out", str(tmp_path / "cli")])
    assert code == 13
    assert (tmp_path / "cli" / "run.json").is_file()
    assert np.isfinite(result.total_time)


class FloatingFirst(GroundTruthEstimator):
    """Ground truth, except that the first `bad` estimates put object `lifted` 12 cm above where it
    is (an estimate no physical scene has: it floats)."""

    def __init__(self, lifted: str, bad: int) -> None:
        super().__init__()
        self.lifted, self.bad, self.calls = lifted, bad, 0

    def _estimate(self, frame, names, rng, progress):
        est = super()._estimate(frame, names, rng, progress)
        self.calls += 1
        if self.calls > self.bad:
            return est
        up = Pose.from_xyz_rpy([0.0, 0.0, 0.12])
        objs = tuple(
            ObjectEstimate(
                o.name, est.T_world_camera.inverse() @ up @ o.T_world_object, up @ o.T_world_object, 0.0, 0.0
            )
            if o.name == self.lifted
            else o
            for o in est.objects
        )
        return SceneEstimate(objs, est.T_world_camera, est.score, est.trace, est.estimator)


def two_blocks(tmp_path) -> str:
    spec = Spec(
        "pp",
        "pick and place",
        {"a": ("block", "q1"), "b": ("block", "q2")},
        {k: ROW[k] for k in ("q1", "q2", "q3")},
        ["(pose a q3)"],
    )
    return write_spec(spec, tmp_path)


def test_an_impossible_first_estimate_is_made_again_before_anything_is_planned(tmp_path):
    lines: list[str] = []
    estimator = FloatingFirst("a", bad=1)
    result = run_scene(two_blocks(tmp_path), seed=1, estimator=estimator, progress=lines.append)
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert estimator.calls == 2 and result.replans == 0
    assert any("re-estimating afresh" in line and "a floats" in line for line in lines), lines


def test_an_estimate_that_stays_impossible_is_a_perception_error(tmp_path):
    result = run_scene(two_blocks(tmp_path), seed=1, estimator=FloatingFirst("a", bad=2))
    assert result.status is RunStatus.FAILED and not result.steps
    assert result.exit_code == PerceptionError.exit_code == 12, result.reason
    assert "stays impossible after a re-estimate" in result.reason and "a floats" in result.reason
    assert result.perception_time > 0  # the failed estimates' time is counted


def test_grasps_that_hold_nothing_make_the_loop_perceive_afresh_and_replan(tmp_path):
    """Every candidate is held 8 cm short of the object (the pads close on air): after the retries
    the loop perceives the scene afresh and replans, until the replanning limit stops it."""
    import dataclasses

    from goalscene.execution.loop import LoopSettings
    from goalscene.execution.run import gps_grasps

    short = np.eye(4)
    short[0, 3] = -0.08  # back along the gripper's approach (its x axis)
    ranked = gps_grasps()

    def short_grasps(name, belief, last):
        r = ranked(name, belief, last)
        return dataclasses.replace(
            r, T_base_gripper=r.T_base_gripper @ short, T_object_gripper=r.T_object_gripper @ short
        )

    lines: list[str] = []
    settings = LoopSettings(max_replans=1, max_grasp_retries=1)
    result = run_scene(
        two_blocks(tmp_path),
        seed=1,
        estimator="ground-truth",
        settings=settings,
        grasps=short_grasps,
        progress=lines.append,
    )
    assert result.status is RunStatus.FAILED and result.exit_code == ExecutionError.exit_code
    assert result.replans == 2 and "replanning limit (1)" in result.reason and "perceived afresh" in result.reason
    assert result.grasp_retries == 2 * (settings.max_grasp_retries + 1)  # both picks given up on count theirs
    assert any("closed on nothing" in line and "perceived afresh" in line for line in lines), lines


def test_a_bad_plan_timeout_is_a_usage_error_and_leaves_no_run_folder(tmp_path, capsys):
    with pytest.raises(SystemExit) as caught:
        main(["run", "seed", "--plan-timeout", "0", "--out", str(tmp_path / "run")])
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert "--plan-timeout: must be positive, got 0" in err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("option,valid", [("--estimator", "ground-truth"), ("--engine", "fast-downward-anytime")])
def test_an_unknown_estimator_or_engine_is_its_error_and_leaves_no_run_folder(option, valid, tmp_path, capsys):
    code = main(["run", "seed", option, "no-such-choice", "--out", str(tmp_path / "run")])
    assert code == UnknownChoiceError.exit_code == 11
    err = capsys.readouterr().err
    assert "no-such-choice" in err and valid in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


_SUPPORT_PDDL = """(define (problem lifted) (:domain tabletop)
  (:objects fetch - robot  table - surface  post crate - movable  s1 s2 - pose-symbol
            top post-shape crate-shape - geometry-symbol)
  (:init (handempty fetch) (geom table top) (geom post post-shape) (geom crate crate-shape)
         (flat-top post-shape) (pose-on s1 table) (pose-on s2 table)
         (on post table) (pose post s1) (clear post) (on crate table) (pose crate s2) (clear crate))
  (:goal (on crate post)))
"""
_SUPPORT_TOML = """frame = "support"
[geometry.top]
box = [0.8, 0.8, 0.04]
[geometry.post-shape]
cylinder = [0.035, 0.06]
[geometry.crate-shape]
box = [0.05, 0.05, 0.04]
[object.table]
geometry = "top"
xyz = [0.1, 0.0, -0.02]
[object.post]
geometry = "post-shape"
xyz = [0.0, 0.09, 0.03]
[object.crate]
geometry = "crate-shape"
xyz = [0.02, -0.09, 0.02]
[pose.s1]
xyz = [0.0, 0.09, 0.0]
[pose.s2]
xyz = [0.02, -0.09, 0.0]
"""


def test_a_support_plane_scene_is_set_on_a_table_before_the_robot(tmp_path):
    from goalscene.domain.scenefile import load_goal_scene
    from goalscene.execution.run import IN_FRONT, TABLE_HEIGHT, before_the_robot

    (tmp_path / "lifted.pddl").write_text(_SUPPORT_PDDL)
    (tmp_path / "lifted.scene.toml").write_text(_SUPPORT_TOML)
    g = load_goal_scene(tmp_path / "lifted.pddl")
    placed = before_the_robot(g)
    assert placed.frame == "world" and before_the_robot(placed) is placed
    xy = np.mean([placed.initial.get(n).T_world_object.translation[:2] for n in ("post", "crate")], axis=0)
    assert np.allclose(xy, IN_FRONT, atol=1e-9)
    assert placed.initial.get("table").T_world_object.translation[2] == pytest.approx(TABLE_HEIGHT - 0.02)
    for q, obj in (("s1", "post"), ("s2", "crate")):  # slots move with their objects
        assert placed.T_world_at(obj, q).isclose(placed.initial.get(obj).T_world_object, atol=1e-9)
    # before: the scene was built with its table top at the robot's feet, under the base
    result = run_scene(tmp_path / "lifted.pddl", estimator="ground-truth")
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert [s.action.split()[0] for s in result.steps] == ["(pick", "(stack"]


_BAR_PDDL = """(define (problem stand-up) (:domain tabletop)
  (:objects fetch - robot  table - surface  bar - movable  s1 s2 - pose-symbol  top bar-shape - geometry-symbol)
  (:init (handempty fetch) (geom table top) (geom bar bar-shape) (pose-on s1 table) (pose-on s2 table)
         (on bar table) (pose bar s1) (clear bar) (free s2))
  (:goal (pose bar s2)))
"""
_BAR_TOML = """[geometry.top]
box = [0.8, 1.2, 0.05]
[geometry.bar-shape]
box = [0.03, 0.04, 0.12]
[object.table]
geometry = "top"
xyz = [0.85, 0.0, 0.725]
[object.bar]
geometry = "bar-shape"
xyz = [0.65, -0.15, 0.81]
[pose.s1]
xyz = [0.65, -0.15, 0.75]
[pose.s2]
xyz = [0.65, 0.15, 0.75]
rpy = [0.0, %s, 0.0]
"""


@pytest.mark.parametrize("pitch,face", [(1.5708, "x up, not its z"), (3.14159, None), (0.0, None)])
def test_a_goal_slot_that_needs_the_object_on_another_face_fails_before_any_action(pitch, face, tmp_path):
    from goalscene.domain.scenefile import load_goal_scene
    from goalscene.execution.placement import check_orientations

    (tmp_path / "stand-up.pddl").write_text(_BAR_PDDL)
    (tmp_path / "stand-up.scene.toml").write_text(_BAR_TOML % pitch)
    g = load_goal_scene(tmp_path / "stand-up.pddl")
    if face is None:  # upright, or upside down (the same face under the box's symmetry)
        check_orientations(g)
        return
    with pytest.raises(MotionError, match=rf"goal \(pose bar s2\) needs bar turned onto another face \(its {face}\)"):
        check_orientations(g)
    # before: six identical futile placements and 'replanning limit (5) reached', exit 14
    result = run_scene(tmp_path / "stand-up.pddl", estimator="ground-truth")
    assert result.exit_code == MotionError.exit_code and not result.steps, result.reason


def test_a_replan_that_finds_no_plan_says_after_which_action_and_why(tmp_path, monkeypatch):
    """When the world surprises the loop and no plan remains, the error says when (after which
    action), why it replanned and the perceived state, not only the planner's 'cannot be reached'."""
    from goalscene.domain.errors import UnsolvableGoalError
    from goalscene.execution import run as run_module

    calls: list[int] = []
    plan_step = run_module.plan_step

    def second_unsolvable(grounded, settings, step_dir):
        calls.append(1)
        if len(calls) > 1:
            raise UnsolvableGoalError("fast-downward-anytime: the goal cannot be reached from the initial state")
        return plan_step(grounded, settings, step_dir)

    monkeypatch.setattr(run_module, "plan_step", second_unsolvable)
    result = run(_MOVED, tmp_path, after_action=_b_into_q3)
    assert result.exit_code == UnsolvableGoalError.exit_code, result.reason
    assert result.reason.startswith("replanning after action 1 (facts differ from the expected: "), result.reason
    assert "cannot be reached" in result.reason and "perceived: " in result.reason and "(pose b " in result.reason
