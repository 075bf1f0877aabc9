"""The OMPL side of the motion planner: planners by name, a batched edge validator, one search.

OMPL 2.x (its nanobind bindings) plans in a `RealVectorStateSpace` over the joint limits; state
validity is the collision checker's single-state check and every edge is checked by one batched
query (`BatchMotionValidator`), against the padded scene as the planner's dense re-check will.
"""

from __future__ import annotations

import math
import time

import numpy as np

from goalscene.domain.errors import UnknownChoiceError, choices_message
from goalscene.execution.collision import CollisionChecker


def planner_names() -> tuple[str, ...]:
    """The OMPL geometric planners that can be chosen by name."""
    from ompl import base as ob
    from ompl import geometric as og

    return tuple(
        sorted(n for n in dir(og) if isinstance(getattr(og, n), type) and issubclass(getattr(og, n), ob.Planner))
    )


def planner_class(name: str):
    """The OMPL geometric planner class called `name`; UnknownChoiceError listing them otherwise."""
    from ompl import geometric as og

    names = planner_names()
    if name not in names:
        raise UnknownChoiceError(choices_message("motion planner", name, names))
    return getattr(og, name)


def seed_ompl(seed: int) -> None:
    """Reseed OMPL's generator of seeds (`ompl.util.RNG.setSeed`, 1 .. 2**32 - 1): every OMPL
    random generator made after it (each planner's and sampler's, made when a search is set up)
    draws its seed from there, so a search set up next repeats exactly for the same seed, whatever
    searches ran before. OMPL has only this one process-wide generator of seeds; it logs an error
    when reseeded after its first use (determinism across the reseed is what this wants), which is
    silenced here."""
    from ompl import util as ou

    if not 0 < seed < 2**32:
        raise ValueError(f"an OMPL seed must lie in 1 .. 2**32 - 1, got {seed}")
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed))
    finally:
        ou.setLogLevel(level)


def _motion_validator_class():
    from ompl import base as ob

    class BatchMotionValidator(ob.MotionValidator):
        """Checks a whole OMPL edge with one batched collision query (states `step` [rad] apart,
        the end included, the start assumed valid as OMPL does) against the padded scene, as the
        dense re-check will; an edge ending at `q_goal` (8,) checks that end exactly."""

        def __init__(self, si, checker: CollisionChecker, n: int, step: float, q_goal: np.ndarray) -> None:
            super().__init__(si)
            self._checker, self._n, self._step, self._goal = checker, n, step, q_goal

        def checkMotion(self, s1, s2, *_):
            n = self._n
            a = np.array([s1[i] for i in range(n)])
            b = np.array([s2[i] for i in range(n)])
            k = max(1, math.ceil(float(np.linalg.norm(b - a)) / self._step))
            states = a + (np.arange(1, k + 1)[:, None] / k) * (b - a)
            if np.array_equal(b, self._goal):
                if self._checker.first_colliding(states[-1:]) >= 0:
                    return False
                states = states[:-1]
                k -= 1
            if k > 8:  # coarse states first: most rejected edges fail there, early
                coarse = np.zeros(k, dtype=bool)
                coarse[3::4] = True
                coarse[-1] = True
                if self._checker.first_colliding(states[coarse], padded=True) >= 0:
                    return False
                states = states[~coarse]
            return len(states) == 0 or self._checker.first_colliding(states, padded=True) < 0

    return BatchMotionValidator


def _BatchMotionValidator(si, checker, n, step, q_goal):
    return _motion_validator_class()(si, checker, n, step, q_goal)


def search(
    cls,
    checker: CollisionChecker,
    q_from: np.ndarray,
    q_to: np.ndarray,
    deadline: float,
    resolution: float,
    simplify: bool,
    simplify_time: float,
    max_range: float | None,
    seed: int | None = None,
) -> np.ndarray | None:
    """One OMPL search q_from -> q_to (8,) within the joint limits by planner class `cls`, until
    `deadline` (a `time.perf_counter()` value): its path (K, 8), simplified for at most
    `simplify_time` [s] when `simplify`, ends exactly q_from and q_to; None when it finds none.
    `resolution`: the state-check spacing as a fraction of the space's extent; `max_range` [rad],
    if set, the planner's longest extension. `seed` (1 .. 2**32 - 1), if given, reseeds OMPL's
    generator first (`seed_ompl`): the same seed gives the same search. Not densely re-validated here."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    if seed is not None:
        seed_ompl(seed)
    fetch = checker.fetch
    n = len(q_from)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(fetch.lower[i]))
        bounds.setHigh(i, float(fetch.upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    # OMPL keeps its states inside the bounds (the joint limits): collisions only
    ss.setStateValidityChecker(lambda s: not checker.in_collision([s[i] for i in range(n)]))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(resolution)
    si.setMotionValidator(_BatchMotionValidator(si, checker, n, resolution * space.getMaximumExtent(), q_to))
    engine = cls(si)
    if max_range is not None and hasattr(engine, "setRange"):
        engine.setRange(max_range)
    ss.setPlanner(engine)
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], goal[i] = float(q_from[i]), float(q_to[i])
    ss.setStartAndGoalStates(start, goal)
    ss.solve(max(1e-3, deadline - time.perf_counter()))
    if not ss.haveExactSolutionPath():
        return None
    if simplify:
        ss.simplifySolution(max(1e-3, min(simplify_time, 0.5 * (deadline - time.perf_counter()))))
    p = ss.getSolutionPath()
    path = np.array([[p.getState(k)[i] for i in range(n)] for k in range(p.getStateCount())])
    path[0], path[-1] = q_from, q_to
    return path
