"""The anytime engine's plans: each plan Fast Downward writes, shortened, and (optionally) the
shortest of them improved further while the search goes on.

Every complete plan file (`sas_plan.1`, `.2`, ...) is shortened by `planner.improve.merge_moves`
(tabletop moves) and, with `eliminate`, offered to a `planner.neighbourhood.Improver` built on
Fast Downward's translated task (`output.sas`), which removes the steps it can (action
elimination). With `neighbourhood` as well, the improver runs plan neighbourhood graph search
on the best plan between looks at the search (a share of each look). Every plan it returns is
checked by `planner.simulate` before it counts. Domains beyond the simulator (`simulable`
False) or tasks beyond planner.sas (axioms, conditional effects) get the merged plans only.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from goalscene.domain.types import Action, Plan
from goalscene.planner.planfile import parse_plan
from goalscene.planner.simulate import simulable, simulate

if TYPE_CHECKING:
    from goalscene.planner.engines import Task
    from goalscene.planner.neighbourhood import Improver


def plan_file(path: Path) -> Plan | None:
    """The plan in one of Fast Downward's plan files; None while it is being written (a complete
    file ends with its `; cost = ` line)."""
    text = path.read_text(errors="replace")
    if "; cost = " not in text:
        return None
    return parse_plan(text, path.name)


class AnytimePlans:
    """The plans of one anytime search in `scratch`, shortened; `work()` between looks."""

    def __init__(self, task: Task, scratch: Path, eliminate: bool = True, neighbourhood: bool = False):
        self.task, self.scratch = task, scratch
        self.found: dict[str, Plan] = {}  # plan file name -> its plan, merged
        self.improved: Plan | None = None  # the Improver's best, validated
        self.eliminate = (eliminate or neighbourhood) and simulable(task.domain, task.problem)
        self.neighbourhood = neighbourhood and self.eliminate
        self._improver: Improver | None = None
        self._sas_read = False

    def update(self) -> None:
        """Read the plan files written since the last look; offer each to the improver."""
        from goalscene.planner.improve import merge_moves

        for path in sorted(self.scratch.glob("sas_plan*")):
            if path.name in self.found:
                continue
            plan = plan_file(path)
            if plan is None:
                continue
            self.found[path.name] = plan = merge_moves(self.task.domain, self.task.problem, plan)
            improver = self._the_improver()
            if improver is not None:
                names = {op.name: i for i, op in enumerate(improver.task.operators)}
                steps = [names.get(" ".join((a.name, *a.args))) for a in plan.actions]
                if None not in steps and improver.offer(steps):  # type: ignore[arg-type]
                    self._take(improver)

    def work(self, seconds: float, share: float = 1.0) -> None:
        """Look for new plans, then improve the best for about `share` x `seconds` and sleep the
        rest of `seconds` [s]."""
        end = time.perf_counter() + seconds
        self.update()
        improver = self._improver
        if improver is not None and self.neighbourhood and not improver.done:
            before = improver.best
            improver.work(max(0.0, share * (end - time.perf_counter())))
            if improver.best is not before:
                self._take(improver)
        time.sleep(max(0.0, end - time.perf_counter()))

    @property
    def proven_optimal(self) -> bool:
        """Whether the improver searched the whole reachable state space (the best is shortest)."""
        imp = self._improver
        return (
            imp is not None and imp.optimal and self.improved is not None and len(self.improved) == len(imp.best or ())
        )

    def plans(self) -> list[Plan]:
        """Every plan so far: the merged ones and the improved best."""
        return list(self.found.values()) + ([self.improved] if self.improved is not None else [])

    def _the_improver(self) -> Improver | None:
        """The improver on `output.sas` (written by the translator before the first plan)."""
        if self.eliminate and not self._sas_read:
            from goalscene.planner.neighbourhood import Improver
            from goalscene.planner.sas import read_sas

            self._sas_read = True
            try:
                sas = read_sas(self.scratch / "output.sas")
            except (OSError, ValueError):  # absent, or not as planner.sas reads it
                sas = None
            self._improver = Improver(sas) if sas is not None else None
        return self._improver

    def _take(self, improver: Improver) -> None:
        """Keep the improver's best if the simulator confirms it and it is the shortest yet."""
        assert improver.best is not None
        ops = improver.task.operators
        plan = Plan(tuple(Action(*_split(ops[i].name)) for i in improver.best))
        shortest = min((len(p) for p in self.plans()), default=len(plan) + 1)
        if len(plan) <= shortest and simulate(self.task.domain, self.task.problem, plan).valid:
            self.improved = plan


def _split(name: str) -> tuple[str, tuple[str, ...]]:
    head, *args = name.split()
    return head, tuple(args)
