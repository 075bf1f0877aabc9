"""Classical planners behind one small interface, each run in a supervised child process tree.

`Engine.solve()` runs the engine's `_search()` in a child (planner.supervise: its own process
group, killed at the deadline, on SIGTERM/SIGHUP/SIGINT and when the caller dies), validates the
plan there and returns a `PlanResult`. Fast Downward is started through its own driver (the copy
that up-fast-downward ships), on the very PDDL text the front end checked, in a scratch folder;
pyperplan runs in the child itself. Neither loads Unified Planning: plans are validated by
`planner.simulate`, or by UP's PlanValidator for domains beyond STRIPS.
"""

from __future__ import annotations

import abc
import contextlib
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from goalscene.domain.errors import UnknownChoiceError, choices_message
from goalscene.domain.types import Plan, PlanResult, PlanStatus
from goalscene.planner.pddl import DomainModel, ProblemModel
from goalscene.planner.planfile import parse_plan
from goalscene.planner.supervise import Deadline, Supervised, kill_tree

POLL = 0.1  # [s] how often an anytime search's plans are looked at
# The share of each look at the search spent on plan neighbourhood graph search, where an
# engine runs it (planner.anytime): on a loaded machine it slows the search.
IMPROVER_SHARE = 0.5
VALIDATION_MARGIN = 0.5  # [s] an anytime search stops this long before the deadline (at most 10 %): merging, validation
_FD_EXIT = {10: PlanStatus.UNSOLVABLE, 11: PlanStatus.UNSOLVABLE, 12: PlanStatus.UNSOLVABLE}
_FD_TIMEOUT = {21, 23}  # translator / search out of time (Fast Downward's exit codes)
_FD_REJECTED = {31, 33, 34, 36, 37}  # translator / search / driver input error, unsupported feature


@dataclass(frozen=True)
class Task:
    """What an engine plans: the domain and problem texts as the front end read and checked them,
    the names they are reported under, and their models (planner.frontend)."""

    domain_text: str
    problem_text: str
    domain_name: str
    problem_name: str
    domain: DomainModel
    problem: ProblemModel


@dataclass(frozen=True)
class Search:
    """An engine's answer from the child: status, the validated plan's steps, times [s], a message."""

    status: PlanStatus
    plan: Plan | None
    solve_time: float
    message: str = ""


# LAMA-first's search first (so the first plan is LAMA-first's, every later one shorter), then
# lazy weighted A* on the FF heuristic with preferred operators, w = 2, then 1 (repeated, each
# bounded by the best plan so far). LAMA-2011's own later iterations (FF and landmarks, w = 5,
# 3, 2, 1) found no plan within 10 s from 25 objects on; this sequence finds 54 actions where
# they kept 92 (bench/NOTES.md, "Planner (issue 15)").
_FIRST = (
    "let(hlm1,eval_modify_costs(landmark_sum(lm_factory=lm_reasonable_orders_hps(lm_rhw()),pref=false),cost_type=one),"
    "let(hff1,eval_modify_costs(ff(),cost_type=one),let(hff,ff(),iterated(["
    "lazy_greedy([hff1,hlm1],preferred=[hff1,hlm1],cost_type=one,reopen_closed=false),{later}],repeat_last=true))))"
)
_ANYTIME = _FIRST.format(later=",".join(f"lazy_wastar([hff],preferred=[hff],w={w})" for w in (2, 1)))


