"""The facts an action should leave behind, for the loop to compare with what it perceives.

The loop compares what perception grounds after an action with what the action should have done
(`expected_after`). The domain is read by the planner's own STRIPS front end
(`goalscene.planner.frontend.read_domain`, no Unified Planning), so the operators the plans come
from and the effects predicted here are one model.
"""

from __future__ import annotations

import functools
from pathlib import Path

from goalscene.domain.errors import PDDLSyntaxError, UnknownObjectError, choices_message
from goalscene.domain.scenefile import Fact, read_text
from goalscene.domain.types import Action
from goalscene.planner.frontend import read_domain
from goalscene.planner.pddl import DomainModel

STATIC_PREDICATES = frozenset({"pose-on", "pose-in", "geom", "flat-top"})


@functools.lru_cache(maxsize=8)
def _domain(domain: Path) -> DomainModel:
    return read_domain(read_text(domain), str(domain))


def expected_after(facts: frozenset[Fact], action: Action, domain: Path) -> frozenset[Fact]:
    """The facts after `action` on `facts`: its delete list removed, then its add list added."""
    ops = _domain(Path(domain)).operators
    if action.name not in ops:
        raise UnknownObjectError(choices_message("action", action.name, list(ops)))
    op = ops[action.name]
    if len(op.parameters) != len(action.args):
        raise PDDLSyntaxError(f"{action}: {action.name} takes {len(op.parameters)} arguments")
    binding = {var: arg for (var, _type), arg in zip(op.parameters, action.args)}

    def bind(atoms) -> set[Fact]:
        return {Fact(str(a.predicate), tuple(str(binding.get(x, x)) for x in a.args)) for a in atoms}

    return frozenset((facts - bind(op.effect.negative)) | bind(op.effect.positive))


def normalised(facts: frozenset[Fact], declared: frozenset[str]) -> frozenset[Fact]:
    """`facts` without the static ones, every pose symbol not in `declared` (one made for a perceived
    position) renamed to '*' and the facts that only say such a symbol is free dropped: two
    groundings of the same scene compare equal whatever names they gave the perceived positions."""
    out = set()
    for f in facts:
        if f.predicate in STATIC_PREDICATES:
            continue
        args = tuple(a if a in declared or not _is_pose_symbol(a, facts) else "*" for a in f.args)
        if f.predicate == "free" and args == ("*",):
            continue
        out.add(Fact(f.predicate, args))
    return frozenset(out)


def _is_pose_symbol(name: str, facts: frozenset[Fact]) -> bool:
    return any(f.predicate in ("pose-on", "pose-in", "free") and f.args[:1] == (name,) for f in facts) or any(
        f.predicate == "pose" and f.args[1:] == (name,) for f in facts
    )


def goal_holds(goal: tuple[Fact, ...], facts: frozenset[Fact]) -> bool:
    """Whether every goal fact is among `facts`."""
    return all(g in facts for g in goal)
