"""The PDDL s-expression reader of goalscene, and a goal scene's objects, :init and :goal from it.

`read_sexprs` turns PDDL text into nested lists of lower-case `Token`s, each with its line, and
checks every token is a PDDL name, keyword, variable or number; it is the one reader, used by the
goal-scene loader here and by the planner's front end (`planner.pddl`, `planner.frontend`).
`read_problem_text` takes a problem file's typed objects, initial facts and goal formula from it;
`goal_facts` reads a goal scene's goal (one atom or a conjunction of atoms) as `Fact`s. Loading a
goal scene (`domain.scenefile`) needs no more.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from goalscene.domain import fileio
from goalscene.domain.errors import PDDLSyntaxError, UnknownObjectError, choices_message

NAME_RULE = "PDDL names start with a letter and hold ASCII letters, digits, '-' and '_'"
_TOKEN = re.compile(r"\(|\)|[^\s()]+")
_NAME = re.compile(r"[a-z][a-z0-9_-]*\Z")
_NUMBER = re.compile(r"-?\d+(\.\d+)?\Z")
_OPERATORS = {"-", "=", "<", ">", "<=", ">=", "+", "*", "/"}


class Token(str):
    """A lower-case PDDL token that remembers the 1-based `line` it came from."""

    line: int

    def __new__(cls, text: str, line: int) -> Token:
        token = super().__new__(cls, text)
        token.line = line
        return token

    def __getnewargs__(self) -> tuple[str, int]:  # type: ignore[override]  # so that copy and pickle keep the line
        return str(self), self.line


class Group(list):
    """A parenthesised PDDL list that remembers the 1-based `line` its '(' opened on (so that an
    empty `()` still has a place in a message); otherwise a plain list (equal to one)."""

    line: int

    def __init__(self, items: list | tuple = (), line: int = 0) -> None:
        super().__init__(items)
        self.line = line


SExpr = Token | list  # a token, or a list of s-expressions (a `Group` when read from text)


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
    if stack[-1]:
        return ""
    if word not in _SECTIONS:  # an atom of :init or :goal holds names only: a list inside one is a slip
        if len(stack) > 4 and stack[2][:1] in ([":init"], [":goal"]) and stack[-2] and stack[-2] is not stack[2]:
            head = stack[-2][0]
            if isinstance(head, str) and head not in _NESTING and not head.startswith(":"):
                atom = "(" + " ".join(map(str, stack[-2]))
                return f"; a ')' is likely missing before line {lineno}, where ({word} opens inside {atom} of ({stack[2][0]}"
        return ""
    if len(stack) <= 3:
        return ""
    inside = next((str(s[0]) for s in stack[2:-1] if s and s[0] in _SECTIONS), "another list")
    return f"; a ')' is likely missing before line {lineno}, where ({word} opens inside ({inside}"


def _check_token(token: str, raw: str, lineno: int, source: str) -> None:
    body = token[1:] if token[:1] in (":", "?") else token
    if _NAME.match(body) or _NUMBER.match(token) or token in _OPERATORS:
        return
    raise PDDLSyntaxError(f"{source}: {NAME_RULE}: {raw!r} on line {lineno}")


def read_sexprs(text: str, source: str = "<text>") -> list:
    """The top-level s-expressions of PDDL `text` (`;` comments), tokens lower-cased.

    PDDLSyntaxError names `source` and the line of an unbalanced parenthesis (with `section_hint`'s
    guess of where a ')' is missing) or of a token that is not a PDDL name, keyword (`:name`),
    variable (`?name`) or number.
    """
    stack: list[list] = [Group()]
    opened: list[int] = []
    misplaced = ""  # where a section first opened inside another one (`section_hint`)
    for lineno, line in enumerate(text.splitlines(), start=1):
        for raw in _TOKEN.findall(line.split(";", 1)[0]):
            if raw == "(":
                stack.append(Group(line=lineno))
                opened.append(lineno)
            elif raw == ")":
                if len(stack) == 1:
                    raise PDDLSyntaxError(f"{source}: line {lineno}: unexpected ')'")
                done = stack.pop()
                opened.pop()
                stack[-1].append(done)
            else:
                token = raw.lower()
                _check_token(token, raw, lineno, source)
                misplaced = misplaced or section_hint(stack, token, lineno)
                stack[-1].append(Token(token, lineno))
    if len(stack) > 1:
        raise PDDLSyntaxError(f"{source}: line {opened[-1]}: '(' is never closed{misplaced}")
    return stack[0]


def line_of(expr: SExpr) -> int:
    """The line of the first token in `expr`, else the line its '(' opened on (0 if neither is known)."""
    if isinstance(expr, Token):
        return expr.line
    for sub in expr:
        line = line_of(sub)
        if line:
            return line
    return getattr(expr, "line", 0)


def show(expr: SExpr) -> str:
    """`expr` written back as PDDL text."""
    return str(expr) if isinstance(expr, str) else "(" + " ".join(show(e) for e in expr) + ")"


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
            out.update((str(p), str(typ)) for p in pending)
            pending = []
        else:
            pending.append(tok)
    out.update((str(p), "object") for p in pending)
    return out


def _fact(expr: SExpr, source: str) -> Fact:
    if not isinstance(expr, list) or not expr or not all(isinstance(t, str) for t in expr):
        raise PDDLSyntaxError(f"{source}: expected an atom (predicate arg ...), got {show(expr)}")
    return Fact(str(expr[0]), tuple(str(t) for t in expr[1:]))


def read_problem_text(path: Path) -> ProblemText:
    """Objects, initial facts and goal of the PDDL problem at `path` (syntax checked minimally)."""
    source = str(path)
    top = read_sexprs(read_text(path), source)
    if len(top) != 1 or not isinstance(top[0], list) or top[0][:1] != ["define"]:
        raise PDDLSyntaxError(f"{source}: expected one (define (problem ...) ...)")
    name, objects, goal = "", {}, None
    init: tuple[Fact, ...] = ()
    for part in top[0][1:]:
        if not isinstance(part, list) or not part:
            raise PDDLSyntaxError(f"{source}: unexpected {show(part)} in define")
        head = part[0]
        if head == "problem" and len(part) == 2:
            name = str(part[1])
        elif head == ":objects":
            objects = _typed_list(part[1:], source)
        elif head == ":init":
            init = tuple(_fact(e, source) for e in part[1:])
        elif head == ":goal" and len(part) == 2:
            goal = part[1]
    if goal is None:
        raise PDDLSyntaxError(f"{source}: no :goal")
    return ProblemText(name, MappingProxyType(objects), init, goal, source)


_CONNECTIVES = {"and", "or", "not", "imply"}
# the heads whose arguments are lists in :init or :goal (`section_hint`)
_NESTING = frozenset(_CONNECTIVES | {"forall", "exists", "when", "=", "preference", "increase", "decrease"})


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
            at = f"line {name.line}: " if isinstance(name, Token) else ""
            raise UnknownObjectError(f"{source}: {at}:goal: " + choices_message("object", name, list(problem.objects)))


def goal_facts(goal: SExpr, source: str) -> tuple[Fact, ...]:
    """The atoms of a goal scene: a single atom or a conjunction of atoms.

    A goal scene's goal is one desired scene, so `not`, `or`, `imply` and quantifiers (which the
    planner front end accepts in a goal without a sidecar) raise PDDLSyntaxError with the line
    and the words of the planner's "expected an atom"; so does an empty `(and)` (it always holds:
    most likely a goal left unwritten).
    """
    parts = goal[1:] if isinstance(goal, list) and goal[:1] == ["and"] else [goal]
    if not parts:
        at = f"line {line_of(goal)}: " if line_of(goal) else ""
        raise PDDLSyntaxError(
            f"{source}: {at}:goal: (and) states no fact: a goal scene's goal is the scene it wants, at least one atom"
        )
    for e in parts:
        if not isinstance(e, list) or not e or not all(isinstance(t, str) for t in e) or e[0] in _NOT_ATOMS:
            at = f"line {line_of(e)}: " if line_of(e) else ""
            raise PDDLSyntaxError(
                f"{source}: {at}:goal: expected an atom, got {show(e)} (a goal scene with a sidecar is one "
                "desired scene, a conjunction of atoms; without the sidecar the planner takes any formula)"
            )
    return tuple(_fact(e, source) for e in parts)


_NOT_ATOMS = _CONNECTIVES | {"forall", "exists", "="}