class Engine(abc.ABC):
    """A classical planner. Subclasses set `name` and implement `_search` (run in the child)."""

    name: str = ""
    optimal: bool = False  # whether its plans are proven shortest (unit costs)
    anytime: bool = False  # whether it improves its plan until the deadline
    eliminate: bool = True  # (anytime) whether plans lose the steps they can (action elimination)
    neighbourhood: bool = False  # (anytime) ... and are searched around (plan neighbourhood graph search)

    def solve(self, task: Task, deadline: Deadline, meanwhile: Callable[[], None] | None = None) -> PlanResult:
        """Plan for `task` before `deadline`; the returned plan is validated.

        `meanwhile()` runs in the caller while the child plans (the CLI cross-checks the sidecar
        there); an exception from it ends the planner tree and propagates.
        """
        start = time.perf_counter()
        with Supervised(lambda: self._in_child(task, deadline), deadline) as child:
            if meanwhile is not None:
                meanwhile()
            done, search = child.result()
        total = time.perf_counter() - start
        if not done:
            late = deadline.remaining() <= 0
            status, message = (PlanStatus.TIMEOUT, "no plan in time") if late else (PlanStatus.ERROR, "planner died")
            return PlanResult(status, None, self.name, total, total, message)
        return PlanResult(search.status, search.plan, self.name, search.solve_time, total, search.message)

    def _in_child(self, task: Task, deadline: Deadline) -> Search:
        """Search in a scratch folder (Fast Downward writes output.sas into its working
        directory), then validate; any exception becomes an ERROR answer."""
        start = time.perf_counter()
        try:
            with tempfile.TemporaryDirectory(prefix="goalscene-plan-") as tmp:
                scratch = Path(tmp)
                (scratch / "domain.pddl").write_text(task.domain_text)
                (scratch / "problem.pddl").write_text(task.problem_text)
                status, plan, message = self._search(task, scratch, deadline)
                solve_time = time.perf_counter() - start
                if plan is not None:
                    from goalscene.planner.simulate import validate_task

                    verdict = validate_task(task, plan, scratch)
                    if not verdict.valid:
                        message = f"{self.name} returned an invalid plan: {verdict.message}"
                        return Search(PlanStatus.ERROR, None, solve_time, message)
            return Search(status, plan, solve_time, message)
        except Exception as exc:
            return Search(PlanStatus.ERROR, None, time.perf_counter() - start, f"{type(exc).__name__}: {exc}")

    @abc.abstractmethod
    def _search(self, task: Task, scratch: Path, deadline: Deadline) -> tuple[PlanStatus, Plan | None, str]:
        """Plan for `task`, whose files are `scratch`/domain.pddl and problem.pddl: status, plan
        (None unless SOLVED), message."""


def fast_downward_driver() -> Path:
    """The `fast-downward.py` driver shipped in up-fast-downward (found without importing UP)."""
    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or not spec.submodule_search_locations:
        raise UnknownChoiceError("Fast Downward is not installed (package up-fast-downward)")
    return Path(next(iter(spec.submodule_search_locations))) / "downward" / "fast-downward.py"


class FastDownward(Engine):
    """Fast Downward's LAMA-first: fast, satisficing (the default of `goalscene plan`)."""

    name = "fast-downward"
    options: tuple[str, ...] = ("--alias", "lama-first")  # the driver's options before the input files
    search_options: tuple[str, ...] = ()  # ... and after them

    def _search(self, task: Task, scratch: Path, deadline: Deadline) -> tuple[PlanStatus, Plan | None, str]:
        if self.anytime:
            return self._search_anytime(task, scratch, deadline)
        code, log = _run_driver(scratch, self.options, self.search_options, deadline)
        plans = _plans(scratch)
        if plans:
            return PlanStatus.SOLVED, min(plans, key=len), ""
        return _failure(code, log)

    def _search_anytime(self, task: Task, scratch: Path, deadline: Deadline) -> tuple[PlanStatus, Plan | None, str]:
        """Search until the deadline (less a margin for validation), the search space's end, or
        a plan as short as the lower bound, improving the plans found meanwhile."""
        from goalscene.planner.anytime import AnytimePlans
        from goalscene.planner.bounds import tabletop_lower_bound

        stop = Deadline(deadline.end - min(VALIDATION_MARGIN, 0.1 * deadline.remaining()))
        found = AnytimePlans(task, scratch, self.eliminate, self.neighbourhood)
        bound = tabletop_lower_bound(task.domain, task.problem)

        def between(seconds: float) -> bool:
            found.work(seconds, IMPROVER_SHARE)
            shortest = min((len(p) for p in found.plans()), default=None)
            return shortest is not None and (found.proven_optimal or (bound is not None and shortest <= bound))

        code, log = _run_driver(scratch, self.options, self.search_options, stop, between)
        found.update()
        plans = found.plans()
        if not plans:
            return _failure(code, log)
        why = {None: " (stopped at the time limit)", -1: " (proven shortest)"}.get(code, "")
        return PlanStatus.SOLVED, min(plans, key=len), f"best of {len(found.found)} plans{why}"


def _failure(code: int | None, log: str) -> tuple[PlanStatus, Plan | None, str]:
    """The answer of a Fast Downward run that wrote no plan: its exit `code` (None: stopped)."""
    if code is None or code in _FD_TIMEOUT:
        return PlanStatus.TIMEOUT, None, "no plan in time"
    if code in _FD_EXIT:
        return _FD_EXIT[code], None, ""
    if code in _FD_REJECTED:
        return PlanStatus.REJECTED, None, f"Fast Downward cannot take the task (exit code {code}): {_why(log)}"
    return PlanStatus.ERROR, None, f"Fast Downward exit code {code}: {_last_lines(log)}"


class FastDownwardOptimal(FastDownward):
    """Fast Downward's A* with LM-cut (admissible): shortest plans (unit costs)."""

    name = "fast-downward-opt"
    optimal = True
    options = ()
    search_options = ("--search", "astar(lmcut())")


