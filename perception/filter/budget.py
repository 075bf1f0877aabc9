"""The filter's time budget (`Deadline`) and its progress over every stage (`WorkMeter`).

A budget makes the filter an anytime estimator: its stages check the deadline between device calls
and stop there, returning the best whole-scene hypothesis found so far. The progress reported to a
`plugin.Progress` counts every stage's work in iteration-equivalents, each kind of work (a filter
iteration, an object's multi-start, a refined-hypothesis injection, a round of global moves, the
final refinement) costed by its own measured seconds once one has run, so that the bar's elapsed-time
extrapolation is an honest time estimate; with a budget, the bar also runs against the clock.
"""

from __future__ import annotations

import math
import numbers
import time
from collections import Counter
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from goalscene.perception.plugin import Progress

if TYPE_CHECKING:
    from goalscene.perception.filter.params import FilterParams

Clock = Callable[[], float]
"""Seconds on a monotonic clock (default `time.monotonic`; tests pass a fake one)."""

MAX_BUDGET = 86400.0
"""The largest budget [s] (a day, as the planner's `--timeout`): beyond it (or inf) is an error."""

# The prior cost of one piece of each kind of work, in units that only compare a kind with the one
# standing in for it (`LIKE`): a multi-start job is 30 (0.5 s on this CPU; an iteration's measured
# seconds are its own, its 1 serves only before anything is measured). A plan may scale them (the
# filter's, by its numbers of objects and pairs: `work_plan`); each kind's own measured seconds
# replace its prior once a piece of it has run (`WorkMeter.rate`). The global moves' kinds:
# "assign", "swaps", "exchange", "replace" (leave-one-out), "replace-pairs" (leave-two-out) and
# "refit" (the misfits searched again together).
PRIOR_UNITS = {
    "iteration": 1.0,
    "multistart": 30.0,  # one job of a multi-start (one kept partial scene's)
    "inject": 12.0,
    "assign": 60.0,
    "swaps": 30.0,
    "exchange": 60.0,
    "replace": 60.0,
    "replace-pairs": 130.0,
    "refit": 60.0,
    "refine": 6.0,
}
# Where a kind has not run yet, the kind whose measured rate (seconds per prior unit) stands in for
# it: ICP and multi-start work is like a multi-start.
LIKE = {
    k: "multistart" for k in ("inject", "assign", "swaps", "exchange", "replace", "replace-pairs", "refit", "refine")
}


def check_budget(seconds: float | None) -> None:
    """ValueError unless `seconds` is None (no budget) or a finite number in (0, MAX_BUDGET] [s]."""
    if seconds is None:
        return
    real = isinstance(seconds, numbers.Real) and not isinstance(seconds, bool)
    if not (real and math.isfinite(seconds) and 0 < seconds <= MAX_BUDGET):
        raise ValueError(f"the budget must be a number of seconds in (0, {MAX_BUDGET:.0f}], got {seconds!r}")


