"""The fingers open no wider than a grasp needs: pre-shaped to the object's width and a clearance
on the way in, a little wider than it when they let go; so a block goes into a bin slot beside
the bin's wall, where the fully open gripper (0.10 m) does not fit."""

from __future__ import annotations

import numpy as np
import pytest

from goalscene.domain.scenefile import load_goal_scene
from goalscene.execution.loop import RunStatus
from goalscene.execution.refine import APPROACH_CLEARANCE, RELEASE_CLEARANCE
from goalscene.execution.run import run_scene

_TIGHT_PDDL = """(define (problem tight-bin) (:domain tabletop)
  (:objects fetch - robot  table - surface  bin - container  a - movable  p1 q1 q2 - pose-symbol
            top cube narrow-bin - geometry-symbol)
  (:init (handempty fetch) (geom table top) (geom bin narrow-bin) (geom a cube) (flat-top cube)
         (pose-on p1 table) (pose-in q1 bin) (pose-in q2 bin) (free q1) (free q2)
         (on a table) (pose a p1) (clear a) (on bin table))
  (:goal (in a bin)))
"""
# the bin is 10 cm wide inside; its slots lie 2.5 cm from its long walls and 5 cm from its ends
_TIGHT_TOML = """[geometry.top]
box = [0.6, 1.0, 0.75]
[geometry.cube]
box = [0.05, 0.05, 0.05]
[geometry.narrow-bin]
open_box = { outer = [0.12, 0.2, 0.08], wall = 0.01 }
[object.table]
geometry = "top"
xyz = [0.75, 0.0, 0.375]
[object.bin]
geometry = "narrow-bin"
xyz = [0.7, -0.12, 0.79]
[object.a]
geometry = "cube"
xyz = [0.66, 0.18, 0.775]
[pose.p1]
xyz = [0.66, 0.18, 0.75]
[pose.q1]
xyz = [0.7, -0.06, 0.76]
[pose.q2]
xyz = [0.7, -0.18, 0.76]
"""


@pytest.fixture()
def tight_bin(tmp_path):
    (tmp_path / "tight-bin.pddl").write_text(_TIGHT_PDDL)
    (tmp_path / "tight-bin.scene.toml").write_text(_TIGHT_TOML)
    return tmp_path / "tight-bin.pddl"


def test_a_block_goes_into_a_bin_slot_beside_the_wall(tight_bin, tmp_path):
    """Before, every grasp was rejected: 'the open gripper collides where (put-in ...) puts it'."""
    result = run_scene(tight_bin, seed=1, estimator="ground-truth", out=tmp_path / "run")
    assert result.status is RunStatus.SUCCEEDED and result.goal_true, result.reason
    assert [s.action.split()[0] for s in result.steps] == ["(pick", "(put-in"]
    import json

    segments = {}
    for step in ("step-01", "step-02"):
        action = json.loads((tmp_path / "run" / step / "action.json").read_text())
        segments.update({s["name"]: s for s in action["segments"]})
    width = 0.05
    assert segments["pre-shape"]["opening"] == pytest.approx(width + 2 * APPROACH_CLEARANCE, abs=1e-6)
    assert segments["open"]["opening"] == pytest.approx(width + 2 * RELEASE_CLEARANCE, abs=1e-6)


def test_a_narrower_opening_moves_the_fingers_in_without_closing(tight_bin):
    from goalscene.execution.sim.fetch import SimFetch

    sim = SimFetch(load_goal_scene(tight_bin).initial, np.random.default_rng(0))
    assert sim.open_gripper(0.1) == pytest.approx(0.1)
    assert sim.open_gripper(0.07) == pytest.approx(0.07, abs=1e-3)  # nothing between the fingers: they stop at 0.07
    assert sim.held is None
    assert sim.open_gripper(0.09) == pytest.approx(0.09)
    assert not sim.close_gripper()  # closed on nothing: the pads meet
    assert sim.joint_state().gripper < 0.002