class FastDownwardAnytime(FastDownward):
    """Fast Downward's iterated search: LAMA-first's own search first (so its first plan is
    LAMA-first's), then lazy weighted A* on FF (w = 2, then 1 repeated), each bounded by the best
    plan so far. Every plan found is shortened (planner.anytime: merged moves, then action
    elimination). It stops when the search space is exhausted, at the deadline, or once its plan
    is as short as planner.bounds' lower bound, and returns the shortest plan. Plan
    neighbourhood graph search (planner.neighbourhood) is off: on the shared 2-core machine it
    shortened no final plan of bench/planning.py's and cost the search one plan
    (bench/NOTES.md, "Planner (issue 15)").
    """

    name = "fast-downward-anytime"
    anytime = True
    options = ("--keep-sas-file",)  # output.sas: the translated task that planner.neighbourhood works on
    search_options = ("--search", _ANYTIME)


class Pyperplan(Engine):
    """pyperplan (pure Python, weighted A* with h_add): slow, independent of Fast Downward."""

    name = "pyperplan"

    def _search(self, task: Task, scratch: Path, deadline: Deadline) -> tuple[PlanStatus, Plan | None, str]:
        import logging

        from pyperplan.pddl.parser import Parser
        from pyperplan.planner import HEURISTICS, SEARCHES, search_plan

        logging.disable(logging.INFO)
        domain, problem = str(scratch / "domain.pddl"), str(scratch / "problem.pddl")
        try:  # what pyperplan's parser refuses (beyond STRIPS: functions, derived predicates) is the input's
            parser = Parser(domain, problem)
            parser.parse_problem(parser.parse_domain())
        except Exception as exc:
            return PlanStatus.REJECTED, None, f"pyperplan cannot read the task: {exc}"
        steps = search_plan(domain, problem, SEARCHES["wastar"], HEURISTICS["hadd"])
        if steps is None:
            return PlanStatus.UNSOLVABLE, None, ""
        return PlanStatus.SOLVED, parse_plan("\n".join(op.name for op in steps), "pyperplan"), ""


def _run_driver(
    scratch: Path,
    options: tuple[str, ...],
    search_options: tuple[str, ...],
    stop: Deadline,
    between: Callable[[float], bool] | None = None,
) -> tuple[int | None, str]:
    """Run Fast Downward in `scratch` until it ends, `stop` comes (code None) or `between(s)`,
    called with time slices of POLL s at most while it runs, returns True (code -1): (its exit
    code, its log)."""
    cmd = [sys.executable, str(fast_downward_driver()), "--plan-file", "sas_plan", *options]
    cmd += ["domain.pddl", "problem.pddl", *search_options]
    log_path = scratch / "planner.log"
    with open(log_path, "wb") as log:
        # The driver imports its modules from beside itself, which PYTHONSAFEPATH would forbid.
        env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
        proc = subprocess.Popen(
            cmd, cwd=scratch, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT
        )
        code: int | None = None
        while code is None and stop.remaining() > 0:
            if between is None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    code = proc.wait(timeout=stop.remaining())
            elif between(min(POLL, stop.remaining())):
                code = -1
            else:
                code = proc.poll()
        if proc.poll() is None:
            kill_tree(proc.pid)
            proc.wait()
    return code, log_path.read_text(errors="replace")


def _plans(scratch: Path) -> list[Plan]:
    """Every complete plan Fast Downward wrote (sas_plan, or sas_plan.1, .2, ... when anytime)."""
    from goalscene.planner.anytime import plan_file

    plans = (plan_file(path) for path in sorted(scratch.glob("sas_plan*")))
    return [p for p in plans if p is not None]


def _why(log: str) -> str:
    """What a Fast Downward log says went wrong: its error lines (the translator names the
    construct), else its last lines."""
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line.lower() and "exit code" not in line.lower()]
    return " | ".join(errors[:2]) if errors else _last_lines(log)


def _last_lines(log: str, n: int = 3) -> str:
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    return " | ".join(lines[-n:])


ENGINES: dict[str, type[Engine]] = {
    e.name: e for e in (FastDownward, FastDownwardOptimal, FastDownwardAnytime, Pyperplan)
}
DEFAULT_ENGINE = FastDownward.name
# The engine of the plan-and-execute loop (`run`, `demo`), chosen by bench/planning.py: see
# bench/NOTES.md, "Planner (issue 15)".
RUN_ENGINE = FastDownwardAnytime.name
RUN_TIMEOUT = 10.0  # [s] the loop's planning budget: the anytime search's improvements come early


def get_engine(name: str) -> Engine:
    """The engine called `name`; UnknownChoiceError lists the valid names."""
    try:
        return ENGINES[name]()
    except KeyError:
        raise UnknownChoiceError(choices_message("engine", name, list(ENGINES))) from None