def work_plan(p: FilterParams, K: int, n_search: int) -> tuple[dict[str, int], dict[str, float]]:
    """The pieces of work of each kind a filter run (`ParticleFilter.run`) with settings `p`, K
    objects and `n_search` search iterations does, and their prior costs in iterations, the global
    moves' scaled by the number of objects and pairs (`WorkMeter`'s plan and priors)."""
    from goalscene.perception.filter.annealing import joint_chunks

    chunks = joint_chunks(p.iterations - n_search)
    rounds = 2 if chunks > 1 else 1  # the global moves follow the joint stage's first and last chunks
    pairs = K * (K - 1) // 2
    beam = max(1, min(p.beam, p.particles // 8))  # as ParticleFilter.search keeps them
    plan = {  # per restart (`restarts`), the final refinement once
        "iteration": p.iterations,
        "multistart": 1 + (K - 1) * beam if n_search else 0,  # jobs: at most one per kept partial scene
        "inject": (K if n_search else 0) + chunks,
        "assign": rounds if p.assign and K > 2 else 0,
        "swaps": rounds if p.swaps and K > 1 else 0,
        "exchange": rounds if p.exchange else 0,
        "replace": rounds if p.replace and K > 1 else 0,
        "replace-pairs": 1 if p.replace and K > 1 else 0,
        "refit": rounds if p.refit_below > 0 and K > 1 else 0,
    }
    plan = {k: n * p.restarts for k, n in plan.items()}
    plan["refine"] = 1 if p.refine_top > 0 else 0
    # in a multi-start job's 30 units, as measured on YCB-Video 000001 on the CPU (bench/NOTES.md)
    priors = {
        "assign": 30.0 * K,
        "swaps": 27.0 * pairs,
        "exchange": 33.0 * (pairs + K),
        "replace": 57.0 * K,
        "replace-pairs": 129.0 * K,
        "refit": 60.0 * K,
        "refine": 6.0 + (12.0 * K * (2 if p.flips else 1) if p.turns > 1 else 0.0),  # turns: 0.6 s per 3 objects
    }
    return plan, priors


class Deadline:
    """A time budget of `seconds` [s] counted from this object's creation on `clock`; None: no
    budget (never expires)."""

    def __init__(self, seconds: float | None = None, clock: Clock = time.monotonic) -> None:
        check_budget(seconds)
        self.seconds = None if seconds is None else float(seconds)
        self.clock = clock
        self.start = clock()

    def elapsed(self) -> float:
        """Seconds since the start."""
        return self.clock() - self.start

    def expired(self) -> bool:
        """Whether the budget is spent (never without one)."""
        return self.seconds is not None and self.elapsed() >= self.seconds

    def fraction(self) -> float:
        """The spent share of the budget, in [0, 1] (0 without one)."""
        if self.seconds is None:
            return 0.0
        return min(1.0, max(0.0, self.elapsed() / self.seconds))


class WorkMeter:
    """A run's progress in iteration-equivalents over every stage, reported to `progress`.

    `plan` counts the pieces of work of each kind the run will do (`PRIOR_UNITS`' kinds; `priors`
    replaces some of their prior units). Each `done(kind)` closes a piece: its seconds are the
    clock's since the previous piece closed (so host work between device calls is counted too),
    `clock` the deadline's unless given. The remaining work is costed at each kind's
    measured seconds per piece, or, before one has run, at its prior units times the measured rate
    of a like kind (`LIKE`, then any kind measured). `total` is the whole run's predicted cost in
    iterations and `done` the spent share of it (with a budget, the spent share of the budget where
    that is larger): done never decreases, stays below total until `finish`, which reports
    done == total once."""

    def __init__(
        self,
        progress: Progress | None,
        plan: Mapping[str, int],
        deadline: Deadline | None = None,
        clock: Clock | None = None,
        priors: Mapping[str, float] | None = None,
    ) -> None:
        self.progress = progress
        self.priors = {**PRIOR_UNITS, **(priors or {})}
        self.deadline = deadline if deadline is not None else Deadline(None)
        self.clock = clock if clock is not None else self.deadline.clock
        self.remaining = Counter({k: int(n) for k, n in plan.items() if n > 0})
        self.spent: dict[str, float] = {}  # kind -> seconds of its closed pieces
        self.count: Counter = Counter()  # kind -> closed pieces
        self.last = self.clock()
        self.reported = (0, 1)
        self.finished = False
        self.cut = ""  # the stage the deadline stopped ("": none)

    def expired(self) -> bool:
        """Whether the deadline has passed (the stages stop at their next check)."""
        return self.deadline.expired()

    def out_of_time(self, stage: str) -> bool:
        """`expired()`; the first stage that finds it so is recorded as `cut`."""
        if not self.expired():
            return False
        self.cut = self.cut or stage
        return True

    def affords(self, kind: str, stage: str) -> bool:
        """Whether one piece of `kind` is predicted to end within the budget (its measured or prior
        cost, `rate`): always without a budget or before anything has been measured; never once it
        is spent. If not, `stage` is recorded as `cut` (a long piece is not started in vain)."""
        d = self.deadline
        if d.seconds is None:
            return True
        r = self.rate(kind)
        if d.elapsed() + (0.0 if r is None else r * self.priors[kind]) < d.seconds:
            return True
        self.cut = self.cut or stage
        return False

    def rate(self, kind: str) -> float | None:
        """Measured seconds per prior unit of `kind` (or of a like kind), None if nothing ran yet."""
        chain = [kind]
        while chain[-1] in LIKE:
            chain.append(LIKE[chain[-1]])
        for k in chain:
            if self.count[k]:
                return self.spent[k] / (self.count[k] * self.priors[k])
        units = sum(self.count[k] * self.priors[k] for k in self.count)
        return sum(self.spent.values()) / units if units > 0 else None

    def done(self, kind: str, score: float, stage: str, pieces: int = 1) -> None:
        """Close `pieces` pieces of `kind` (in `stage`, best score so far `score`) and report."""
        now = self.clock()
        self.spent[kind] = self.spent.get(kind, 0.0) + max(0.0, now - self.last)
        self.count[kind] += pieces
        self.last = now
        self.remaining[kind] = max(0, self.remaining[kind] - pieces)
        self._report(score, stage)

    def drop(self, kind: str) -> None:
        """Forget the planned pieces of `kind` left: they will not run (the plan counted the most)."""
        self.remaining.pop(kind, None)

    def predicted(self) -> tuple[float, float]:
        """(spent, remaining) seconds of the run as now predicted."""
        spent = sum(self.spent.values())
        left = 0.0
        for k, n in self.remaining.items():
            r = self.rate(k)
            left += n * self.priors[k] * (r if r is not None else 0.0)
        return spent, left

    def _report(self, score: float, stage: str) -> None:
        if self.progress is None or self.finished:
            return
        spent, left = self.predicted()
        it = self.rate("iteration")
        if it is None or it <= 0:  # nothing timed yet (a fake clock, or no iteration): prior units
            units = sum(self.count[k] * self.priors[k] for k in self.count)
            total_f = units + sum(n * self.priors[k] for k, n in self.remaining.items())
            share = units / total_f if total_f > 0 else 0.0
        else:
            total_f = (spent + left) / it
            share = spent / (spent + left) if spent + left > 0 else 0.0
        share = max(share, self.deadline.fraction())
        total = max(1, math.ceil(total_f))
        done = max(self.reported[0], min(math.floor(share * total), total - 1))
        total = max(total, done + 1)
        self.reported = (done, total)
        self.progress(done, total, float(score), stage=stage)

    def finish(self, score: float, stage: str) -> None:
        """The run is about to return: report done == total (once)."""
        if self.progress is not None and not self.finished:
            total = self.reported[1]
            self.progress(total, total, float(score), stage=stage)
        self.finished = True
