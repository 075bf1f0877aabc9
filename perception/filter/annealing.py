"""The filter's iterations: adaptive annealing of lambda_r, the diffuse-score-resample loop over
one or several populations side by side (a beam), the beam's choice of distinct scenes, and the
index bookkeeping of batched calls (spans, groups, per-row ICP masks)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from goalscene.domain.rotations import exp_so3
from goalscene.perception.filter.params import Hypothesis
from goalscene.perception.resampling import normalized_weights, systematic_resample

if TYPE_CHECKING:
    from goalscene.perception.filter.budget import WorkMeter
    from goalscene.perception.filter.filter import ParticleFilter


def spans(sizes: Sequence[int]) -> list[slice]:
    """The slices of consecutive parts of these sizes in their concatenation."""
    ends = np.cumsum(sizes, dtype=np.int64)
    return [slice(int(e - n), int(e)) for e, n in zip(ends, sizes)]


def groups(n: int, g: int) -> list[slice]:
    """`g` contiguous slices splitting range(n) into near-equal parts (the first ones larger)."""
    return spans([n // g + (1 if i < n % g else 0) for i in range(g)])


def object_rows(K: int, objects: Sequence[int], sizes: Sequence[int]) -> np.ndarray:
    """A (sum(sizes), K) ICP mask: sizes[j] rows moving objects[j] only."""
    mask = np.zeros((int(sum(sizes)), K), dtype=bool)
    mask[np.arange(len(mask)), np.repeat(np.asarray(objects, dtype=np.int64), sizes)] = True
    return mask


def joint_chunks(n_iter: int) -> int:
    """The joint stage's chunks for `n_iter` iterations (1 to 4; the global moves follow the first
    and the last)."""
    return max(1, min(4, n_iter // 10))


def annealed_lambda(lw: np.ndarray, target: float) -> float:
    """The annealed lambda_r of log-likelihoods lw (P,): the largest scale with ESS >= target (a
    fraction of the particles), searched in log space on three nested 17-point grids (all ESS of
    a grid in one NumPy expression; 1/256 of the log range apart in the end); 1 where fewer than
    two scores are finite or all are equal."""
    finite = np.isfinite(lw)
    if finite.sum() < 2:
        return 1.0
    x = lw[finite] - lw[finite].max()
    spread = -x.min()
    if spread <= 0:
        return 1.0
    x = x / spread
    lo, hi = -8.0, 8.0
    for _ in range(3):
        grid = np.linspace(lo, hi, 17)
        z = np.exp(np.exp(grid)[:, None] * x[None])  # (17, n) unnormalised weights
        ok = z.sum(axis=1) ** 2 / np.sum(z * z, axis=1) >= target * len(lw)
        if not ok[0]:
            break
        j = int(np.nonzero(ok)[0].max())
        if j == len(grid) - 1:
            lo = hi
            break
        lo, hi = grid[j], grid[j + 1]
    return float(np.exp(lo) / spread)


@dataclass(frozen=True)
class Schedule:
    """A run of iterations: `n_iter` of them, the annealing fraction going from `a0` to `a1` of the
    whole (0: the first diffusion and ESS, 1: the last)."""

    n_iter: int
    a0: float
    a1: float

    def at(self, it: int) -> float:
        return self.a0 + (self.a1 - self.a0) * it / max(self.n_iter - 1, 1)


def anneal(
    pf: ParticleFilter,
    T: np.ndarray,
    lw: np.ndarray,
    objects: Sequence[int],
    schedule: Schedule,
    bests: Sequence[Hypothesis],
    *,
    weights: Sequence[np.ndarray | None] | None = None,
    swaps: bool = False,
    trace: list[float],
    meter: WorkMeter | None = None,
    stage: str = "",
) -> tuple[np.ndarray, np.ndarray, list[Hypothesis]]:
    """`schedule.n_iter` filter iterations over particles T (P, K, 4, 4) with scores lw (P,), each
    diffusing one of `objects` in turn (and, with `swaps`, exchanging its position with another's
    at the reseed rate). The particles form len(bests) contiguous populations (`groups`), each
    resampled on its own, keeping its best scene (elitism), and reseeding from the proposal with
    its own `weights` (None: uniform): the hypotheses of a beam search evolve side by side in one
    batch. Appends each iteration's best score to `trace` and reports it to `meter` (as `stage`);
    stops early, before an iteration, once the meter's deadline has passed (the caller sees
    `meter.expired()`). Returns the particles, their scores and the populations' bests."""
    p, rng = pf.params, pf.rng
    P = len(T)
    parts = groups(P, len(bests))
    bests = list(bests)
    weights = [None] * len(bests) if weights is None else weights
    for it in range(schedule.n_iter):
        if meter is not None and meter.expired():
            break
        a = schedule.at(it)
        k = objects[it % len(objects)]
        Tn = _diffuse(pf, T, k, a, parts, weights)
        if swaps and len(objects) > 1:  # exchange two objects' positions
            sw = np.nonzero(rng.random(P) < p.reseed * max(0.0, 1.0 - 2 * a))[0]
            if len(sw):
                j = np.array([o for o in objects if o != k])[rng.integers(len(objects) - 1, size=len(sw))]
                tk = Tn[sw, k, :3, 3].copy()
                Tn[sw, k, :3, 3] = Tn[sw, j, :3, 3]
                Tn[sw, j, :3, 3] = tk
        for g, sl in enumerate(parts):
            Tn[sl.start] = bests[g].poses  # elitism: each population's best scene survives unchanged
        lwn = pf.score(Tn)
        target = p.ess_start * (p.ess_end / p.ess_start) ** a
        idx = np.empty(P, dtype=np.int64)
        for g, sl in enumerate(parts):
            i = sl.start + int(np.argmax(lwn[sl]))
            bests[g] = bests[g].improved(Tn[i], lwn[i])
            w = normalized_weights(annealed_lambda(lwn[sl], target) * lwn[sl])
            idx[sl] = sl.start + systematic_resample(w, rng)
        T, lw = Tn[idx], lwn[idx]
        trace.append(max(b.score for b in bests))
        if meter is not None:
            meter.done("iteration", trace[-1], stage)
    return T, lw, bests


