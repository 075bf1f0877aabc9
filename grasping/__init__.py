"""Grasp candidates (local graspable points) and their ranking (the seed's GPS, eqs. 7-10), and the
first feasible grasp for the Fetch.

Entry points (the plan-and-execute loop calls these)::

    from goalscene.grasping import choose_grasp, rank_grasps, first_feasible, scene_from_estimate

    ranking = rank_grasps(scene, "pot", T_world_base=T_wb, last=True, present=("pot", "spray2"))
    chosen = first_feasible(ranking, checker, rng)          # checker: the world's CollisionChecker
    chosen = choose_grasp(scene, "pot", rng, T_world_base=T_wb, last=True)   # both, own checker
    chosen.q_pregrasp, chosen.approach_path, chosen.q_grasp, chosen.opening, chosen.grasp

- `rank_grasps(scene, target, *, T_world_base=None, last=False, present=None, params=None,
  hand_picked=None, cache_dir=None) -> GraspRanking`: every candidate gripper pose of `target`,
  best first, with its GPS and three terms (`grasping.score` says how each is measured).
  `scene` is a `domain.types.Scene` in the world frame; a perception `SceneEstimate` becomes one
  with `scene_from_estimate(estimate, geometries)`.
- `first_feasible(ranking, checker, rng, *, params=None, q_seed=None, skip=(), check=None) -> FeasibleGrasp`:
  the first candidate in rank order with collision-checked IK at pre-grasp and grasp and a straight
  approach, and why each higher-ranked one failed (`grasping.feasibility`); the ranks in `skip` are
  not tried, `check(rank)` is the caller's own test (the loop's: the object can be put where it
  goes next).
- `choose_grasp(scene, target, rng, ...)`: both, with a checker of the present scene.

Errors: an unknown object -> UnknownObjectError; an object with no antipodal pair fitting the
gripper, or with no feasible candidate -> GraspError (naming the object and the most common
reason).

Modules: `lgp` (LGPs and gripper poses from a model, cached per model content), `gripper` (the
Fetch gripper's opening and boxes), `score` (eqs. 7-10 and the choices the seed leaves open),
`ranking`, `feasibility`, `world` (estimates as scenes), `figure` (the Figure-3 picture),
`commands` (`goalscene grasps`).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from pathlib import Path

import numpy as np

from goalscene.domain.types import Pose, Scene
from goalscene.grasping.feasibility import FeasibilityParams, FeasibleGrasp, Rejection, first_feasible, world_checker
from goalscene.grasping.ranking import GraspParams, GraspRanking, present_scene, rank_grasps
from goalscene.grasping.world import scene_from_estimate

__all__ = [
    "FeasibilityParams",
    "FeasibleGrasp",
    "GraspParams",
    "GraspRanking",
    "Rejection",
    "choose_grasp",
    "first_feasible",
    "rank_grasps",
    "scene_from_estimate",
    "world_checker",
]


def choose_grasp(
    scene: Scene,
    target: str,
    rng: np.random.Generator,
    *,
    T_world_base: Pose | None = None,
    last: bool = False,
    present: Collection[str] | None = None,
    params: GraspParams | None = None,
    feasibility: FeasibilityParams | None = None,
    hand_picked: Mapping[str, np.ndarray] | None = None,
    cache_dir: Path | None = None,
) -> FeasibleGrasp:
    """Rank `target`'s candidates in `scene` and return the first feasible one, checked against
    the scene at pick time (surfaces, containers and the `present` movables)."""
    params = params or GraspParams()
    ranking = rank_grasps(
        scene,
        target,
        T_world_base=T_world_base,
        last=last,
        present=present,
        params=params,
        hand_picked=hand_picked,
        cache_dir=cache_dir,
    )
    checker = world_checker(present_scene(scene, target, present), T_world_base)
    feasibility = feasibility or FeasibilityParams(standoff=params.lgp.standoff)
    return first_feasible(ranking, checker, rng, params=feasibility, gripper=params.lgp.gripper)
