"""The planner front end's PDDL models: tokens with line numbers (`domain.pddl_reader`'s one
reader, re-exported here), user-worded errors.

It reads the typed-STRIPS part of PDDL that goalscene's domains use (types, constants, predicates,
actions whose preconditions and effects are conjunctions of literals) into `DomainModel` and
`ProblemModel`, and checks a problem against its domain before any planner sees it: PDDL names,
the `:domain` name, declared types, declared objects and predicate arities, each error naming the
file and line. Formulas beyond that subset (quantifiers, disjunctions, conditional effects) are
kept as read and flagged (`DomainModel.strips`), so the planner still plans them and validates
their plans with Unified Planning instead of `planner.simulate`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from goalscene.domain.errors import PDDLSyntaxError
from goalscene.domain.pddl_reader import NAME_RULE, SExpr, Token, line_of, read_sexprs, show

__all__ = ["NAME_RULE", "SExpr", "Token", "line_of", "read_sexprs", "show"]  # the one reader, domain.pddl_reader's

_CONNECTIVES = {"and", "not", "or", "imply", "forall", "exists", "when", "="}
_LISTED = 12  # at most this many valid choices are listed in a message


def listing(kind: str, names) -> str:
    """`valid: a, b, c` of at most `_LISTED` sorted names, with a count beyond that."""
    names = sorted(names)
    shown = ", ".join(names[:_LISTED])
    more = f", ... ({len(names)} {kind}s in all)" if len(names) > _LISTED else ""
    return f"valid: {shown}{more}" if names else f"no {kind} is declared"


@dataclass(frozen=True)
class Atom:
    """A ground or lifted atom `(predicate arg ...)`; arguments are object names or `?variables`."""

    predicate: str
    args: tuple[str, ...]

    def __str__(self) -> str:
        return "(" + " ".join((self.predicate, *self.args)) + ")"


@dataclass(frozen=True)
class Literals:
    """A conjunction of literals: the atoms that must hold (or be added) and those that must not."""

    positive: tuple[Atom, ...] = ()
    negative: tuple[Atom, ...] = ()


@dataclass(frozen=True)
class Operator:
    """A STRIPS action schema: typed parameters, precondition literals, add and delete effects."""

    name: str
    parameters: tuple[tuple[str, str], ...]  # (?variable, type)
    precondition: Literals
    effect: Literals  # positive: add list; negative: delete list


@dataclass(frozen=True)
class DomainModel:
    """What the front end and the plan simulator need of a domain.

    `types` maps each type to its parent (`object` is the root); `predicates` maps each predicate
    to its parameters' types; `strips` is False when some action uses more than conjunctions of
    literals (then `operators` lacks it and plans are validated by Unified Planning).
    """

    name: str
    types: Mapping[str, str]
    constants: Mapping[str, str]
    predicates: Mapping[str, tuple[str, ...]]
    operators: Mapping[str, Operator]
    action_names: tuple[str, ...]
    strips: bool

    def is_a(self, typ: str, ancestor: str) -> bool:
        """Whether `typ` is `ancestor` or one of its subtypes."""
        seen = set()
        while typ not in seen:
            if typ == ancestor:
                return True
            seen.add(typ)
            typ = self.types.get(typ, "object")
        return ancestor == "object"


@dataclass(frozen=True)
class ProblemModel:
    """A problem checked against its domain: objects (constants included) -> type, the initial
    atoms and the goal; `goal` is None when the goal is more than a conjunction of literals."""

    name: str
    objects: Mapping[str, str]
    init: frozenset[Atom]
    goal: Literals | None


def typed_list(tokens: list, source: str, what: str) -> list[tuple[Token, Token]]:
    """`a b - t c` -> [(a, t), (b, t), (c, object)]."""
    out: list[tuple[Token, Token]] = []
    pending: list[Token] = []
    items = iter(tokens)
    for tok in items:
        if isinstance(tok, list):
            raise PDDLSyntaxError(f"{source}: line {line_of(tok)}: a list inside {what}: {show(tok)}")
        if tok == "-":
            typ = next(items, None)
            if not isinstance(typ, Token):
                raise PDDLSyntaxError(f"{source}: line {tok.line}: '-' without a type in {what}")
            out += [(p, typ) for p in pending]
            pending = []
        else:
            pending.append(tok)
    out += [(p, Token("object", p.line)) for p in pending]
    return out


def define_sections(top: list, kind: str, source: str) -> tuple[Token, list]:
    """The name and the sections of the one `(define (kind name) ...)` in a file."""
    if len(top) != 1 or not isinstance(top[0], list) or top[0][:1] != ["define"]:
        raise PDDLSyntaxError(f"{source}: expected one (define ({kind} NAME) ...)")
    body = top[0][1:]
    head = body[0] if body else None
    if not (isinstance(head, list) and len(head) == 2 and head[0] == kind and isinstance(head[1], Token)):
        raise PDDLSyntaxError(f"{source}: line {line_of(top[0])}: expected ({kind} NAME) after define")
    for part in body[1:]:
        if not isinstance(part, list) or not part or not isinstance(part[0], Token) or not part[0].startswith(":"):
            raise PDDLSyntaxError(f"{source}: line {line_of(part) or line_of(top[0])}: unexpected {show(part)}")
    return head[1], body[1:]


def without_init_atoms(text: str, atoms: frozenset[Atom], source: str) -> str:
    """Problem `text` with the ground `atoms` taken out of its :init, written back as PDDL (one
    line; comments dropped, names lower-cased); every other section as it was. PDDLSyntaxError as
    `read_sexprs` and `define_sections` raise it."""
    top = read_sexprs(text, source)
    define_sections(top, "problem", source)
    drop = {(a.predicate.lower(), *(x.lower() for x in a.args)) for a in atoms}

    def kept(fact: SExpr) -> bool:
        return not (isinstance(fact, list) and all(isinstance(x, Token) for x in fact) and tuple(fact) in drop)

    body = [[part[0], *filter(kept, part[1:])] if part[:1] == [":init"] else part for part in top[0][2:]]
    return show([*top[0][:2], *body]) + "\n"


def literals(expr: SExpr) -> Literals | None:
    """`expr` as a conjunction of literals, or None when it is more than that."""
    parts = expr[1:] if isinstance(expr, list) and expr[:1] == ["and"] else [expr]
    pos: list[Atom] = []
    neg: list[Atom] = []
    for part in parts:
        negated = isinstance(part, list) and part[:1] == ["not"] and len(part) == 2
        atom = part[1] if negated else part
        if (
            not isinstance(atom, list)
            or not atom
            or atom[0] in _CONNECTIVES
            or not all(isinstance(t, Token) for t in atom)
        ):
            return None
        (neg if negated else pos).append(Atom(atom[0], tuple(atom[1:])))
    return Literals(tuple(pos), tuple(neg))