def _diffuse(
    pf: ParticleFilter, T: np.ndarray, k: int, a: float, parts: Sequence[slice], weights: Sequence
) -> np.ndarray:
    """Particles T with object k diffused at annealing fraction a (rotation, then translation),
    and, at the reseed rate, drawn afresh from the proposal (population g by weights[g])."""
    p, rng = pf.params, pf.rng
    P = len(T)
    sig_t = p.sigma_t0 * (p.sigma_t1 / p.sigma_t0) ** a
    sig_r = p.sigma_r0 * (p.sigma_r1 / p.sigma_r0) ** a
    Tn = T.copy()
    Tn[:, k, :3, :3] = exp_so3(rng.normal(size=(P, 3)) * sig_r) @ T[:, k, :3, :3]
    Tn[:, k, :3, 3] += rng.normal(size=(P, 3)) * sig_t
    fresh = rng.random(P) < p.reseed * max(0.0, 1.0 - 2 * a)
    for g, sl in enumerate(parts):
        f = np.nonzero(fresh[sl])[0] + sl.start
        if len(f):
            Tn[f, k] = pf.proposals.draw(k, len(f), weights[g])
    return Tn


def beam_select(
    cand: np.ndarray,
    lw: np.ndarray,
    parent: np.ndarray,
    objects: Sequence[int],
    sizes: Sequence[int],
    rng: np.random.Generator,
    ess: float,
) -> tuple[list[Hypothesis], np.ndarray, np.ndarray, list[int]]:
    """The len(sizes) best distinct scenes among candidates (M, K, 4, 4) with log-likelihoods
    (M,) (distinct: some of `objects` 2 cm or more apart) and, per chosen scene, a population of
    sizes[g] candidates resampled (annealed to ESS fraction `ess`) from those within 2 cm of it
    (it first). Fewer distinct scenes than sizes: their populations split the sizes' total as
    `groups` does. Returns the chosen scenes, the populations' particles and scores stacked, and
    the chosen candidates' `parent`s."""
    pos = cand[:, list(objects)][:, :, :3, 3]  # (M, n, 3)
    chosen: list[int] = []
    for i in np.argsort(-lw):
        if not np.isfinite(lw[i]) or len(chosen) == len(sizes):
            break
        if all(np.max(np.linalg.norm(pos[i] - pos[c], axis=1)) > 0.02 for c in chosen):
            chosen.append(int(i))
    if not chosen:
        chosen = [int(np.argmax(lw))]
    sizes = list(sizes)
    if len(chosen) < len(sizes):  # fewer distinct hypotheses than populations: merge the sizes
        sizes = [sl.stop - sl.start for sl in groups(sum(sizes), len(chosen))]  # as anneal splits them
    bests, Ts, lws = [], [], []
    for c, n in zip(chosen, sizes):
        near = np.nonzero(np.max(np.linalg.norm(pos - pos[c], axis=2), axis=1) <= 0.02)[0]
        idx = near[systematic_resample(normalized_weights(annealed_lambda(lw[near], ess) * lw[near]), rng, n)]
        idx[0] = c
        bests.append(Hypothesis(cand[c], lw[c]))
        Ts.append(cand[idx])
        lws.append(lw[idx])
    return bests, np.concatenate(Ts), np.concatenate(lws), [int(parent[c]) for c in chosen]
