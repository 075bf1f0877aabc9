"""Read a PDDL domain and check a problem against it, with errors in the user's words.

Every message names the file and the line. Exit codes (domain/errors.py): a malformed file, an
unknown predicate or a wrong arity is a PDDLSyntaxError (4); a name the domain or the problem does
not declare (an object in `:init` or `:goal`, a type, the problem's `:domain`) is an
UnknownObjectError (6), wherever it appears.
"""

from __future__ import annotations

from types import MappingProxyType

from goalscene.domain.errors import PDDLSyntaxError, UnknownObjectError
from goalscene.planner.pddl import (
    Atom,
    DomainModel,
    Literals,
    Operator,
    ProblemModel,
    SExpr,
    Token,
    define_sections,
    line_of,
    listing,
    literals,
    read_sexprs,
    show,
    typed_list,
)

_DOMAIN_SECTIONS = {":requirements", ":types", ":constants", ":predicates", ":functions", ":action", ":derived"}
_PROBLEM_SECTIONS = {":domain", ":requirements", ":objects", ":init", ":goal", ":metric"}
_ACTION_FIELDS = {":parameters", ":precondition", ":effect"}
_REQUIREMENTS = frozenset(
    [
        ":strips",
        ":typing",
        ":negative-preconditions",
        ":disjunctive-preconditions",
        ":equality",
        ":existential-preconditions",
        ":universal-preconditions",
        ":quantified-preconditions",
        ":conditional-effects",
        ":fluents",
        ":numeric-fluents",
        ":object-fluents",
        ":adl",
        ":durative-actions",
        ":duration-inequalities",
        ":continuous-effects",
        ":derived-predicates",
        ":timed-initial-literals",
        ":preferences",
        ":constraints",
        ":action-costs",
    ]
)  # PDDL 1.2-3.1's requirement flags
_QUANTIFIERS = {"forall", "exists"}
_CONNECTIVES = {"and", "or", "not", "imply"}


def _section_error(source: str, part: list, valid: set[str]) -> PDDLSyntaxError:
    return PDDLSyntaxError(f"{source}: line {part[0].line}: unknown section {part[0]}; {listing('section', valid)}")


def read_domain(text: str, source: str) -> DomainModel:
    """The `DomainModel` of the PDDL domain `text` (read from `source`, named in errors)."""
    name, sections = define_sections(read_sexprs(text, source), "domain", source)
    types: dict[str, str] = {"object": "object"}
    constants: dict[str, str] = {}
    predicates: dict[str, tuple[str, ...]] = {}
    actions: list[list] = []
    strips = True
    for part in sections:
        head = part[0]
        if head == ":requirements":
            _check_requirements(part, source)
        elif head == ":types":
            types.update((t, parent) for t, parent in typed_list(part[1:], source, ":types"))
        elif head == ":constants":
            constants.update(typed_list(part[1:], source, ":constants"))
        elif head == ":predicates":
            for pred in part[1:]:
                if not isinstance(pred, list) or not pred or not isinstance(pred[0], Token):
                    raise PDDLSyntaxError(f"{source}: line {line_of(pred)}: expected (predicate ?arg - type ...)")
                params = typed_list(pred[1:], source, f"predicate {pred[0]}")
                if pred[0] in predicates:
                    raise PDDLSyntaxError(f"{source}: line {line_of(pred)}: predicate {pred[0]} is declared twice")
                predicates[pred[0]] = tuple(t for _, t in params)
        elif head == ":action":
            actions.append(part)
        elif head == ":derived":
            strips = False
        elif head not in _DOMAIN_SECTIONS:
            raise _section_error(source, part, _DOMAIN_SECTIONS)
    _check_type_tree(types, source)
    model = DomainModel(
        name, MappingProxyType(types), MappingProxyType(constants), MappingProxyType(predicates), {}, (), strips
    )
    operators = {}
    seen: set[str] = set()
    for part in actions:
        if len(part) >= 2 and isinstance(part[1], Token):
            if part[1] in seen:
                raise PDDLSyntaxError(f"{source}: line {part[1].line}: action {part[1]} is defined twice")
            seen.add(part[1])
        op = _operator(part, model, source)
        if op is None:
            strips = False
        else:
            operators[op.name] = op
    names = tuple(str(a[1]) for a in actions)
    return DomainModel(name, model.types, model.constants, model.predicates, MappingProxyType(operators), names, strips)


