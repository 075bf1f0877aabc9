"""Lower bounds on plan length, so that an anytime search can stop once its plan is provably shortest.

Only for goalscene's tabletop domain, whose actions come in moves (a pick-kind action, then a
put-kind action, of one object); other domains get no bound (None).
"""

from __future__ import annotations

from goalscene.planner.pddl import Atom, DomainModel, ProblemModel

_PLACED = ("on", "in", "pose")  # the atoms that say where an object is: (on o x), (in o c), (pose o q)


def tabletop_lower_bound(domain: DomainModel, problem: ProblemModel) -> int | None:
    """A lower bound on the number of actions of any plan, or None outside the tabletop domain.

    An object must move if one of its goal atoms (on/in/pose with it first) is false initially,
    or if it rests, directly or not, on an object that must move: pick, unstack and take-out all
    need the object clear. Each move is a pick-kind and a put-kind action; only an object with
    no goal atom of its own may end held (one action less), and not if the goal asks for an
    empty hand. An object X that must move twice: X rests on Y initially, (on X Y) is a goal
    atom, and Y must move. Y is clear when it is first picked, so X left it before (its first
    move, put down before Y is picked, one hand); X is back on Y at the end, so a later move
    puts it there.
    """
    if domain.name != "tabletop" or problem.goal is None or problem.goal.negative:
        return None
    init, goal = problem.init, problem.goal.positive
    wanted = [a for a in goal if a.predicate in _PLACED]
    must = {a.args[0] for a in wanted if a not in init}
    below = {a.args[0]: a.args[1] for a in init if a.predicate == "on"}
    grown = True
    while grown:
        grown = False
        for obj, support in below.items():
            if support in must and obj not in must:
                must.add(obj)
                grown = True
    placed_by_goal = {a.args[0] for a in wanted}
    may_end_held = not any(a.predicate == "handempty" for a in goal) and bool(must - placed_by_goal)
    twice = {x for x, y in below.items() if x in must and y in must and Atom("on", (x, y)) in wanted}
    return max(0, 2 * (len(must) + len(twice)) - int(may_end_held))
