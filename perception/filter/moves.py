"""The filter's global moves on its best scene, each kept only where the whole-scene score
improves: pair swaps of places (`swaps`), the assignment exchange (`exchange`), and the
leave-one-out / leave-two-out re-search (`replace`), and the assignment of objects to places
solved for all at once (`assignment`); `global_moves` runs the enabled kinds in turn for the
filter's joint stage, under its time budget.

The moves of a kind are searched together (each step of all of them one scoring and one ICP
call, `best_of_steps`) and tested in order (`keep_first_better`); after a kept one that shifted an
object by more than 1 cm the rest are searched again from the new scene (`try_moves`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from goalscene.perception.filter.annealing import object_rows, spans
from goalscene.perception.filter.foreground import nearest_surface, unexplained_clusters
from goalscene.perception.filter.params import PARK, Hypothesis, parked
from goalscene.perception.icp import movable_mask

if TYPE_CHECKING:
    from goalscene.perception.filter.budget import WorkMeter
    from goalscene.perception.filter.filter import Job, ParticleFilter


class MoveCut(Exception):
    """The deadline passed during a global move: raised by `ParticleFilter.score` and `icp` while
    `global_moves` runs one kind of move under a meter, caught there (that kind's work dropped)."""


class Step(NamedTuple):
    """One step of a global move: candidate scenes (M, K, 4, 4) re-placing object `k`; `fit`: ICP
    the `params.move_fits` best of them (object k only) before choosing; `unpark`: the objects to bring back from
    parking in the chosen scene."""

    candidates: np.ndarray
    k: int
    fit: bool
    unpark: Sequence[int] = ()


class Move(NamedTuple):
    """A global move: `steps`, each a function of the scene so far returning a `Step`, applied in
    turn; then ICP of `movable` (None: all). `key` names a move that is the same in any scene (a
    pair's swap), so that once tested it is not tested again after a kept move changed the scene;
    None for a move made from this scene only (a cluster it leaves unexplained)."""

    key: tuple | None
    steps: Sequence[Callable[[np.ndarray], Step]]
    movable: Sequence[int] | None = None


def try_moves(
    pf: ParticleFilter, best: Hypothesis, make_moves: Callable[[np.ndarray], list[Move]], rounds: int = 3
) -> Hypothesis:
    """Global moves on `best`, batched: `make_moves(T)` lists the `Move`s from scene T; each
    move's steps run in turn (`best_of_steps`), then each move's scene is ICP'd and kept if, with
    or without that ICP, it scores better (`keep_first_better`, in order). Once a kept one has
    shifted an object by more than 1 cm, the moves are made afresh from the new scene, less those
    already tested (by `Move.key`); at most `rounds` searches in all. Returns the new best."""
    tested: set = set()
    for _ in range(rounds):
        base = best.poses
        moves = [m for m in make_moves(base) if m.key is None or m.key not in tested]
        if not moves:
            return best
        Ts = [base.copy() for _ in moves]
        for n in range(max(len(m.steps) for m in moves)):
            live = [i for i, m in enumerate(moves) if n < len(m.steps)]
            for i, T in zip(live, best_of_steps(pf, [moves[i].steps[n](Ts[i]) for i in live])):
                Ts[i] = T
        mask = np.stack([movable_mask(len(pf.priors), m.movable) for m in moves])
        best, stop = keep_first_better(pf, best, base, np.stack(Ts), mask)
        if stop is None:
            return best
        tested.update(m.key for m in moves[: stop + 1])
    return best


def best_of_steps(pf: ParticleFilter, steps: Sequence[Step]) -> list[np.ndarray]:
    """Per `Step`: its best candidate scene, or with `fit` the best of its `params.move_fits` best
    after ICP of object k (10 iterations); its `unpark` objects brought back from parking. One
    scoring call for all candidates, one ICP call and one scoring call for all fits."""
    parts = spans([len(st.candidates) for st in steps])
    cand = np.concatenate([st.candidates for st in steps])
    sc = pf.score(cand, parts)
    n_fit = pf.params.move_fits
    picks = [
        part.start + (np.argsort(-sc[part])[:n_fit] if st.fit else np.array([np.argmax(sc[part])]))
        for part, st in zip(parts, steps)
    ]
    out = [cand[p[0]].copy() for p in picks]
    fit = [j for j, st in enumerate(steps) if st.fit]
    if fit:
        rows = np.concatenate([picks[j] for j in fit])
        sizes = [len(picks[j]) for j in fit]
        refined = pf.icp(
            cand[rows], iterations=10, movable=object_rows(len(pf.priors), [steps[j].k for j in fit], sizes)
        )
        fit_spans = spans(sizes)
        sr = pf.score(refined, fit_spans)
        for j, sl in zip(fit, fit_spans):
            out[j] = refined[sl.start + int(np.argmax(sr[sl]))].copy()
    for T, st in zip(out, steps):
        T[list(st.unpark), 0, 3] -= PARK
    return out


def keep_first_better(
    pf: ParticleFilter, best: Hypothesis, base: np.ndarray, T: np.ndarray, movable
) -> tuple[Hypothesis, int | None]:
    """Scenes T (G, K, 4, 4), searched from scene `base` (K, 4, 4), each ICP'd (`movable`:
    indices or a (G, K) mask, None: all) and scored with and without the ICP; in order, each that
    beats the best so far replaces it. Returns the new best and the index of the first kept one
    that shifted an object by more than 1 cm from `base` (the searches after it are stale; testing
    stops there), or None. A smaller change, ICP's, leaves the later searches valid."""
    G = len(T)
    T = np.concatenate([T, pf.icp(T, movable=movable)])
    sc = pf.score(T, [np.array([i, G + i]) for i in range(G)])
    for i in range(G):
        j = i if sc[i] >= sc[G + i] else G + i
        if sc[j] > best.score:
            best = Hypothesis(T[j], sc[j])
            if np.max(np.linalg.norm(T[j, :, :3, 3] - base[:, :3, 3], axis=1)) > 0.01:
                return best, i
    return best, None


def _bottom_top(pf: ParticleFilter, k: int, T: np.ndarray) -> tuple[float, float]:
    """Heights [m] of object k's lowest and highest points above the plane in scene T (K, 4, 4)."""
    h = pf.plane.height(pf.priors[k].hull @ T[k, :3, :3].T + T[k, :3, 3])
    return float(h.min()), float(h.max())


def _pair_swap(pf: ParticleFilter, T: np.ndarray, a: int, b: int, cells: dict[int, np.ndarray]) -> Move:
    """Objects a and b exchange places: the one taking the lower place first (its partner parked),
    resting on a face on the table, then the partner at the other place, on top of the first if
    that place was stacked. Beside the orientations about the other's position, each is also
    posed over the observed `cells` the other explained (`Proposals.canonical`, box faces down,
    centred behind them), where a larger or smaller object's centre lies off the other's."""
    M = pf.params.particles
    (ba, _), (bb, _) = _bottom_top(pf, a, T), _bottom_top(pf, b, T)
    # (object, its new place, that place's old bottom height, the cells there), lower place first
    moves = [(a, T[b, :3, 3].copy(), bb, cells.get(b)), (b, T[a, :3, 3].copy(), ba, cells.get(a))]
    if ba < bb:
        moves.reverse()
    (k0, at0, bottom0, cells0), (k1, at1, bottom1, cells1) = moves

    def poses(k: int, at: np.ndarray, bottom: float, there: np.ndarray | None) -> np.ndarray:
        out = pf.proposals.around(k, M, at, bottom=bottom)
        return out if there is None else np.concatenate([out, pf.proposals.canonical(k, there)])

    def first(T: np.ndarray) -> Step:  # the partner parked out of view while the first takes its place
        pose = poses(k0, at0, max(bottom0, 0.0), cells0)
        cand = np.repeat(T[None], len(pose), axis=0)
        cand[:, k1, 0, 3] += PARK
        cand[:, k0] = pose
        return Step(cand, k0, True)

    def second(T: np.ndarray) -> Step:  # the parked partner to the first's old place: on top of it if stacked
        bottom = _bottom_top(pf, k0, T)[1] if bottom1 > 0.01 else bottom1
        pose = poses(k1, at1, bottom, cells1)
        cand = np.repeat(T[None], len(pose), axis=0)
        cand[:, k1] = pose
        return Step(cand, k1, True)

    return Move(("swap", a, b), [first, second], [a, b])


def _explained_cells(pf: ParticleFilter, T: np.ndarray, least: int = 10) -> dict[int, np.ndarray]:
    """The foreground cells (n, 3) each object of scene T explains (its surface the nearest within
    1 cm), for the objects explaining `least` cells or more."""
    fg = pf.foreground
    d, own = nearest_surface(fg.cells, pf.priors, T, range(len(pf.priors)), 0.01)
    out = {}
    for k in range(len(pf.priors)):
        mine = (own == k) & (d < 0.01)
        if mine.sum() >= least:
            out[k] = fg.cells[mine]
    return out


def swaps(pf: ParticleFilter, best: Hypothesis) -> Hypothesis:
    """For each pair of objects, exchange their places, search each one's orientation there
    (resting on a face: the one taking the lower place on the table, the other on top of it if
    its place was stacked), ICP both, and keep the exchange if it scores better (`try_moves`)."""
    K = len(pf.priors)

    def moves(T: np.ndarray) -> list[Move]:
        cells = _explained_cells(pf, T)
        return [_pair_swap(pf, T, a, b, cells) for a in range(K) for b in range(a + 1, K)]

    return try_moves(pf, best, moves)


def exchange(pf: ParticleFilter, best: Hypothesis) -> Hypothesis:
    """The assignment exchange, on the observed points rather than the poses: for each pair of
    objects, re-seed each over the points the other explains (the first with its partner out of
    view, then the partner given it); and each object over each cluster of points no object
    explains. ICP, and keep a move if the whole scene scores better (`try_moves`). Undoes wrong
    object-to-region assignments of the per-object search that small diffusion cannot."""
    K, fg = len(pf.priors), pf.foreground

    def seed(k: int, cells: np.ndarray, park: Sequence[int] = ()) -> Callable[[np.ndarray], Step]:
        # no ICP while a partner is parked: its points would pull k onto them
        return lambda T: Step(pf.proposals.reseed(k, cells, T, park), k, not park, list(park))

    def moves(T: np.ndarray) -> list[Move]:
        d, own = nearest_surface(fg.cells, pf.priors, T, range(K), 0.01)
        region = {}  # per object explaining 10 points or more: the cluster holding most of them
        for k in range(K):
            mine = (own == k) & (d < 0.01)
            if mine.sum() >= 10:
                region[k] = fg.cells[fg.labels == np.bincount(fg.labels[mine]).argmax()]
        out = [
            Move(("pair", a, b), [seed(a, region[b], [b]), seed(b, region[a])])
            for a in range(K)
            for b in range(a + 1, K)
            if a in region and b in region
        ]
        # the clusters are the scene's own: those of a changed scene are new moves (key None)
        clusters = unexplained_clusters(fg, pf.priors, T, pf.params.cluster_radius)
        return out + [Move(None, [seed(k, cells)]) for k in range(K) for cells in clusters]

    return try_moves(pf, best, moves)


def _neighbour_groups(pf: ParticleFilter, best: Hypothesis, pairs: bool) -> list[list[int]]:
    """The objects largest first, one a group; with `pairs`, every pair of neighbours (bounding
    spheres overlapping) in both orders instead."""
    by_size = sorted(range(len(pf.priors)), key=lambda j: -pf.priors[j].radius)
    if not pairs:
        return [[k] for k in by_size]
    c = best.poses[:, :3, 3]
    return [
        g
        for i, a in enumerate(by_size)
        for b in by_size[i + 1 :]
        if np.linalg.norm(c[a] - c[b]) < pf.priors[a].radius + pf.priors[b].radius
        for g in ([a, b], [b, a])
    ]


def replace(pf: ParticleFilter, best: Hypothesis, pairs: bool = False) -> Hypothesis:
    """Leave-one-out (and, with `pairs`, leave-two-out): each object (each pair of neighbours)
    taken out and searched afresh by the multi-start (`ParticleFilter.multistarts`) over the points
    the others leave unexplained, the others in place (a pair in both orders); then joint ICP;
    kept where the whole scene scores better. Undoes what the greedy per-object stage explained
    away wrongly: a flat box lifted to the top of what is stacked on it cannot come down alone
    while its partner sits where it was, nor the partner move alone; and placing the upper one
    first leaves the lower one's rim to explain. All groups are searched at once from the same
    scene (batched device calls) and tested in order (`keep_first_better`); the groups after one
    that moved an object are searched again."""
    from goalscene.perception.filter.filter import Job

    K = len(pf.priors)
    groups = _neighbour_groups(pf, best, pairs)
    while groups:
        base = best.poses
        Ts = []
        for group in groups:
            T = base.copy()
            T[group, 0, 3] += PARK  # out of view while the points the others explain are found
            Ts.append(T)
        for n in range(max(len(g) for g in groups)):
            live = [i for i, g in enumerate(groups) if n < len(g)]
            jobs: list[Job] = [
                Job(groups[i][n], Ts[i], None, [j for j in range(K) if j not in groups[i][n:]]) for i in live
            ]
            for i, out in zip(live, pf.multistarts(jobs)):
                Ts[i] = out.scenes[int(np.argmax(out.scores))]
        best, stop = keep_first_better(pf, best, base, np.stack(Ts), None)
        groups = [] if stop is None else groups[stop + 1 :]
    return best


AGREE = 0.01  # [m] a pixel's reading this near its rendered depth bears the rendering out (`fit_shares`)


def fit_shares(pf: ParticleFilter, T: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Per object of scene T (K, 4, 4): how many pixels it shows on a reading (rendered, and
    nearest, at the scorer's resolution) and the share of them whose reading lies within `AGREE`
    of the rendered depth (0 where it shows none); None where the scorer is not the default
    `RenderScorer` (nothing to render with). One render call of K + 2 scenes: T, the static scene
    alone and each object alone over it."""
    from goalscene.perception.filter.scoring import RenderScorer

    scorer = pf.scorer
    if not isinstance(scorer, RenderScorer):
        return None
    K = len(T)
    scenes = np.repeat(T[None], K + 2, axis=0)
    scenes[1, :, 0, 3] += PARK
    for k in range(K):
        scenes[2 + k, np.arange(K) != k, 0, 3] += PARK
    depth = scorer.render(scenes)
    full, static, alone = depth[0], depth[1], depth[2:]
    obs = scorer.depth
    shown = (np.abs(alone - static) > 1e-4) & (np.abs(alone - full) < 1e-4) & (obs > 0)
    borne = shown & (np.abs(obs - full) < AGREE)
    n = shown.sum(axis=(1, 2))
    return n, np.where(n > 0, borne.sum(axis=(1, 2)) / np.maximum(n, 1), 0.0)


MAX_REFIT = 5  # the most misfits `refit` searches again together
REFIT_PLACES = {1: 8, 2: 6, 3: 5, 4: 4, 5: 3}  # per group size, the places searched for each (<= 1,024 combinations)


def refit(pf: ParticleFilter, best: Hypothesis, rounds: int = 2) -> Hypothesis:
    """The misfits placed again together: the objects whose shown pixels the readings bear out
    less than `params.refit_below` (`fit_shares`; one or more, at most `MAX_REFIT`, the worst)
    taken out at once, each searched by the multi-start with the others in place
    (`ParticleFilter.multistarts`) and its best distinct places kept (`_distinct_places`); then
    every combination of one place per misfit (or its present pose) scored as a whole scene, the
    best `move_fits` ICP'd and kept where the scene scores better (`keep_first_better`); then the
    misfits of the new scene (one is enough after a gain), up to `rounds` times. Objects at each
    other's places in a cycle (a box where a cylinder is, the cylinder where a brick is, the brick
    where the box is) each explain their place badly, and no move of one or two of them leads out;
    nor does placing them one by one, where the largest explains more of another's unoccluded
    place than of its own occluded one. Scoring the combinations whole weighs the occlusions they
    make of each other. Misfits that gain nothing are searched once more with their occupants
    (`_occupants`): the objects borne out where a misfit fits best, which, held in place, keep it
    out (a mug at a cylinder's place explains it well and is no misfit). The multi-starts also
    fit shifted poses (`Proposals.shifted`): a misfit is often an occluded box that shows one end.
    Where the misfits moved, the pair swaps (`swaps`) run again: the scene they leave can hold two
    other objects at each other's places that exchanging only now pays for (v2-0-006: a mug and
    the cylinder under a box)."""
    start = best.score
    best = _refit_rounds(pf, best, rounds)
    return swaps(pf, best) if pf.params.swaps and best.score > start else best


def _refit_rounds(pf: ParticleFilter, best: Hypothesis, rounds: int) -> Hypothesis:
    """`refit`'s rounds, without the swaps after them. A round whose misfits find no better scene
    is tried once more with their occupants (`_occupants`) in the group."""
    p = pf.params
    widened = False
    for _ in range(rounds):
        shares = fit_shares(pf, best.poses)
        if shares is None:
            return best
        live = ~parked(best.poses[None])[0]
        group = [int(k) for k in np.argsort(shares[1], kind="stable") if shares[1][k] < p.refit_below and live[k]]
        group = sorted(group[:MAX_REFIT])
        if not group:  # a misfit alone too: leave-one-out's search is particles, this one the multi-start's fits
            return best
        before = best.score
        best = _refit_group(pf, best, group)
        if best.score <= before and not widened:
            widened = True
            wider = sorted(set(group) | set(_occupants(pf, best, group)))
            if len(wider) > len(group) and len(wider) <= MAX_REFIT:
                best = _refit_group(pf, best, wider)
        if best.score <= before:
            return best
    return best


def _refit_group(pf: ParticleFilter, best: Hypothesis, group: list[int]) -> Hypothesis:
    """One round of `refit` on the objects `group` (1 to `MAX_REFIT`): taken out together, each
    multi-started with the others in place, every combination of their distinct places and
    present poses scored, the best kept where the scene scores better."""
    from itertools import product

    from goalscene.perception.filter.filter import Job

    K, p = len(pf.priors), pf.params
    base = best.poses.copy()
    base[group, 0, 3] += PARK
    held = [j for j in range(K) if j not in group]
    found = pf.multistarts([Job(k, base, None, held, shifted=True) for k in group])
    places = [_distinct_places(pf, k, c.scenes, c.scores, REFIT_PLACES[len(group)]) for k, c in zip(group, found)]
    if not all(places):
        return best
    places = [[best.poses[k], *ps] for k, ps in zip(group, places)]  # each may also stay where it is
    combos = list(product(*places))[1:]  # less the present scene
    scenes = np.repeat(base[None], len(combos), axis=0)
    for n, combo in enumerate(combos):
        scenes[n, group] = combo
    sc = pf.score(scenes)
    top = np.argsort(-sc)[: p.move_fits]
    top = top[np.isfinite(sc[top])]
    if len(top):
        best = keep_first_better(pf, best, best.poses, scenes[top], None)[0]
    return best


OCCUPIED = 0.5  # the share of an object's explained cells a misfit's own best place covers (`_occupants`)


def _occupants(pf: ParticleFilter, best: Hypothesis, misfits: Sequence[int]) -> list[int]:
    """The objects of `best` (not `misfits`) sitting where a misfit fits best alone: each misfit
    multi-started with every other object out of view, and an object whose explained cells
    (`_explained_cells`) lie within 1 cm of that best pose's surface for `OCCUPIED` of them or more.
    A mug at a cylinder's place explains it well (it is no misfit), and the cylinder, left
    elsewhere, cannot come back while the mug is held there: both must be placed again."""
    from goalscene.perception.filter.filter import Job

    alone = best.poses.copy()
    alone[~parked(alone[None])[0], 0, 3] += PARK
    found = pf.multistarts([Job(k, alone, None, [], shifted=True) for k in misfits])
    cells = _explained_cells(pf, best.poses)
    out: set[int] = set()
    for k, c in zip(misfits, found):
        i = int(np.argmax(c.scores))
        if not np.isfinite(c.scores[i]):
            continue
        for j, there in cells.items():
            if j in misfits or j in out:
                continue
            d, _ = nearest_surface(there, pf.priors, c.scenes[i], [k], 0.01)
            if np.mean(np.isfinite(d)) >= OCCUPIED:
                out.add(j)
    return sorted(out)


def _distinct_places(pf: ParticleFilter, k: int, scenes: np.ndarray, scores: np.ndarray, n: int) -> list[np.ndarray]:
    """Up to `n` poses (4, 4) of object k from candidate `scenes` (M, K, 4, 4), best `scores`
    first, each farther than half its radius from those kept before it; infeasible ones never."""
    out: list[np.ndarray] = []
    gap = 0.5 * pf.priors[k].radius
    for i in np.argsort(-scores):
        if len(out) >= n or not np.isfinite(scores[i]):
            break
        if all(np.linalg.norm(scenes[i, k, :3, 3] - q[:3, 3]) > gap for q in out):
            out.append(scenes[i, k])
    return out


def _regions(pf: ParticleFilter, T: np.ndarray) -> tuple[list[np.ndarray], list[int]]:
    """The places of scene T (K, 4, 4) an object could take: the foreground cells each object
    explains (within 1 cm, 10 cells or more), then each cluster of cells no object explains; and
    per place the object whose it is (-1 for a cluster)."""
    explained = _explained_cells(pf, T)
    places, owners = list(explained.values()), list(explained)
    for cells in unexplained_clusters(pf.foreground, pf.priors, T, pf.params.cluster_radius):
        places.append(cells)
        owners.append(-1)
    return places, owners


def assignment(pf: ParticleFilter, best: Hypothesis) -> Hypothesis:
    """The assignment move: which object belongs at which place, solved for all objects at once.
    A scene whose objects sit at each other's places in a cycle (a box where a brick is, the brick
    where a cylinder is, ...) is a local optimum no pair swap leaves: each single exchange scores
    worse. Each object j is fitted at each place i (`_regions`: the cells an object explains, and
    the clusters none does) with the others in place, the one whose place it is and j itself taken
    out (canonical poses over the cells, `Proposals.canonical`, ICP of j only); its gain there is
    that scene's score less the same scene without j. The gains' best one-to-one assignment
    (`scipy.optimize.linear_sum_assignment`), where it differs from the present one, moves each
    reassigned object to its fitted pose there; ICP of all, and kept if the whole scene scores
    better (`keep_first_better`). One ICP call and two scoring calls for all the fits."""
    from scipy.optimize import linear_sum_assignment

    K = len(pf.priors)
    base = best.poses
    places, owners = _regions(pf, base)
    if len(places) < 2:
        return best
    cand, rows, empties = [], [], []
    for i, (cells, owner) in enumerate(zip(places, owners)):
        for j in range(K):
            T = base.copy()
            T[sorted({j, owner} - {-1}), 0, 3] += PARK  # j and the place's owner (j itself, or none) out
            empties.append(T)
            poses = pf.proposals.canonical(j, cells)
            fit = np.repeat(T[None], len(poses), axis=0)
            fit[:, j] = poses
            cand.append(fit)
            rows.append((i, j))
    sizes = [len(c) for c in cand]
    fitted = pf.coarse_icp(
        np.concatenate(cand),
        iterations=10,
        max_distance=pf.params.icp_max_distance,
        movable=object_rows(K, [j for _, j in rows], sizes),
    )
    parts = spans(sizes)
    scores = pf.score(fitted, parts)
    without = pf.score(np.stack(empties), [np.array([n]) for n in range(len(empties))])
    gain = np.full((K, len(places)), -1e9)
    pose = np.empty((K, len(places), 4, 4))
    for n, ((i, j), part) in enumerate(zip(rows, parts)):
        m = part.start + int(np.argmax(scores[part]))
        if np.isfinite(scores[m]) and np.isfinite(without[n]):
            gain[j, i] = scores[m] - without[n]
            pose[j, i] = fitted[m, j]
    objs, assigned = linear_sum_assignment(-gain)
    T = base.copy()
    moved = False
    for j, i in zip(objs.tolist(), assigned.tolist()):
        if owners[i] != j and gain[j, i] > -1e9:
            T[j], moved = pose[j, i], True
    if not moved:
        return best
    return keep_first_better(pf, best, base, T[None], None)[0]


def global_moves(
    pf: ParticleFilter, T: np.ndarray, lw: np.ndarray, best: Hypothesis, last: bool, meter: WorkMeter | None = None
) -> Hypothesis:
    """The enabled global moves of filter `pf` on `best`, in turn: the assignment of objects to
    places (opt-in), pair swaps, the assignment exchange, leave-one-out, (`last`) leave-two-out and
    the misfits searched again together (`refit`);
    after the assignment, after the swaps and after the others, the best so far takes the place of
    the worst of particles T, scores lw (in place). Each kind of move is reported to `meter`; one
    predicted to end past its deadline is skipped (`WorkMeter.affords`), and one still running when
    it passes is stopped at its next device call, its work dropped (`MoveCut`). Returns the best."""
    p, K = pf.params, len(pf.names)
    kinds = [
        ("assign", p.assign and K > 2, lambda b: assignment(pf, b)),
        ("swaps", p.swaps and K > 1, lambda b: swaps(pf, b)),
        ("exchange", p.exchange, lambda b: exchange(pf, b)),
        ("replace", p.replace and K > 1, lambda b: replace(pf, b)),
        ("replace-pairs", last and p.replace and K > 1, lambda b: replace(pf, b, pairs=True)),
        ("refit", p.refit_below > 0 and K > 1, lambda b: refit(pf, b)),
    ]
    for kind, enabled, move in kinds:
        if not enabled or (meter is not None and not meter.affords(kind, "moves")):
            continue
        pf.moves_meter = meter
        try:
            best = move(best)
        except MoveCut:
            continue
        finally:
            pf.moves_meter = None
        if kind in ("assign", "swaps"):
            _put_best(T, lw, best)
        if meter is not None:
            meter.done(kind, best.score, "moves")
    if p.exchange or p.replace:
        _put_best(T, lw, best)
    return best


def _put_best(T: np.ndarray, lw: np.ndarray, best: Hypothesis) -> None:
    """`best` in place of the worst particle of T (P, K, 4, 4), scores lw (P,)."""
    i = int(np.argmin(lw))
    T[i], lw[i] = best.poses, best.score
