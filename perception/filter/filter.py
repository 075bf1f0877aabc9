"""The scene particle filter: each particle is a whole scene, every object's 6-DoF pose.

`ParticleFilter` holds what one frame fixes (the support plane, the shape priors, the foreground,
the scorer, the constraint kernel, the batched ICP, the proposals) and runs the stages: the
per-object beam search, the joint filter with its global moves (`perception.filter.moves`), and
the final ICP refinement with each object's turns in place (`perception.filter.turns`). See the
package's docstring for the method.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from goalscene.domain.errors import PerceptionBudgetError
from goalscene.domain.types import Scene
from goalscene.perception.filter import moves
from goalscene.perception.filter.annealing import (
    Schedule,
    anneal,
    annealed_lambda,
    beam_select,
    groups,
    joint_chunks,
    object_rows,
    spans,
)
from goalscene.perception.filter.budget import Deadline, WorkMeter, work_plan
from goalscene.perception.filter.constraints import ConstraintKernel, constrain, table_tolerance, violation_reference
from goalscene.perception.filter.foreground import explain_away, find_foreground, start_points
from goalscene.perception.filter.params import PARK, FilterParams, Hypothesis, Scorer, parked
from goalscene.perception.filter.proposals import Proposals
from goalscene.perception.filter.scoring import RenderScorer
from goalscene.perception.filter.shapes import ShapePrior, static_solids
from goalscene.perception.filter.turns import turn_polish
from goalscene.perception.frames import Frame
from goalscene.perception.plugin import Progress
from goalscene.perception.resampling import normalized_weights
from goalscene.perception.static_scene import StaticScene, make_static_scene, observed_extent
from goalscene.perception.support import SupportPlane, fit_support_plane


@dataclass(frozen=True, eq=False)
class FilterResult:
    """The best scene (K, 4, 4) T_camera_object, its log-likelihood, the particle set and trace;
    `seconds` of the run and, per stage ("setup": the filter's construction, "search": the
    per-object beam search, "joint": the joint filter's iterations, "moves": the global moves,
    "refine": the final ICP and turns), its seconds in `stages`; `cut`: the first stage the time
    budget cut short or skipped work of ("search", "joint", "moves", "refine"; "": every stage ran
    to its end)."""

    T_camera_objects: np.ndarray
    score: float
    trace: tuple[float, ...]
    particles: np.ndarray  # (P, K, 4, 4)
    weights: np.ndarray  # (P,)
    plane: SupportPlane
    seconds: float
    stages: dict = field(default_factory=dict)
    cut: str = ""


class Job(NamedTuple):
    """A multi-start search of object `k` in scene `T` (K, 4, 4): `n_draws` rough draws (None:
    oversample x particles) by the proposal weights of the `placed` objects (`explain_away`);
    `shifted`: its canonical poses also shifted (`Proposals.shifted` by `FilterParams.start_shift`)."""

    k: int
    T: np.ndarray
    n_draws: int | None
    placed: Sequence[int]
    shifted: bool = False


class Candidates(NamedTuple):
    """A multi-start's candidate `scenes` (M, K, 4, 4), their `scores` (M,) and the proposal
    `weights` its draws used (None: uniform)."""

    scenes: np.ndarray
    scores: np.ndarray
    weights: np.ndarray | None


class ParticleFilter:
    """Scene particle filter over K objects of a frame. Build once per frame, then `run`.

    meshes: name -> trimesh.Trimesh of each object (model frame [m]); scorer: maps scenes
    (P, K, 4, 4) to log-likelihoods (default: `RenderScorer`); plane: the support plane (default:
    fitted to the frame's depth with `rng`); params: default `FilterParams()`; static: the known
    static parts (table, shelf, bin) in the world frame (needs the frame's T_world_camera): drawn
    into every hypothesis's render with the support bounded by its observed extent, and their
    points taken out of the foreground (`perception.static_scene`; None: the support plane alone)."""

    def __init__(
        self,
        meshes: dict,
        names: Sequence[str],
        frame: Frame,
        rng: np.random.Generator,
        params: FilterParams | None = None,
        *,
        scorer: Scorer | None = None,
        device: str = "cpu",
        plane: SupportPlane | None = None,
        static: Scene | None = None,
    ) -> None:
        t0 = time.perf_counter()
        self.names = tuple(names)
        self.params = p = params if params is not None else FilterParams()
        self.rng = rng
        self.frame = frame
        self.plane = plane if plane is not None else fit_support_plane(frame.depth, frame.intrinsics, rng)
        self.static: StaticScene | None = None
        if static is not None:
            bound = observed_extent(frame.depth, frame.intrinsics, self.plane)
            self.static = make_static_scene(static, frame.T_world_camera, bound)
        self.priors = [ShapePrior.of(meshes[n], device) for n in self.names]
        r_max = max(q.radius for q in self.priors)
        self.foreground = find_foreground(
            frame,
            self.plane,
            r_max,
            p.foreground_height,
            p.cluster_radius,
            p.min_object_height,
            static=self.static,
            device=device,
        )
        far = float(np.quantile(frame.depth[frame.depth > 0], 0.99)) + r_max  # no proposal behind every reading
        self.proposals = Proposals(p, self.priors, self.plane, frame.intrinsics, self.foreground, rng, far)
        if scorer is None:
            from goalscene.perception.models import ModelLibrary

            models = ModelLibrary.from_trimesh({n: meshes[n] for n in self.names})
            res = p.resolution if p.resolution is not None else 1.0 / max(1, int(round(frame.intrinsics.fx / p.focal)))
            capacity = max(p.particles, p.score_batch)
            scorer = RenderScorer(
                models, self.names, frame, self.plane, capacity, res, device, static=self.static, occlusion=p.occlusion
            )
        self.scorer = scorer
        dev = str(scorer.likelihood.device.alias if isinstance(scorer, RenderScorer) else device)
        capacity = max(p.particles, p.score_batch)
        self.table_tolerance = table_tolerance(frame, self.plane, p.penetration)
        self.constraint_kernel = ConstraintKernel(
            self.priors,
            self.plane,
            frame,
            p.min_visible,
            dev,
            capacity,
            min_observed=p.min_observed,
            penetration=p.penetration,
            table=self.table_tolerance,
            static=None if static is None else static_solids(static, frame.T_world_camera),
            interior=p.interior_probes,
        )
        from goalscene.perception.icp import SceneICP

        # batched ICP: Warp kernels (one CUDA graph per batch shape) on a GPU, KD-trees on the CPU
        shapes = ([q.points for q in self.priors], [q.normals for q in self.priors], [q.radius for q in self.priors])
        self.scene_icp = SceneICP(*shapes, self.foreground.points, dev)
        # the multi-start's many short fits only have to reach the right basin: fewer points
        self.coarse_icp = SceneICP(*shapes, self.foreground.points, dev, max_points=1500)
        self.setup_seconds = time.perf_counter() - t0

    # -- scoring and refinement --

    def violation(self, T: np.ndarray) -> np.ndarray:
        """Worst penetration beyond tolerance [m] per scene (P,) of scenes T (P, K, 4, 4): into the
        table beyond `table_tolerance` or between objects beyond `params.penetration`, or 1 for an
        object out of view or hidden; objects parked out of view (`parked`) are exempt (the Warp
        kernel; `violation_reference` is its definition)."""
        T = np.asarray(T)
        return self.constraint_kernel(T, ~parked(T))

    def violation_reference(self, T: np.ndarray) -> np.ndarray:
        """`violation` in NumPy (`constraints.violation_reference`): the slow reference."""
        p, k = self.params, self.constraint_kernel
        return violation_reference(
            self.priors,
            self.plane,
            self.frame,
            T,
            p.min_visible,
            p.penetration,
            self.table_tolerance,
            k.static,
            p.interior_probes,
            p.min_observed,
        )

    def constrained(self, T: np.ndarray, lw: np.ndarray, parts: Sequence | None = None) -> np.ndarray:
        """Log-likelihoods lw (P,) of scenes T with the physical constraints applied (`constrain`;
        with `parts`, each part of the batch on its own; one kernel call for all)."""
        if not self.params.constraints:
            return lw
        return constrain(lw, self.violation(T), parts)

    moves_meter: WorkMeter | None = None  # set while a kind of global move runs under a deadline

    def check_moves_deadline(self) -> None:
        """MoveCut if a global move is running (`moves_meter` set) and its deadline has passed."""
        if self.moves_meter is not None and self.moves_meter.out_of_time("moves"):
            raise moves.MoveCut

    def score(self, T: np.ndarray, parts: Sequence | None = None) -> np.ndarray:
        """The constrained log-likelihoods (P,) of scenes T (P, K, 4, 4): one scorer call (first a
        MoveCut where a global move's deadline has passed: `check_moves_deadline`)."""
        self.check_moves_deadline()
        return self.constrained(T, self.scorer(T), parts)

    def icp(self, T: np.ndarray, iterations: int | None = None, movable=None) -> np.ndarray:
        """Multi-object point-to-plane ICP (`perception.icp.SceneICP`) of scenes T (B, K, 4, 4) or
        one scene (K, 4, 4) to the observed points above the plane: each observed point pulls on
        the nearest camera-facing model point of any object; only the `movable` objects (indices,
        default all, or per scene a (B, K) bool mask) move. Returns T's shape. (MoveCut as `score`.)"""
        self.check_moves_deadline()
        p = self.params
        n_it = p.icp_iterations if iterations is None else iterations
        return self.scene_icp(T, iterations=n_it, max_distance=p.icp_max_distance, movable=movable)

    # -- searches --

    def multistarts(self, jobs: Sequence[Job]) -> list[Candidates]:
        """The multi-start of each `Job`: its rough draws from the proposal (preferring the points
        its placed objects leave unexplained), plus canonical poses (`Proposals.canonical`) at each
        distinct place of those points (`start_points`: `start_places` of them, `start_radius`
        of the object's radius apart and wide), each ICP-fitted (object k only). Rough
        draws score alike wherever they land; only fitted poses tell a mug's place from a box's, so
        every place competes on locally fitted poses. The jobs' proposals are drawn in turn, then
        all jobs' fits are one ICP call and all candidates one scoring call (each job's draws and
        its fits constrained on their own): the jobs' results one by one, in fewer device calls."""
        p = self.params
        draws, fits, weights = [], [], []
        for job in jobs:
            w = explain_away(self.foreground, self.priors, job.T, job.placed)
            weights.append(w)
            cand = np.repeat(job.T[None], p.oversample * p.particles if job.n_draws is None else job.n_draws, axis=0)
            cand[:, job.k] = self.proposals.draw(job.k, len(cand), w)
            places = start_points(self.foreground, p.start_radius * self.priors[job.k].radius, w, p.start_places)
            shift = p.start_shift if job.shifted else 0.0
            poses = [self.proposals.canonical(job.k, cells, shift=shift) for cells in places]
            fit = np.repeat(job.T[None], sum(len(x) for x in poses), axis=0)
            if poses:
                fit[:, job.k] = np.concatenate(poses)
            draws.append(cand)
            fits.append(fit)
        sizes = [len(x) for x in fits]
        if sum(sizes):  # every job's fits in one ICP call, each moving its own object only
            done = self.coarse_icp(
                np.concatenate(fits),
                iterations=10,
                max_distance=p.icp_max_distance,
                movable=object_rows(len(self.priors), [job.k for job in jobs], sizes),
            )
            fits = [done[sl] for sl in spans(sizes)]
        # every job's draws, then its fits: scored in one batch, each part constrained on its own
        parts = [x for pair in zip(draws, fits) for x in pair]
        part_spans = spans([len(x) for x in parts])
        allc = np.concatenate(parts)
        lw = self.score(allc, part_spans)
        out = []
        for j in range(len(jobs)):
            sl = slice(part_spans[2 * j].start, part_spans[2 * j + 1].stop)
            out.append(Candidates(allc[sl], lw[sl], weights[j]))
        return out

    def inject_refined(
        self, T: np.ndarray, lw: np.ndarray, bests: Sequence[Hypothesis], movable=None
    ) -> tuple[np.ndarray, np.ndarray, list[Hypothesis]]:
        """In each of the len(bests) populations (`groups`) of particles T (P, K, 4, 4), scores lw:
        ICP the best distinct hypotheses (`distinct`; only the `movable` objects), score them, and
        put them in place of the worst particles (all populations in one ICP and one scoring
        call). Returns the particles, scores and bests, each raised where a refined one beats it."""
        pops = groups(len(T), len(bests))
        cands = [np.stack(self.distinct(T[sl], lw[sl], b.poses)) for sl, b in zip(pops, bests)]
        parts = spans([len(c) for c in cands])
        refined = self.icp(np.concatenate(cands), movable=movable)
        sc = self.score(refined, parts)
        T, lw, bests = T.copy(), lw.copy(), list(bests)
        for g, (sl, part) in enumerate(zip(pops, parts)):
            worst = sl.start + np.argsort(lw[sl])[: part.stop - part.start]
            T[worst], lw[worst] = refined[part], sc[part]
            i = part.start + int(np.argmax(sc[part]))
            bests[g] = bests[g].improved(refined[i], sc[i])
        return T, lw, bests

    def distinct(self, T: np.ndarray, lw: np.ndarray, best: np.ndarray) -> list[np.ndarray]:
        """Scene `best` (K, 4, 4) and up to refine_top - 1 others of particles T (best score
        first), each 1 cm (some object's position) from all those chosen before it."""
        cands = [best]
        for i in np.argsort(-lw):
            if len(cands) >= max(1, self.params.refine_top) or not np.isfinite(lw[i]):
                break
            d = min(np.max(np.linalg.norm(T[i, :, :3, 3] - c[:, :3, 3], axis=1)) for c in cands)
            if d > 0.01:
                cands.append(T[i])
        return cands

    def refine(self, T: np.ndarray, lw: np.ndarray, best: Hypothesis) -> Hypothesis:
        """The final ICP of `best` and the `distinct` best particles: the best scoring of them and
        their unrefined selves (a refined one wins a tie; `best` kept if none is better); then
        each object turned in place where that scores better (`turns.turn_polish`)."""
        cands = self.distinct(T, lw, best.poses)
        refined = np.concatenate([self.icp(np.stack(cands)), np.stack(cands)])
        scores = self.score(refined)
        j = int(np.argmax(scores))
        if scores[j] >= best.score or j < len(cands):
            best = Hypothesis(refined[j], scores[j])
        return turn_polish(self, best, self.params.turns, flips=self.params.flips)

    def initial_particles(self) -> np.ndarray:
        """`particles` scenes (P, K, 4, 4), every object drawn from the initial proposal; with
        constraints, the objects of infeasible scenes drawn again (up to 5 times)."""
        P, K = self.params.particles, len(self.names)
        T = np.empty((P, K, 4, 4))
        for k in range(K):
            T[:, k] = self.proposals.draw(k, P)
        if self.params.constraints:
            for _ in range(5):
                bad = self.violation(T) > 0
                if not np.any(bad):
                    break
                for k in range(K):
                    T[bad, k] = self.proposals.draw(k, int(bad.sum()))
        return T

    # -- the stages --

    def run(self, progress: Progress | None = None, *, deadline: Deadline | None = None) -> FilterResult:
        """Per-object beam search (each object in turn, the ones before it placed, the ones after
        it parked; `beam` distinct partial scenes kept, each with its own population), then the
        joint filter over all objects with the global moves, then ICP refinement and turns. The
        first `search_fraction` of the iterations go to the per-object stage. With `restarts` > 1
        the search and the joint filter run again from scratch, and the best-scoring run is
        refined.

        `progress` hears of every stage's work (`budget.WorkMeter`: iteration-equivalents; done ==
        total once, as the run returns). With a `deadline` (default: `params.budget` from now, or
        none), every stage checks it between device calls and stops once it has passed: the result
        is the best whole-scene hypothesis so far, its `cut` naming the stage stopped. A
        PerceptionBudgetError if the deadline passes before every object has been placed once."""
        t0 = time.perf_counter()
        stages = {"setup": self.setup_seconds, "search": 0.0, "joint": 0.0, "moves": 0.0, "refine": 0.0}
        p = self.params
        K, N = len(self.names), p.iterations
        n_search = int(round(N * p.search_fraction)) if K > 1 else 0
        plan, priors = work_plan(p, K, n_search)
        meter = WorkMeter(progress, plan, deadline if deadline is not None else Deadline(p.budget), priors=priors)
        trace: list[float] = []
        kept: tuple[np.ndarray, np.ndarray, Hypothesis] | None = None
        for restart in range(p.restarts):  # the best-scoring run's particles and scene go on
            if restart and meter.out_of_time("search"):
                break
            t1 = time.perf_counter()
            try:
                if n_search:
                    T, _, best = self.search(n_search, trace, meter)
                else:
                    T, best = self.initial_particles(), Hypothesis(self.parked_scene(), -np.inf)
            except PerceptionBudgetError:
                if kept is None:
                    raise
                break  # a restart cut short before it placed every object: the earlier run stands
            stages["search"] += time.perf_counter() - t1
            T, lw, best = self.joint(T, best, N - n_search, 0.3 if n_search else 0.0, trace, meter, stages)
            if kept is None or best.score > kept[2].score:
                kept = T, lw, best
        assert kept is not None
        T, lw, best = kept
        weights = normalized_weights(annealed_lambda(lw, p.ess_end) * lw)
        t1 = time.perf_counter()
        if p.refine_top > 0 and not meter.out_of_time("refine"):
            best = self.refine(T, lw, best)
            trace.append(best.score)
            meter.done("refine", best.score, "refine")
        stages["refine"] = time.perf_counter() - t1
        meter.finish(best.score, f"cut by the budget in {meter.cut}" if meter.cut else "done")
        T_best = np.array(best.poses)
        seconds = time.perf_counter() - t0
        return FilterResult(T_best, best.score, tuple(trace), T, weights, self.plane, seconds, stages, meter.cut)

    def parked_scene(self) -> np.ndarray:
        """A scene (K, 4, 4) with every object parked out of view (1 m deep, 10 m apart)."""
        K = len(self.names)
        T = np.tile(np.eye(4), (K, 1, 1))
        T[:, 0, 3] = PARK + 10.0 * np.arange(K)
        T[:, 2, 3] = 1.0
        return T

    def search(self, n_iter: int, trace: list[float], meter: WorkMeter) -> tuple[np.ndarray, np.ndarray, Hypothesis]:
        """The per-object beam search over `n_iter` iterations: objects largest first (a small
        object placed first fits inside a large one's points), each kept partial scene proposing
        the next object by the multi-start; the `beam` best distinct ones kept, each annealed with
        its own population. Once `meter`'s deadline has passed, the object's iterations stop and
        its refinement is skipped; a PerceptionBudgetError if objects are left to place (at once,
        with no multi-start, where the set-up spent the budget). Returns
        the particles, their scores and the best scene."""
        p = self.params
        P, K = p.particles, len(self.names)
        per = [n_iter // K + (1 if k < n_iter % K else 0) for k in range(K)]
        order = sorted(range(K), key=lambda j: -self.priors[j].radius)
        bests = [Hypothesis(self.parked_scene(), -np.inf)]
        beam = max(1, min(p.beam, P // 8))
        sizes = [sl.stop - sl.start for sl in groups(P, beam)]
        for step, k in enumerate(order):
            placed = order[:step]
            if meter.out_of_time("search"):  # objects are left to place (even before the first: K > 1 here)
                raise self.budget_error(meter, step)
            out = self.multistarts([Job(k, b.poses, p.oversample * P // len(bests), placed) for b in bests])
            meter.done("multistart", max(float(np.max(c.scores)) for c in out), "search", pieces=len(bests))
            parents = [np.full(len(c.scores), g) for g, c in enumerate(out)]
            bests, T, lw, src = beam_select(
                np.concatenate([c.scenes for c in out]),
                np.concatenate([c.scores for c in out]),
                np.concatenate(parents),
                placed + [k],
                sizes,
                self.rng,
                p.ess_start,
            )
            weights = [out[g].weights for g in src]
            schedule = Schedule(per[step], 0.0, 0.6)
            T, lw, bests = anneal(
                self, T, lw, [k], schedule, bests, weights=weights, trace=trace, meter=meter, stage="search"
            )
            if not meter.out_of_time("search"):
                T, lw, bests = self.inject_refined(T, lw, bests, [k])
                meter.done("inject", max(b.score for b in bests), "search")
        meter.drop("multistart")  # fewer distinct partial scenes kept than the beam's
        return T, lw, max(bests, key=lambda b: b.score)

    def budget_error(self, meter: WorkMeter, placed: int) -> PerceptionBudgetError:
        """The error of a deadline passed with only `placed` of the objects placed."""
        d = meter.deadline
        return PerceptionBudgetError(
            f"the time budget of {d.seconds:g} s ran out ({d.elapsed():.1f} s, set-up included) after placing "
            f"{placed} of {len(self.names)} objects: no whole-scene estimate yet; give a larger budget"
        )

    def joint(
        self,
        T: np.ndarray,
        best: Hypothesis,
        n_iter: int,
        a0: float,
        trace: list[float],
        meter: WorkMeter,
        stages: dict,
    ) -> tuple[np.ndarray, np.ndarray, Hypothesis]:
        """The joint filter over particles T: every object diffused in turn (with position swaps)
        over `n_iter` iterations in up to 4 chunks of the schedule from `a0` to 1, the refined
        best hypotheses injected after each; after the first and the last chunk, the global moves
        (pair swaps, the exchange, leave-one-out, and last leave-two-out), the new best put in
        place of the worst particle. Adds its seconds to `stages` ("joint", "moves"). Once `meter`'s
        deadline has passed, what is left is skipped (the best so far returned)."""
        K = len(self.names)
        lw = self.score(T)
        i = int(np.argmax(lw))
        if lw[i] > best.score or not np.isfinite(best.score):
            best = Hypothesis(T[i], lw[i])
        chunks = joint_chunks(n_iter)
        for c in range(chunks):
            if meter.out_of_time("joint"):
                break
            n_c = n_iter // chunks + (1 if c < n_iter % chunks else 0)
            ca, cb = a0 + (1 - a0) * c / chunks, a0 + (1 - a0) * (c + 1) / chunks
            t1 = time.perf_counter()
            schedule = Schedule(n_c, ca, cb)
            T, lw, (best,) = anneal(
                self, T, lw, list(range(K)), schedule, [best], swaps=True, trace=trace, meter=meter, stage="joint"
            )
            if not meter.out_of_time("joint"):
                T, lw, (best,) = self.inject_refined(T, lw, [best])
                meter.done("inject", best.score, "joint")
            t2 = time.perf_counter()
            stages["joint"] += t2 - t1
            if c in (0, chunks - 1) and not meter.out_of_time("moves"):
                best = moves.global_moves(self, T, lw, best, last=c == chunks - 1, meter=meter)
            stages["moves"] += time.perf_counter() - t2
        return T, lw, best
