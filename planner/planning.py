"""Plan for a goal scene: read and check the PDDL, solve with a named engine, raise on failure.

`plan_problem` takes a problem file, a shipped scene name, or PDDL text in memory (`PDDLSource`,
or a str holding `(define`): a caller that builds a problem, such as the grounding stage, needs no
temporary file. `timeout` bounds the whole call: reading, parsing and checking here, then
grounding, search and validation in the supervised child.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from goalscene.domain import TABLETOP_DOMAIN
from goalscene.domain.errors import (
    GoalsceneError,
    InputFileError,
    PDDLSyntaxError,
    PlanningTimeoutError,
    UnsolvableGoalError,
)
from goalscene.domain.fileio import read_text
from goalscene.domain.types import PlanResult, PlanStatus
from goalscene.planner.engines import DEFAULT_ENGINE, Task, get_engine
from goalscene.planner.supervise import Deadline, Expired, time_limit

DEFAULT_TIMEOUT = 60.0  # [s]
MAX_TIMEOUT = 86400.0  # [s] one day: the largest time limit accepted (larger is a usage error)
MAX_PDDL_BYTES = 4 * 1024 * 1024  # a domain or problem larger than 4 MiB is refused before parsing


@dataclass(frozen=True)
class PDDLSource:
    """PDDL text in memory (a domain or a problem) and the name it is reported under in errors."""

    text: str
    name: str = "<problem>"


PDDLInput = str | Path | PDDLSource


def sidecar_domain(sidecar: Path) -> str | None:
    """The sidecar's `domain` field as a path, if it reads as one and the file is there
    (load_goal_scene reports the rest, naming the field)."""
    import tomllib

    try:
        value = tomllib.loads(sidecar.read_text()).get("domain")
    except (OSError, ValueError, RecursionError):  # TOMLDecodeError is a ValueError; load_goal_scene says why
        return None
    if not isinstance(value, str) or not (sidecar.parent / value).is_file():
        return None  # load_goal_scene names the field
    return str((sidecar.parent / value).resolve())


def read_source(source: PDDLInput, what: str = "problem") -> PDDLSource:
    """`source` as text: a PDDLSource as is, a str holding `(define` as text, else a file path
    (a problem may also be a shipped scene name). InputFileError if missing, unreadable or over
    MAX_PDDL_BYTES."""
    if isinstance(source, str) and "(define" in source.lower():
        source = PDDLSource(source, f"<{what}>")
    if isinstance(source, PDDLSource):
        if len(source.text) > MAX_PDDL_BYTES:
            raise InputFileError(
                f"{source.name}: {_size(len(source.text))} of PDDL is over the {_size(MAX_PDDL_BYTES)} limit"
            )
        return source
    path = Path(source)
    if what == "problem":
        from goalscene.problems import resolve_problem

        path = resolve_problem(path)
    try:
        size = os.stat(path).st_size
    except FileNotFoundError:
        raise InputFileError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read: {exc.strerror}") from None
    if size > MAX_PDDL_BYTES:
        raise InputFileError(f"{path}: {_size(size)} is over the {_size(MAX_PDDL_BYTES)} limit for a PDDL file")
    return PDDLSource(read_text(path, MAX_PDDL_BYTES), str(path))  # a device such as /dev/zero is refused


def _size(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n / 1024:.1f} KiB"


def check_timeout(timeout: float) -> float:
    """`timeout` [s] if it is a finite number in (0, MAX_TIMEOUT]; ValueError saying why not."""
    if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and 0 < timeout <= MAX_TIMEOUT):
        raise ValueError(f"a time limit must be in (0, {MAX_TIMEOUT:g}] s, got {timeout!r}")
    return float(timeout)


def load_task(problem: PDDLInput, domain: PDDLInput | None = None) -> Task:
    """Read `domain` (default: the tabletop domain) and `problem` and check one against the other.

    Raises InputFileError, PDDLSyntaxError and UnknownObjectError (planner.frontend), each naming
    the file and line.
    """
    from goalscene.planner.frontend import read_domain, read_problem

    dom = read_source(domain if domain is not None else TABLETOP_DOMAIN, "domain")
    prob = read_source(problem, "problem")
    domain_model = read_domain(dom.text, dom.name)
    problem_model = read_problem(prob.text, prob.name, domain_model, dom.name)
    return Task(dom.text, prob.text, dom.name, prob.name, domain_model, problem_model)


def plan_problem(
    problem: PDDLInput,
    domain: PDDLInput | None = None,
    engine: str = DEFAULT_ENGINE,
    timeout: float = DEFAULT_TIMEOUT,
    meanwhile: Callable[[], None] | None = None,
) -> PlanResult:
    """Solve `problem` (a file, a shipped scene name or PDDL text) with `engine` within `timeout` [s].

    Returns the PlanResult whatever the status (`total_time` includes reading, parsing and
    validation; TIMEOUT when `timeout` passes anywhere in the call). `meanwhile()` runs while
    the engine searches (see Engine.solve). Bad input raises (InputFileError, PDDLSyntaxError,
    UnknownObjectError, UnknownChoiceError); a timeout out of range is a ValueError.
    """
    start = time.perf_counter()
    deadline = Deadline.after(check_timeout(timeout))
    planner = get_engine(engine)
    try:
        with time_limit(deadline):
            task = load_task(problem, domain)
        result = planner.solve(task, deadline, _bounded(meanwhile, deadline) if meanwhile is not None else None)
    except Expired:
        total = time.perf_counter() - start
        return PlanResult(PlanStatus.TIMEOUT, None, planner.name, 0.0, total, f"no plan within {timeout:g} s")
    message = result.message
    if result.status is PlanStatus.TIMEOUT:
        message = f"no plan within {timeout:g} s"
    total = time.perf_counter() - start
    return PlanResult(result.status, result.plan, result.engine, result.solve_time, total, message)


def _bounded(work: Callable[[], None], deadline: Deadline) -> Callable[[], None]:
    def run() -> None:
        with time_limit(deadline):
            work()

    return run


def raise_for_status(result: PlanResult) -> PlanResult:
    """`result` if it is SOLVED; otherwise the matching GoalsceneError."""
    if result.status is PlanStatus.SOLVED:
        return result
    if result.status is PlanStatus.UNSOLVABLE:
        raise UnsolvableGoalError(f"{result.engine}: the goal cannot be reached from the initial state")
    if result.status is PlanStatus.TIMEOUT:
        raise PlanningTimeoutError(f"{result.engine}: {result.message}")
    if result.status is PlanStatus.REJECTED:
        raise PDDLSyntaxError(f"{result.engine} rejected the domain or problem: {result.message}")
    raise GoalsceneError(f"{result.engine}: {result.message or 'planner failed'}")
