"""The final refinement's turns: each object of the best scene turned in place about the support's
normal, and turned upside down, fitted alone, and the best turn kept where the whole scene scores
better (`turn_polish`).

What the turns mend: an object whose pose the depth pins down only weakly, a mug whose handle
shows a few pixels, a block whose sides are nearly alike, a mug or can seen mostly from the side
standing on its rim, ends where its own search happened to leave it, so that two seeds give two
answers a quarter turn apart, or the handle on the wrong side, or the object upside down. ICP from
there does not turn it far. A full circle of turns, upright and upside down, each fitted by ICP,
reaches those basins, and the scene's score picks among them.

Each round is two ICP calls and two scoring calls for all objects together. A kept turn has the
best score of all objects' best turns; its object is not turned again; the rounds end when no turn
gains or after `ROUNDS`. Nothing random is drawn, so the same best scene gives the same result."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from goalscene.domain.rotations import axis_angle_rotations
from goalscene.perception.filter.annealing import object_rows
from goalscene.perception.filter.params import Hypothesis, parked

if TYPE_CHECKING:
    from goalscene.perception.filter.filter import ParticleFilter

ROUNDS = 2  # objects turned at most (each round keeps one object's turn)
FIT_ITERATIONS = 10  # the ICP iterations of each turn's own fit, as in the multi-start's fits


def yaw_rotations(normal: np.ndarray, turns: int) -> np.ndarray:
    """(turns - 1, 3, 3): the rotations about unit vector `normal` by each of turns - 1 angles a
    full turn apart (the identity left out)."""
    return axis_angle_rotations(np.asarray(normal, dtype=np.float64), 2 * np.pi * np.arange(1, turns) / turns)


def turn_rotations(normal: np.ndarray, turns: int, flips: bool) -> np.ndarray:
    """The turns' rotations (camera frame): the `yaw_rotations` about `normal`, then with `flips`
    each of the `turns` yaws (the identity too) after a half turn about a level axis (upside
    down; with every yaw, that is every level axis's half turn): (turns - 1 [+ turns], 3, 3)."""
    R = yaw_rotations(normal, turns)
    if not flips:
        return R
    n = np.asarray(normal, dtype=np.float64)
    level = np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))])
    flip = axis_angle_rotations(level / np.linalg.norm(level), np.array(np.pi))
    return np.concatenate([R, np.concatenate([np.eye(3)[None], R]) @ flip])


def turned(pf: ParticleFilter, T: np.ndarray, objects: list[int], turns: int, *, flips: bool) -> np.ndarray:
    """(len(objects), M, K, 4, 4): scene T (K, 4, 4) with each of `objects` turned through its
    origin by each of the M `turn_rotations`, each fitted by ICP with only that object moving (the
    multi-start's coarse ICP; one call for all)."""
    R = turn_rotations(pf.plane.normal, turns, flips)
    m = len(R)
    cand = np.repeat(T[None], len(objects) * m, axis=0)
    for i, k in enumerate(objects):
        cand[i * m : (i + 1) * m, k, :3, :3] = R @ T[k, :3, :3]
    K = len(pf.priors)
    fitted = pf.coarse_icp(
        cand,
        iterations=FIT_ITERATIONS,
        max_distance=pf.params.icp_max_distance,
        movable=object_rows(K, objects, [m] * len(objects)),
    )
    return fitted.reshape(len(objects), m, K, 4, 4)


def turn_polish(pf: ParticleFilter, best: Hypothesis, turns: int, *, flips: bool, rounds: int = ROUNDS) -> Hypothesis:
    """`best` with its objects turned where that scores better: per round, every object not yet
    turned is turned by each of `turns` - 1 yaws (with `flips`, also upside down at each of the
    `turns` yaws) and fitted alone (`turned`); each object's best turn is scored as it is and after
    an ICP of the whole scene, and the best of those is kept if it beats the scene so far (its
    object then stays as it is). At most `rounds` rounds; none when `turns` < 2. Parked objects
    are not turned."""
    if turns < 2:
        return best
    live = [int(k) for k in np.flatnonzero(~parked(best.poses[None])[0])]
    for _ in range(rounds):
        if not live:
            break
        cand = turned(pf, best.poses, live, turns, flips=flips)
        scores = pf.score(cand.reshape(-1, *cand.shape[2:])).reshape(cand.shape[:2])
        picks = cand[np.arange(len(live)), np.argmax(scores, axis=1)]  # each object's best turn
        both = np.concatenate([picks, pf.icp(picks)])
        s = pf.score(both)
        j = int(np.argmax(s))
        if not s[j] > best.score:
            break
        best = Hypothesis(both[j], float(s[j]))
        live.pop(j % len(live))
    return best
