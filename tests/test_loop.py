"""The plan-and-execute loop on the simulated Fetch: each operator's refinement executed, the run
folder's ROS-shaped trajectories (ground-truth perception for a first view, tracking after)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from helpers import run_spec as run

from goalscene.domain.errors import PerceptionError
from goalscene.execution.loop import RunStatus
from goalscene.execution.run import run_scene
from goalscene.perception.plugin import GroundTruthEstimator
from goalscene.problems.loop_scenes import BIN_AT, ROW, Spec


def test_pick_then_place_a_box_and_the_trajectories_are_ros_shaped(tmp_path):
    spec = Spec(
        "pp",
        "pick and place",
        {"a": ("block", "q1"), "b": ("block", "q2")},
        {k: ROW[k] for k in ("q1", "q2", "q3")},
        ["(pose a q3)"],
    )
    result = run(spec, tmp_path)
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert result.goal_true and result.goal_perceived
    assert [s.action for s in result.steps] == ["(pick fetch a table q1)", "(place fetch a table q3)"]
    assert result.steps[0].grasp_rank is not None and result.steps[1].grasp_rank is None
    run_dir = tmp_path / "run"
    assert (run_dir / "report.png").stat().st_size > 10_000
    summary = json.loads((run_dir / "run.json").read_text())
    assert summary["status"] == "succeeded" and summary["plans"] == [
        ["(pick fetch a table q1)", "(place fetch a table q3)"]
    ]
    files = sorted(run_dir.glob("step-*/attempt-*/*.json"))
    assert {f.stem.split("-", 1)[1] for f in files} == {"transit", "approach", "lift", "transfer", "lower", "retreat"}
    for f in files:
        msg = json.loads(f.read_text())
        assert msg["joint_names"][0] == "torso_lift_joint" and len(msg["joint_names"]) == 8
        t = [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in msg["points"]]
        assert t[0] == 0.0 and all(b >= a for a, b in zip(t, t[1:]))
        assert all(len(p["positions"]) == 8 and len(p["velocities"]) == 8 for p in msg["points"])
        assert all(0 <= p["time_from_start"]["nanosec"] < 1_000_000_000 for p in msg["points"])
    action = json.loads((run_dir / "step-01" / "action.json").read_text())
    assert action["grasp"]["rank"] == result.steps[0].grasp_rank and len(action["grasp"]["T_object_gripper"]) == 4


def test_unstack_then_place(tmp_path):
    spec = Spec(
        "us",
        "unstack",
        {"b": ("block", "q1"), "a": ("block", "b")},
        {k: ROW[k] for k in ("q1", "q2")},
        ["(pose a q2)", "(clear b)"],
    )
    result = run(spec, tmp_path)
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert result.steps[0].action == "(unstack fetch a b)"
    assert result.replans == 0


def test_put_into_a_bin(tmp_path):
    spec = Spec(
        "pb",
        "into the bin",
        {"a": ("block", "q1"), "c": ("block", "q2")},
        {k: ROW[k] for k in ("q1", "q2")},
        ["(in a bin)"],
        BIN_AT,
        {"bin-q1": (0.64, 0.24)},
    )
    result = run(spec, tmp_path)
    assert result.status is RunStatus.SUCCEEDED, result.reason
    assert [s.action for s in result.steps][-1] == "(put-in fetch a bin bin-q1)"
    facts = (tmp_path / "run" / f"step-{len(result.steps):02d}" / "facts.txt").read_text()
    assert "(in a bin)" in facts and "(pose a bin-q1)" in facts
    z = json.loads((tmp_path / "run" / f"step-{len(result.steps):02d}" / "estimate.json").read_text())
    a = next(o for o in z["objects"] if o["name"] == "a")
    assert np.hypot(a["T_world_object"][0][3] - 0.64, a["T_world_object"][1][3] - 0.24) < 0.02


def test_demo_runs_the_loop_on_the_default_scene(tmp_path, monkeypatch, capsys):
    """`goalscene demo` is `goalscene run seed --out runs/demo`, with run's options (the loop itself
    is the other tests'; here it is stood in for)."""
    import goalscene.execution.run as run_module
    from goalscene.cli import main
    from goalscene.execution.loop import RunResult

    calls = []

    def fake_run_scene(problem, **kwargs):
        calls.append((problem, kwargs))
        return RunResult("seed", RunStatus.SUCCEEDED, "the goal holds", 0, (), (), 0, 0, 0.0, 0.0, True, True)

    monkeypatch.setattr(run_module, "run_scene", fake_run_scene)
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--estimator", "ground-truth", "--seed", "3", "--max-replans", "2"]) == 0
    (problem, kwargs), *rest = calls
    assert problem == "seed" and not rest
    assert kwargs["out"] == Path("runs/demo") and (tmp_path / "runs" / "demo").is_dir()
    assert kwargs["seed"] == 3 and kwargs["settings"].max_replans == 2
    assert "report: runs/demo/report.png" in capsys.readouterr().out


class FirstView(GroundTruthEstimator):
    """Records, for the first frame it is given, how far [px] inside the image each object's disc of
    radius 5 cm lies (negative: partly out of the view), then stops the run."""

    def __init__(self) -> None:
        super().__init__()
        self.margins: dict[str, float] = {}

    def _estimate(self, frame, names, rng, progress):
        K = frame.intrinsics
        for n in names:
            x, y, z = frame.ground_truth[n].translation
            u, v, r = K.fx * x / z + K.cx, K.fy * y / z + K.cy, K.fx * 0.05 / z
            self.margins[n] = min(u, K.width - u, v, K.height - v) - r
        raise PerceptionError("seen enough")


def test_the_first_view_sees_every_declared_object():
    """The sprays scene's bottles stand 56 cm apart: seen from the tuck's low head, with the head at
    the objects' mean, one was out of the view (the filter then put it onto the other)."""
    viewer = FirstView()
    result = run_scene("sprays", seed=0, estimator=viewer)
    assert result.exit_code == PerceptionError.exit_code and "seen enough" in result.reason
    assert set(viewer.margins) == {"s1", "s2", "a"}
    assert min(viewer.margins.values()) > 10, viewer.margins
