"""Where each object is: `on` a surface or another object, `in` a container — one place each.

(on a b): a's lowest point within `contact_tolerance` of b's top and a's centre of mass over b's
footprint; its margin is the smaller of the two distances to their thresholds [m]. (in a c): the
share of a's volume inside c's interior, against `in_fraction`. An object resting on another is
`on` it (even inside a bin); otherwise it is `in` a container whose interior holds most of it;
otherwise `on` the surface that bears it. An object touching nothing, or whose centre of mass is
over nothing it touches, is grounded on what lies below it, with a warning; one over nothing at
all (off every support) is an impossible estimate, a PerceptionError.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from goalscene.domain.errors import PerceptionError
from goalscene.domain.types import ObjectRole
from goalscene.perception.grounding.bodies import Body, apart
from goalscene.perception.grounding.params import GroundingParams
from goalscene.perception.grounding.polygons import overlap_depth, point_depth
from goalscene.perception.grounding.report import GroundingWarning, Relation, WarningKind


@dataclass(frozen=True)
class Placement:
    """Where one object was grounded: (on obj support) or (in obj support), with its margin."""

    obj: str
    predicate: str  # "on" or "in"
    support: str
    margin: float


def _on_margin(a: Body, b: Body, tol: float, band: float) -> tuple[float, float, float]:
    """(margin, gap, com depth) of (on a b) [m]: gap = a's lowest point above b's top. Where the
    gap alone rejects it beyond `band`, the centre of mass is not looked at (depth -inf). An
    object resting on another has its centre of mass above the other's: where a's is not above
    b's (two estimates sunk into each other), the margin is that height difference, never > 0, so
    no two objects are ever each on the other."""
    gap = a.z_min - b.z_max
    if tol - abs(gap) <= -band and abs(gap) > 2 * tol:
        return tol - abs(gap), gap, -np.inf
    com_depth = float(point_depth(b.footprint, a.com))
    margin = min(tol - abs(gap), com_depth)
    rise = float(a.com[2] - b.com[2])
    return (margin if rise > 0 else min(margin, rise)), gap, com_depth


def _in_share(a: Body, c: Body, slack: float) -> float:
    """The share of a's volume inside c's interior (points within `slack` [m] outside count)."""
    R, t = a.T_world_object.rotation, a.T_world_object.translation
    pts = c.local(a.shape.volume @ R.T + t)
    return float(np.mean(c.shape.interior_depth(pts) >= -slack))


def place_all(
    bodies: Mapping[str, Body], params: GroundingParams
) -> tuple[dict[str, Placement], list[Relation], list[GroundingWarning]]:
    """The one place of every movable and container in `bodies` (held objects left out)."""
    placements: dict[str, Placement] = {}
    relations: list[Relation] = []
    warnings: list[GroundingWarning] = []
    for a in bodies.values():
        if a.role is ObjectRole.SURFACE:
            continue
        others = [b for b in bodies.values() if b is not a]
        if a.role is ObjectRole.CONTAINER:  # static: on the surface that bears it
            others = [b for b in others if b.role is ObjectRole.SURFACE]
        if not others:
            continue
        placement = _place(a, others, params, relations, warnings)
        if placement is not None:
            placements[a.name] = placement
    return placements, relations, warnings


def _place(
    a: Body, others: list[Body], params: GroundingParams, relations: list[Relation], warnings: list[GroundingWarning]
) -> Placement | None:
    tol, band = params.contact_tolerance, params.ambiguity_band
    on = {b.name: _on_margin(a, b, tol, band) for b in others if b.role is not ObjectRole.CONTAINER}
    share = {
        c.name: _in_share(a, c, params.interior_slack) - params.in_fraction
        for c in others
        if c.role is ObjectRole.CONTAINER and c.shape.is_container and not apart(a, c, tol)
    }
    roles = {b.name: b.role for b in others}
    movable = {n: m for n, m in on.items() if roles[n] is ObjectRole.MOVABLE}
    surface = {n: m for n, m in on.items() if roles[n] is ObjectRole.SURFACE}
    choice: Placement | None = None
    for predicate, pool in (("on", movable), ("in", share), ("on", surface)):
        margins = {n: (m[0] if isinstance(m, tuple) else m) for n, m in pool.items()}
        best = max(margins, key=margins.__getitem__, default=None)
        if best is not None and margins[best] > 0:
            choice = Placement(a.name, predicate, best, margins[best])
            break
    for name, m in on.items():
        _note(relations, warnings, "on", (a.name, name), m[0], band, "m", choice)
    for name, fraction in share.items():
        _note(relations, warnings, "in", (a.name, name), fraction, params.fraction_band, "share", choice)
    if choice is None:
        return _fallback(a, others, on, params, warnings)
    _check_bridging(a, choice, movable if choice.support in movable else {}, warnings)
    if a.role is ObjectRole.MOVABLE:
        _check_stability(a, choice, others, params, warnings)
    return choice


def _note(relations, warnings, predicate, args, margin, band, unit, choice) -> None:
    """Record a candidate relation that was decided, or rejected within its band of the threshold
    (not one that passed its threshold but lost to a place that comes first)."""
    chosen = choice is not None and (choice.predicate, choice.support) == (predicate, args[1])
    if not chosen and (margin <= -band or margin > 0):
        return
    ambiguous = abs(margin) < band
    relations.append(Relation(predicate, args, chosen, margin if chosen else -abs(margin), unit, ambiguous))
    if ambiguous:
        verdict = "decided" if chosen else "rejected"
        warnings.append(
            GroundingWarning(
                WarningKind.AMBIGUOUS,
                args,
                margin,
                f"({predicate} {' '.join(args)}) {verdict} within {margin:+.4f} {unit} of its threshold",
            )
        )


def _check_bridging(a: Body, choice: Placement, movable: Mapping[str, tuple], warnings) -> None:
    second = [n for n, m in movable.items() if n != choice.support and m[0] > 0]
    if second:
        warnings.append(
            GroundingWarning(
                WarningKind.UNSTABLE,
                (a.name, choice.support, *second),
                choice.margin,
                f"{a.name} rests on {', '.join([choice.support, *second])}: grounded on {choice.support}, "
                "which bears it most",
            )
        )


def _check_stability(a: Body, choice: Placement, others: list[Body], params: GroundingParams, warnings) -> None:
    """A leaning object: its centre of mass is not over its own contact points."""
    depth = float(point_depth(a.contact_support(params.stability_band), a.com))
    if depth >= 0:
        return
    near = [
        b.name
        for b in others
        if b.name != choice.support
        and b.role is not ObjectRole.SURFACE
        and not apart(a, b, params.contact_tolerance)
        and b.depth_of(a) > -params.contact_tolerance
    ]
    leans = f", leaning against {', '.join(near)}" if near else ""
    warnings.append(
        GroundingWarning(
            WarningKind.UNSTABLE,
            (a.name, *near),
            depth,
            f"{a.name}'s centre of mass is {-depth * 1000:.1f} mm outside what it stands on{leans}; "
            f"grounded ({choice.predicate} {a.name} {choice.support})",
        )
    )


def _fallback(a: Body, others: list[Body], on: Mapping[str, tuple], params: GroundingParams, warnings):
    """No support holds: ground `a` on the highest thing below its centre of mass, and say why.

    Only a body whose footprint overlaps a's (within `contact_tolerance`) and whose own centre of
    mass is lower can be below it or touch it; where none is, `a` is off every support, an
    estimate no physical scene has: PerceptionError.
    """
    tol = params.contact_tolerance
    bodies = {b.name: b for b in others}
    under = {
        n for n in on if float(overlap_depth(bodies[n].footprint, a.footprint)) > -tol and bodies[n].com[2] < a.com[2]
    }
    com_depth = {n: float(point_depth(bodies[n].footprint, a.com)) for n in on}  # not gated by the gap here
    below = [n for n, (_, gap, _) in on.items() if n in under and com_depth[n] > 0 and gap > -tol]
    heights = {b.name: b.z_max for b in others}
    if below:
        support = max(below, key=heights.__getitem__)
    elif under:
        support = max(under, key=lambda n: on[n][0])
    elif on:
        raise PerceptionError(
            f"impossible pose estimate: {a.name} is off every support (none of {', '.join(sorted(on))} "
            f"has its footprint within {tol * 1000:.0f} mm of {a.name}'s and its centre of mass lower; "
            "it would float or fall)"
        )
    else:
        return None
    margin, gap, _ = on[support]
    touching = [n for n, (_, g, _) in on.items() if n in under and abs(g) <= tol and com_depth[n] <= 0]
    if touching:
        kind, what = (
            WarningKind.UNSTABLE,
            f"overhangs {', '.join(touching)} (its centre of mass is over nothing it touches)",
        )
    else:
        kind, what = WarningKind.IMPOSSIBLE, f"floats {gap * 1000:.1f} mm above {support}"
    warnings.append(
        GroundingWarning(
            kind, (a.name, support, *touching), margin, f"{a.name} {what}; grounded (on {a.name} {support})"
        )
    )
    return Placement(a.name, "on", support, margin)


def penetrations(bodies: Mapping[str, Body], params: GroundingParams) -> list[GroundingWarning]:
    """Pairs of objects interpenetrating deeper than `penetration_tolerance`: impossible estimates."""
    out = []
    names = list(bodies)
    for i, na in enumerate(names):
        for nb in names[i + 1 :]:
            a, b = bodies[na], bodies[nb]
            if a.role is not ObjectRole.MOVABLE and b.role is not ObjectRole.MOVABLE:
                continue
            if apart(a, b, 0.0):
                continue
            depth = max(b.depth_of(a), a.depth_of(b))
            if depth > params.penetration_tolerance:
                out.append(
                    GroundingWarning(
                        WarningKind.IMPOSSIBLE,
                        (na, nb),
                        depth - params.penetration_tolerance,
                        f"{na} and {nb} interpenetrate by {depth * 1000:.1f} mm "
                        f"(more than {params.penetration_tolerance * 1000:.0f} mm)",
                    )
                )
    return out
