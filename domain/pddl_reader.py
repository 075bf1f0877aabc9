"""A minimal PDDL s-expression reader: problem files' objects, :init and :goal, no Unified Planning.

`parse_sexpr` turns PDDL text into nested lists of lower-case tokens (with the line of every list);
`read_problem_text` takes a problem file's typed objects, initial facts and goal formula from it;
`goal_facts` reads a goal scene's goal (one atom or a conjunction of atoms) as `Fact`s. Loading a
goal scene (`domain.scenefile`) needs no more; the planner parses the same files with UP.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from goalscene.domain import fileio
from goalscene.domain.errors import PDDLSyntaxError, UnknownObjectError, choices_message

SExpr = str | list  # a token, or a list of s-expressions


def read_text(path: Path) -> str:
    """The text of `path`, or InputFileError saying why it cannot be read (`fileio.read_text`)."""
    return fileio.read_text(path)


# the sections of a domain or problem, each a list directly inside (define ...)
_SECTIONS = frozenset(
    [
        ":domain",
        ":requirements",
        ":types",
        ":constants",
        ":predicates",
        ":functions",
        ":action",
        ":derived",
        ":objects",
        ":init",
        ":goal",
        ":metric",
    ]
)


def section_hint(stack: list[list], word: str, lineno: int) -> str:
    """Where a ')' is likely missing, for an unbalanced file's message: "" unless `word`, the first
    token of the list just opened on line `lineno`, is a section keyword (`:goal`) that opens deeper
    than directly inside (define ...) — the section before it was left open. `stack`: the lists
    open now, the root first."""
    if stack[-1] or word not in _SECTIONS or len(stack) <= 3:
        return ""
    inside = next((str(s[0]) for s in stack[2:-1] if s and s[0] in _SECTIONS), "another list")
    return f"; a ')' is likely missing before line {lineno}, where ({word} opens inside ({inside}"


def parse_sexpr(text: str, source: str = "<text>", lines_out: dict[int, int] | None = None) -> list:
    """Parse PDDL text (`;` comments) into nested lists of lower-case tokens.

    Returns the list of top-level expressions; unbalanced parentheses raise PDDLSyntaxError naming
    `source` and the line. `lines_out`, if given, receives id(list) -> the 1-based line of its '('
    for every list parsed (valid for as long as that list lives).
    """
    stack: list[list] = [[]]
    lines: list[int] = []
    misplaced = ""  # where a section keyword first opened inside another section: the ')' missing before it
    for lineno, line in enumerate(text.splitlines(), start=1):
        for token in re.findall(r"\(|\)|[^\s()]+", line.split(";", 1)[0]):
            if token == "(":
                stack.append([])
                lines.append(lineno)
            elif token == ")":
                if len(stack) == 1:
                    raise PDDLSyntaxError(f"{source}: line {lineno}: unexpected ')'")
                done = stack.pop()
                line_open = lines.pop()
                if lines_out is not None:
                    lines_out[id(done)] = line_open
                stack[-1].append(done)
            else:
                word = token.lower()
                misplaced = misplaced or section_hint(stack, word, lineno)
                stack[-1].append(word)
    if len(stack) > 1:
        raise PDDLSyntaxError(f"{source}: line {lines[-1]}: '(' is never closed{misplaced}")
    return stack[0]


@dataclass(frozen=True)
class Fact:
    """A ground atom `(predicate arg ...)`."""

    predicate: str
    args: tuple[str, ...]

    def __str__(self) -> str:
        return "(" + " ".join((self.predicate, *self.args)) + ")"


@dataclass(frozen=True)
class ProblemText:
    """What the s-expression reader takes from a problem file: typed objects, :init, :goal."""

    name: str
    objects: Mapping[str, str]  # object -> declared type
    init: tuple[Fact, ...]
    goal: SExpr
    goal_lines: Mapping[int, int] = field(
        default_factory=lambda: MappingProxyType({})
    )  # id(a list in `goal`) -> its line (parse_sexpr)
    source: str = ""  # the file it was read from


def _typed_list(tokens: list, source: str) -> dict[str, str]:
    out: dict[str, str] = {}
    pending: list[str] = []
    it = iter(tokens)
    for tok in it:
        if not isinstance(tok, str):
            raise PDDLSyntaxError(f"{source}: a list inside :objects")
        if tok == "-":
            typ = next(it, None)
            if not isinstance(typ, str):
                raise PDDLSyntaxError(f"{source}: '-' without a type in :objects")
            out.update((p, typ) for p in pending)
            pending = []
        else:
            pending.append(tok)
    out.update((p, "object") for p in pending)
    return out


def _fact(expr: SExpr, source: str) -> Fact:
    if not isinstance(expr, list) or not expr or not all(isinstance(t, str) for t in expr):
        raise PDDLSyntaxError(f"{source}: expected an atom (predicate arg ...), got {_show(expr)}")
    return Fact(expr[0], tuple(expr[1:]))


def _show(expr: SExpr) -> str:
    return expr if isinstance(expr, str) else "(" + " ".join(_show(e) for e in expr) + ")"


def read_problem_text(path: Path) -> ProblemText:
    """Objects, initial facts and goal of the PDDL problem at `path` (syntax checked minimally)."""
    source = str(path)
    lines: dict[int, int] = {}
    top = parse_sexpr(read_text(path), source, lines)
    if len(top) != 1 or not isinstance(top[0], list) or top[0][:1] != ["define"]:
        raise PDDLSyntaxError(f"{source}: expected one (define (problem ...) ...)")
    name, objects, goal = "", {}, None
    init: tuple[Fact, ...] = ()
    for part in top[0][1:]:
        if not isinstance(part, list) or not part:
            raise PDDLSyntaxError(f"{source}: unexpected {_show(part)} in define")
        head = part[0]
        if head == "problem" and len(part) == 2:
            name = part[1]
        elif head == ":objects":
            objects = _typed_list(part[1:], source)
        elif head == ":init":
            init = tuple(_fact(e, source) for e in part[1:])
        elif head == ":goal" and len(part) == 2:
            goal = part[1]
    if goal is None:
        raise PDDLSyntaxError(f"{source}: no :goal")
    return ProblemText(name, MappingProxyType(objects), init, goal, MappingProxyType(lines), source)


_CONNECTIVES = {"and", "or", "not", "imply"}


def goal_object_names(goal: SExpr) -> list[str]:
    """Every object name an (untyped-quantifier-free) goal formula mentions, in order."""
    if isinstance(goal, str) or not goal:
        return []
    head = goal[0]
    if head in _CONNECTIVES:
        return [n for sub in goal[1:] for n in goal_object_names(sub)]
    if head in ("forall", "exists"):
        return goal_object_names(goal[2]) if len(goal) == 3 else []
    return [t for t in goal[1:] if isinstance(t, str) and not t.startswith("?")]


def check_goal_objects(problem: ProblemText, source: str) -> None:
    """UnknownObjectError if the goal names an object the problem does not declare."""
    for name in goal_object_names(problem.goal):
        if name not in problem.objects:
            raise UnknownObjectError(f"{source}: goal: " + choices_message("object", name, list(problem.objects)))


def goal_facts(goal: SExpr, source: str, lines: Mapping[int, int] = MappingProxyType({})) -> tuple[Fact, ...]:
    """The atoms of a goal scene: a single atom or a conjunction of atoms.

    A goal scene's goal is one desired scene, so `not`, `or`, `imply` and quantifiers (which the
    planner front end accepts in a goal without a sidecar) raise PDDLSyntaxError with the line
    (from `lines`, ProblemText.goal_lines) and the words of the planner's "expected an atom".
    """
    parts = goal[1:] if isinstance(goal, list) and goal[:1] == ["and"] else [goal]
    for e in parts:
        if not isinstance(e, list) or not e or not all(isinstance(t, str) for t in e) or e[0] in _NOT_ATOMS:
            at = f"line {lines[id(e)]}: " if isinstance(e, list) and id(e) in lines else ""
            raise PDDLSyntaxError(
                f"{source}: {at}:goal: expected an atom, got {_show(e)} (a goal scene with a sidecar is one "
                "desired scene, a conjunction of atoms; without the sidecar the planner takes any formula)"
            )
    return tuple(_fact(e, source) for e in parts)


_NOT_ATOMS = _CONNECTIVES | {"forall", "exists", "="}