def _check_requirements(part: list, source: str) -> None:
    """Every flag of `(:requirements ...)` is one PDDL defines (PDDLSyntaxError naming the first that is not)."""
    for flag in part[1:]:
        if not isinstance(flag, Token) or flag not in _REQUIREMENTS:
            raise PDDLSyntaxError(
                f"{source}: line {line_of(flag) or part[0].line}: unknown requirement {show(flag)}; "
                f"{listing('requirement', _REQUIREMENTS)}"
            )


def _check_type_tree(types: dict[str, str], source: str) -> None:
    """The types form a tree under `object`: a type that is its own ancestor is a PDDLSyntaxError."""
    if types.get("object", "object") != "object":
        raise PDDLSyntaxError(f"{source}: :types: object is the root type and has no parent, got {types['object']}")
    for start in types:
        seen, t = {start}, start
        while t != "object":
            t = types.get(t, "object")
            if t in seen:
                raise PDDLSyntaxError(f"{source}: :types: type {start} is its own ancestor (a cycle through {t})")
            seen.add(t)


def _operator(part: list, domain: DomainModel, source: str) -> Operator | None:
    """The STRIPS operator of an `(:action ...)`; None when its formulas go beyond literals."""
    if len(part) < 2 or not isinstance(part[1], Token):
        raise PDDLSyntaxError(f"{source}: line {part[0].line}: expected (:action NAME :parameters ...)")
    name = part[1]
    fields: dict[str, SExpr] = {}
    items = iter(part[2:])
    for key in items:
        if not isinstance(key, Token) or key not in _ACTION_FIELDS:
            raise PDDLSyntaxError(
                f"{source}: line {line_of(key)}: unknown field {show(key)} of action {name}; "
                f"{listing('field', _ACTION_FIELDS)}"
            )
        value = next(items, None)
        if value is None:
            raise PDDLSyntaxError(f"{source}: line {key.line}: {key} of action {name} has no value")
        fields[key] = value
    params_expr = fields.get(":parameters", [])
    if not isinstance(params_expr, list):
        raise PDDLSyntaxError(f"{source}: line {line_of(params_expr)}: :parameters of {name} must be a list")
    params = tuple((str(v), str(t)) for v, t in typed_list(params_expr, source, f":parameters of {name}"))
    scope = dict(params) | dict(domain.constants)
    for var, typ in params:
        _check_type(typ, domain, source, line_of(params_expr), f"parameter {var} of action {name}")
    pre = literals(fields.get(":precondition", ["and"]))
    eff = literals(fields.get(":effect", ["and"]))
    if pre is None or eff is None:
        return None
    for lits, where in ((pre, "precondition"), (eff, "effect")):
        for atom in (*lits.positive, *lits.negative):
            _check_atom(atom, domain, scope, source, f"{where} of action {name}")
    return Operator(str(name), params, _plain_literals(pre), _plain_literals(eff))


def _plain(atom: Atom) -> Atom:
    """`atom` with plain-string names (the model holds no Tokens, so it pickles)."""
    return Atom(str(atom.predicate), tuple(str(a) for a in atom.args))


def _plain_literals(lits: Literals) -> Literals:
    return Literals(tuple(map(_plain, lits.positive)), tuple(map(_plain, lits.negative)))


def _check_type(typ: str, domain: DomainModel, source: str, line: int, what: str) -> None:
    if typ not in domain.types:
        raise UnknownObjectError(
            f"{source}: line {line}: unknown type '{typ}' of {what}; {listing('type', domain.types)}"
        )


def _check_atom(atom: Atom, domain: DomainModel, scope, source: str, where: str) -> None:
    """The predicate of `atom` exists with its arity; every argument is in `scope` (name -> type)
    with a type the predicate accepts."""
    line = getattr(atom.predicate, "line", 0) or next((a.line for a in atom.args if isinstance(a, Token)), 0)
    at = f"{source}: line {line}: {where}: {atom}"
    if atom.predicate not in domain.predicates:
        raise PDDLSyntaxError(f"{at}: unknown predicate '{atom.predicate}'; {listing('predicate', domain.predicates)}")
    wanted = domain.predicates[atom.predicate]
    if len(wanted) != len(atom.args):
        raise PDDLSyntaxError(f"{at}: {atom.predicate} takes {len(wanted)} arguments, got {len(atom.args)}")
    for i, (arg, typ) in enumerate(zip(atom.args, wanted), start=1):
        if arg not in scope:
            kind = "variable" if arg.startswith("?") else "object"
            names = [n for n in scope if n.startswith("?") == arg.startswith("?")]
            raise UnknownObjectError(f"{at}: undeclared {kind} '{arg}'; {listing(kind, names)}")
        if not domain.is_a(scope[arg], typ):
            raise PDDLSyntaxError(f"{at}: '{arg}' is a {scope[arg]}, but argument {i} of {atom.predicate} is a {typ}")


