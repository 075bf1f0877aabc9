"""OMPL's searches seeded from the planner's generator: the same seed, the same motion, whatever
searches ran before in the process (a run is reproducible from its seed)."""

import numpy as np
import pytest

from goalscene.domain.types import Geometry, ObjectRole, Pose, Scene, SceneObject, ShapeKind
from goalscene.execution.collision import CollisionChecker
from goalscene.execution.fetch import TUCK
from goalscene.execution.motion import MotionPlanner
from goalscene.execution.ompl_search import seed_ompl

DOWN = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # gripper x axis pointing down


def table_scene() -> Scene:
    table = SceneObject(
        "table", ObjectRole.SURFACE, Geometry(ShapeKind.BOX, (0.6, 1.0, 0.70)), Pose.from_xyz_rpy((0.95, 0.0, 0.35))
    )
    box = SceneObject(
        "box", ObjectRole.MOVABLE, Geometry(ShapeKind.BOX, (0.06, 0.06, 0.12)), Pose.from_xyz_rpy((0.8, 0.2, 0.76))
    )
    return Scene((table, box))


@pytest.fixture(scope="module")
def query():
    """A planner with neither hubs nor lifts (every blocked query goes to OMPL) and a goal above
    the table that the straight line from the tuck cannot reach."""
    checker = CollisionChecker(scene=table_scene())
    mp = MotionPlanner(checker, hubs=np.zeros((0, 8)), lifts=())
    q_goal = mp.kinematics.solve_ik(
        Pose.from_rt(DOWN, (0.75, 0.2, 1.0)), np.random.default_rng(2), accept=checker.is_valid
    )
    assert not mp.passes(np.array([TUCK, q_goal]))  # the search must run
    return checker, q_goal


def planned(checker, q_goal, rng) -> np.ndarray:
    mp = MotionPlanner(checker, hubs=np.zeros((0, 8)), lifts=(), rng=rng)
    # unshortcut: the shortcut stops at its deadline, which a loaded machine may reach
    return mp.plan(TUCK, q_goal, time_limit=10.0, simplify=False).positions


def test_the_same_seed_gives_the_same_motion_after_other_searches(query):
    checker, q_goal = query
    first = planned(checker, q_goal, np.random.default_rng(7))
    assert len(first) > 2  # searched, not a straight line
    other = planned(checker, q_goal, np.random.default_rng(8))  # another seed's search ...
    MotionPlanner(checker, hubs=np.zeros((0, 8)), lifts=()).plan(TUCK, q_goal, time_limit=10.0, simplify=False)
    again = planned(checker, q_goal, np.random.default_rng(7))  # ... and an unseeded one ran in between
    np.testing.assert_array_equal(again, first)
    assert other.shape != first.shape or not np.array_equal(other, first)  # the seed does matter


def test_seed_ompl_rejects_a_seed_ompl_cannot_take():
    for bad in (0, -1, 2**32):
        with pytest.raises(ValueError, match="OMPL seed"):
            seed_ompl(bad)
