"""Fast Downward's translated task (`output.sas`, format version 3) as a small successor generator.

The anytime engine's plan post-processing (planner.neighbourhood) searches around a plan in the
state space of the very task Fast Downward searched: the translator's finite-domain variables
(a state is a tuple of their values), its grounded operators and goal. Conditional effects and
axioms are outside this reader (`read_sas` returns None for such a task); action costs are read
but the searches that use this module count actions (unit costs, as goalscene's domains have).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

State = tuple[int, ...]  # the value of every variable, in the translator's order


@dataclass(frozen=True)
class Operator:
    """A grounded operator: `name` as Fast Downward writes it in plans (`pick fetch b1 table q1`),
    the values it needs (`pre`: (variable, value) pairs, prevail conditions included) and the
    values it sets (`post`)."""

    name: str
    pre: tuple[tuple[int, int], ...]
    post: tuple[tuple[int, int], ...]

    def apply(self, state: State) -> State:
        values = list(state)
        for var, val in self.post:
            values[var] = val
        return tuple(values)


@dataclass(frozen=True)
class SASTask:
    """Variables' domain sizes, initial state, goal (variable, value) pairs and operators."""

    ranges: tuple[int, ...]
    init: State
    goal: tuple[tuple[int, int], ...]
    operators: tuple[Operator, ...]

    def is_goal(self, state: State) -> bool:
        return all(state[var] == val for var, val in self.goal)


class Successors:
    """Applicable operators of a state, found through an index: each operator is filed under one
    of its preconditions (the one shared by the fewest operators), so a state looks only at the
    operators filed under its own values."""

    def __init__(self, task: SASTask):
        self.task = task
        count: dict[tuple[int, int], int] = {}
        for op in task.operators:
            for cond in op.pre:
                count[cond] = count.get(cond, 0) + 1
        self.index: list[list[list[int]]] = [[[] for _ in range(n)] for n in task.ranges]
        self.unconditional: list[int] = []
        for i, op in enumerate(task.operators):
            if op.pre:
                var, val = min(op.pre, key=lambda c: count[c])
                self.index[var][val].append(i)
            else:
                self.unconditional.append(i)

    def __call__(self, state: State) -> Iterator[tuple[int, State]]:
        """(operator index, successor state) of every operator applicable in `state`."""
        ops = self.task.operators
        for var, val in enumerate(state):
            for i in self.index[var][val]:
                if all(state[v] == x for v, x in ops[i].pre):
                    yield i, ops[i].apply(state)
        for i in self.unconditional:
            yield i, ops[i].apply(state)


def _section(lines: Iterator[str], begin: str) -> list[str]:
    """The lines between `begin` and its `end_...` line."""
    head = next(lines)
    if head != begin:
        raise ValueError(f"output.sas: expected {begin}, found {head!r}")
    end = "end_" + begin.removeprefix("begin_")
    body: list[str] = []
    for line in lines:
        if line == end:
            return body
        body.append(line)
    raise ValueError(f"output.sas: {begin} is never closed")


def _operator(body: list[str]) -> Operator | None:
    """The operator of a begin_operator section; None if it has conditional effects."""
    name = body[0]
    n_prevail = int(body[1])
    pre = [_pair(body[2 + k]) for k in range(n_prevail)]
    n_effects = int(body[2 + n_prevail])
    post: list[tuple[int, int]] = []
    for line in body[3 + n_prevail : 3 + n_prevail + n_effects]:
        fields = list(map(int, line.split()))
        if fields[0] != 0:
            return None
        var, old, new = fields[1:4]
        if old != -1:
            pre.append((var, old))
        post.append((var, new))
    return Operator(name, tuple(sorted(set(pre))), tuple(post))


def _pair(line: str) -> tuple[int, int]:
    """`variable value` as two integers."""
    var, val = line.split()
    return int(var), int(val)


def read_sas(path: Path) -> SASTask | None:
    """The task in Fast Downward's `output.sas` at `path`; None if it has axioms or conditional
    effects (beyond this module). ValueError if the file is not in the format or cut short."""
    lines = iter(line.strip() for line in path.read_text().splitlines())
    try:
        return _parse(lines)
    except (StopIteration, IndexError) as exc:
        raise ValueError(f"{path}: cut short or not in Fast Downward's format") from exc


def _parse(lines: Iterator[str]) -> SASTask | None:
    if _section(lines, "begin_version") != ["3"]:
        raise ValueError("output.sas: only format version 3 is read")
    _section(lines, "begin_metric")
    ranges = [int(_section(lines, "begin_variable")[2]) for _ in range(int(next(lines)))]
    for _ in range(int(next(lines))):
        _section(lines, "begin_mutex_group")
    init = tuple(int(v) for v in _section(lines, "begin_state"))
    goal_lines = _section(lines, "begin_goal")
    goal = tuple(_pair(g) for g in goal_lines[1:])
    operators = []
    for _ in range(int(next(lines))):
        op = _operator(_section(lines, "begin_operator"))
        if op is None:
            return None
        operators.append(op)
    if int(next(lines)) != 0:
        return None
    return SASTask(tuple(ranges), init, goal, tuple(operators))