def read_problem(text: str, source: str, domain: DomainModel, domain_source: str = "the domain") -> ProblemModel:
    """The `ProblemModel` of the PDDL problem `text`, checked against `domain`."""
    name, sections = define_sections(read_sexprs(text, source), "problem", source)
    by_head: dict[str, list] = {}
    for part in sections:
        if part[0] not in _PROBLEM_SECTIONS:
            raise _section_error(source, part, _PROBLEM_SECTIONS)
        if part[0] in by_head:
            raise PDDLSyntaxError(f"{source}: line {part[0].line}: a second {part[0]} section")
        by_head[part[0]] = part
    _check_domain_name(by_head.get(":domain"), domain, source, domain_source, name)
    objects = _objects(by_head.get(":objects", [":objects"]), domain, source)
    if ":goal" not in by_head or len(by_head[":goal"]) != 2:
        raise PDDLSyntaxError(f"{source}: no (:goal FORMULA)")
    init = set()
    for expr in by_head.get(":init", [":init"])[1:]:
        lits = literals(expr)
        if isinstance(expr, list) and expr[:1] == ["="]:
            continue  # a numeric fluent's initial value: nothing goalscene's checks need
        if lits is None or lits.negative or len(lits.positive) != 1:
            raise PDDLSyntaxError(f"{source}: line {line_of(expr)}: :init holds atoms, got {show(expr)}")
        atom = lits.positive[0]
        _check_atom(atom, domain, objects, source, ":init")
        init.add(_plain(atom))
    goal_expr = by_head[":goal"][1]
    _check_formula(goal_expr, domain, dict(objects), source)
    goal = literals(goal_expr)
    return ProblemModel(
        str(name), MappingProxyType(objects), frozenset(init), _plain_literals(goal) if goal is not None else None
    )


def _check_domain_name(part: list | None, domain: DomainModel, source: str, domain_source: str, name: str) -> None:
    if part is None or len(part) != 2 or not isinstance(part[1], Token):
        raise PDDLSyntaxError(f"{source}: problem {name} has no (:domain NAME)")
    if part[1] != domain.name:
        raise UnknownObjectError(
            f"{source}: line {part[1].line}: the problem is for domain '{part[1]}', but it would be planned against "
            f"domain '{domain.name}' ({domain_source}); give the domain file that defines '{part[1]}' (a goal "
            "scene's sidecar field `domain`, or `plan --domain`)"
        )


def _objects(part: list, domain: DomainModel, source: str) -> dict[str, str]:
    objects = dict(domain.constants)
    listed: set[str] = set()
    for obj, typ in typed_list(part[1:], source, ":objects"):
        _check_type(typ, domain, source, typ.line, f"object '{obj}'")
        if obj in listed:
            raise PDDLSyntaxError(f"{source}: line {obj.line}: object '{obj}' is declared twice in :objects")
        listed.add(obj)
        if objects.get(obj, typ) != typ:
            raise PDDLSyntaxError(f"{source}: line {obj.line}: object '{obj}' declared as {objects[obj]} and {typ}")
        objects[str(obj)] = str(typ)
    return objects


def _check_formula(expr: SExpr, domain: DomainModel, scope: dict[str, str], source: str) -> None:
    """Every atom of the goal formula `expr` names a known predicate and declared objects."""
    if not isinstance(expr, list) or not expr or not isinstance(expr[0], Token):
        raise PDDLSyntaxError(f"{source}: line {line_of(expr)}: :goal: expected a formula, got {show(expr)}")
    head = expr[0]
    if head in _CONNECTIVES:
        for sub in expr[1:]:
            _check_formula(sub, domain, scope, source)
    elif head in _QUANTIFIERS and len(expr) == 3 and isinstance(expr[1], list):
        bound = {str(v): str(t) for v, t in typed_list(expr[1], source, f"{head} of :goal")}
        _check_formula(expr[2], domain, scope | bound, source)
    elif head == "=" and len(expr) == 3:
        for arg in expr[1:]:
            if not isinstance(arg, Token) or arg not in scope:
                raise UnknownObjectError(
                    f"{source}: line {line_of(expr)}: :goal: {show(expr)}: undeclared '{show(arg)}'"
                )
    else:
        if not all(isinstance(t, Token) for t in expr):
            raise PDDLSyntaxError(f"{source}: line {line_of(expr)}: :goal: expected an atom, got {show(expr)}")
        _check_atom(Atom(head, tuple(expr[1:])), domain, scope, source, ":goal")


__all__ = ["read_domain", "read_problem", "Literals"]
