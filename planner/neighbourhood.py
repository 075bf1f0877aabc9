"""Shorten a plan by searching the state space around it: action elimination and plan
neighbourhood graph search (PNGS; Nakhost and Müller, "Action Elimination and Plan Neighborhood
Graph Search: Two Algorithms for Plan Improvement", ICAPS 2010).

Both work on Fast Downward's translated task (planner.sas), so they hold for any STRIPS domain
it translates, and count actions (unit costs):

* `eliminate_actions`: for each step in turn, drop it and every later step that is then no
  longer applicable; keep the shorter plan if it still reaches the goal (greedy, until no step
  can go).
* `pngs`: expand states breadth-first from every state the plan visits, up to `limit` states,
  and take the shortest path from the initial state to a goal state in that graph. The plan is
  in the graph, so the path is never longer; a detour whose short cut lies within a few actions
  of the plan's states is cut out.
* `Improver`: the anytime loop over both: eliminate, then PNGS with a growing limit (doubled
  whenever it finds nothing shorter), in slices of time, so a caller can interleave it with a
  running search and hand it better plans as they come.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Generator

from goalscene.planner.sas import SASTask, State, Successors

_CHECK_EVERY = 64  # expansions between looks at the clock
FIRST_LIMIT = 2000  # [states] the first neighbourhood of PNGS


def states_of(task: SASTask, plan: list[int]) -> list[State] | None:
    """The states `plan` (operator indices) visits, the initial one first; None if a step is not
    applicable."""
    states = [task.init]
    for i in plan:
        op = task.operators[i]
        if not all(states[-1][v] == x for v, x in op.pre):
            return None
        states.append(op.apply(states[-1]))
    return states


def solves(task: SASTask, plan: list[int]) -> bool:
    states = states_of(task, plan)
    return states is not None and task.is_goal(states[-1])


def _without(task: SASTask, plan: list[int], k: int) -> list[int] | None:
    """`plan` without step k and every later step that is then inapplicable, if it still
    reaches the goal."""
    state, kept = task.init, []
    for j, i in enumerate(plan):
        op = task.operators[i]
        if j != k and all(state[v] == x for v, x in op.pre):
            kept.append(i)
            state = op.apply(state)
    return kept if task.is_goal(state) else None


def eliminate_actions(task: SASTask, plan: list[int], end: float = float("inf")) -> list[int]:
    """Greedy action elimination: a valid plan that is `plan` less some steps (`plan` itself if
    none can go, or if it is invalid). Stops early at `end` (time.perf_counter() [s])."""
    if not solves(task, plan):
        return plan
    k = 0
    while k < len(plan) and time.perf_counter() < end:
        shorter = _without(task, plan, k)
        if shorter is not None:
            plan = shorter  # steps before k are unchanged: go on from k
        else:
            k += 1
    return plan


def pngs(task: SASTask, successors: Successors, plan: list[int], limit: int) -> list[int]:
    """The shortest plan in the graph of `plan`'s states and the states breadth-first around
    them (at least `limit` states in all, if there are as many), never longer than `plan` (a
    valid plan)."""
    rounds = pngs_steps(task, successors, plan, limit)
    while True:
        try:
            next(rounds)
        except StopIteration as stop:
            return stop.value[0]


def pngs_steps(
    task: SASTask, successors: Successors, plan: list[int], limit: int
) -> Generator[None, None, tuple[list[int], bool]]:
    """`pngs` as a generator that yields every few expansions (so a caller can stop and resume
    it) and returns the plan and whether the graph held every reachable state (then the plan
    is a shortest one)."""
    visited = states_of(task, plan)
    assert visited is not None and task.is_goal(visited[-1]), "pngs needs a valid plan"
    edges: dict[State, list[tuple[int, State]]] = {}
    seen = set(visited)
    frontier = deque(dict.fromkeys(visited))
    while frontier and len(seen) < limit:
        if len(edges) % _CHECK_EVERY == 0:
            yield
        state = frontier.popleft()
        edges[state] = out = list(successors(state))
        for _, nxt in out:
            if nxt not in seen:
                seen.add(nxt)
                frontier.append(nxt)
    for state, i, nxt in zip(visited, plan, visited[1:]):
        if state not in edges:
            edges[state] = [(i, nxt)]
    shortest = yield from _shortest(task, edges)
    return shortest or plan, not frontier


def _shortest(task: SASTask, edges: dict[State, list[tuple[int, State]]]) -> Generator[None, None, list[int] | None]:
    """Breadth-first, the shortest path from the initial state to a goal state along `edges`
    (yielding every few states)."""
    parent: dict[State, tuple[State, int] | None] = {task.init: None}
    queue = deque([task.init])
    while queue:
        if len(parent) % _CHECK_EVERY == 0:
            yield
        state = queue.popleft()
        if task.is_goal(state):
            path = []
            step = parent[state]
            while step is not None:
                path.append(step[1])
                step = parent[step[0]]
            return path[::-1]
        for i, nxt in edges.get(state, ()):
            if nxt not in parent:
                parent[nxt] = (state, i)
                queue.append(nxt)
    return None


class Improver:
    """Anytime plan improvement: `offer()` it plans, `work()` it in time slices, read `best`.

    A plan shorter than the best so far replaces it (after action elimination) and restarts
    PNGS from `FIRST_LIMIT`; a PNGS round that finds nothing shorter doubles the limit, until
    the neighbourhood holds every reachable state (then `best` is a shortest plan: `optimal`)
    or `max_states` (memory): then `done` is set. A round cut short by the end of a slice
    resumes in the next.
    """

    def __init__(self, task: SASTask, max_states: int = 200_000):
        self.task = task
        self.successors = Successors(task)
        self.best: list[int] | None = None
        self.limit = FIRST_LIMIT
        self.max_states = max_states
        self.done = self.optimal = False
        self._round: Generator[None, None, tuple[list[int], bool]] | None = None

    def offer(self, plan: list[int]) -> bool:
        """Take `plan` (operator indices) if it is valid and shorter than `best`; whether it was."""
        if not solves(self.task, plan) or (self.best is not None and len(plan) >= len(self.best)):
            return False
        self._restart(eliminate_actions(self.task, plan), FIRST_LIMIT)
        return True

    def _restart(self, plan: list[int], limit: int) -> None:
        self.best, self.limit, self.done = plan, limit, False
        self._round = pngs_steps(self.task, self.successors, plan, limit)

    def work(self, seconds: float) -> None:
        """Improve `best` for about `seconds` [s] (a few expansions' time more at most)."""
        end = time.perf_counter() + seconds
        while self._round is not None and not self.done and time.perf_counter() < end:
            try:
                next(self._round)
                continue
            except StopIteration as stop:
                shorter, complete = stop.value
            assert self.best is not None
            if complete:
                self.best, self.done, self.optimal, self._round = shorter, True, True, None
            elif len(shorter) < len(self.best):
                self._restart(eliminate_actions(self.task, shorter), self.limit)
            elif self.limit >= self.max_states:
                self.done, self._round = True, None
            else:
                self._restart(self.best, 2 * self.limit)
