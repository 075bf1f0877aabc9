"""Pose symbols for perceived positions, and which declared slots are free.

An object resting on a surface or in a container (not on another object) gets a pose symbol:
the declared slot of its support it stands at (its origin within `slot_position_tolerance`
horizontally of where the slot puts it, its yaw modulo its shape's symmetry and its tilt relative
to the slot frame within `slot_angle_tolerance`); else the nearest declared slot its footprint
covers, standing as the slot stands it (a toppled object takes none); else a new symbol
`q-at-<object>` where it stands. A declared slot is free when no object
takes it and no object at its height covers its footprint (the slot's `size`, default the largest
movable's footprint) grown by `slot_clearance`; a container's own walls do not count against its
slots. A slot covered by one movable only is (blocks object slot): the domain's `vacate` frees it
while that object is held.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from goalscene.domain.scenefile import GoalScene
from goalscene.domain.types import ObjectRole, Pose
from goalscene.perception.grounding.bodies import Body
from goalscene.perception.grounding.params import GroundingParams
from goalscene.perception.grounding.polygons import overlap_depth, rectangle_support
from goalscene.perception.grounding.report import GroundingWarning, Relation, WarningKind
from goalscene.perception.grounding.supports import Placement

NEW_SYMBOL_PREFIX = "q-at-"


@dataclass
class SlotResult:
    """Each placed object's pose symbol, the new symbols (slot frame, support, predicate), free slots."""

    symbol_of: dict[str, str] = field(default_factory=dict)
    new: dict[str, tuple[Pose, str, str]] = field(
        default_factory=dict
    )  # symbol -> (T_world_slot, support, pose-on|pose-in)
    free: set[str] = field(default_factory=set)
    blocks: list[tuple[str, str]] = field(default_factory=list)  # (object, slot): the one movable covering it
    relations: list[Relation] = field(default_factory=list)
    warnings: list[GroundingWarning] = field(default_factory=list)


def declared_slots(goal_scene: GoalScene) -> dict[str, tuple[str, str]]:
    """Declared pose symbol -> (its support, "pose-on" or "pose-in")."""
    return {f.args[0]: (f.args[1], f.predicate) for f in goal_scene.init if f.predicate in ("pose-on", "pose-in")}


def slot_support(goal_scene: GoalScene, symbol: str, default_size: tuple[float, float]) -> np.ndarray:
    """The support function (K,) of a slot's footprint: its `size` (or `default_size`) about its origin."""
    T = goal_scene.poses[symbol]
    yaw = math.atan2(T.rotation[1, 0], T.rotation[0, 0])
    return rectangle_support(T.translation[:2], yaw, goal_scene.slot_sizes.get(symbol, default_size))


def default_slot_size(bodies: Mapping[str, Body]) -> tuple[float, float]:
    """The footprint (x, y) [m] of the movable with the largest one (0.05 m square if none)."""
    sizes = [b.shape.footprint for b in bodies.values() if b.role is ObjectRole.MOVABLE]
    return max(sizes, key=lambda s: s[0] * s[1], default=(0.05, 0.05))


def _slot_errors(body: Body, T_slot: Pose) -> tuple[float, float]:
    """(horizontal distance [m] of the body's origin from where the slot puts it, and its tilt or
    yaw error modulo the shape's symmetry, whichever is larger [rad]) relative to the slot frame."""
    expected = T_slot.translation + T_slot.rotation[:, 2] * body.shape.bottom_offset  # T_slot · lift
    distance = float(np.hypot(*(body.T_world_object.translation - expected)[:2]))
    R = T_slot.rotation.T @ body.T_world_object.rotation
    tilt = float(math.acos(max(-1.0, min(1.0, R[2, 2]))))
    period = body.shape.yaw_period
    yaw_err = 0.0
    if period > 0:
        d = math.atan2(R[1, 0], R[0, 0]) % period
        yaw_err = min(d, period - d)
    return distance, max(tilt, yaw_err)


def _tilt(body: Body, T_slot: Pose) -> float:
    """The angle [rad] between the body's model z and the slot frame's: how far it is tipped over
    from standing as the slot stands it."""
    R = T_slot.rotation.T @ body.T_world_object.rotation
    return float(math.acos(max(-1.0, min(1.0, R[2, 2]))))


def assign_slots(
    bodies: Mapping[str, Body],
    placements: Mapping[str, Placement],
    goal_scene: GoalScene,
    params: GroundingParams,
    default_size: tuple[float, float],
) -> SlotResult:
    out = SlotResult()
    slots = declared_slots(goal_scene)
    placed = [p for p in placements.values() if bodies[p.obj].role is ObjectRole.MOVABLE and p.support in bodies]
    placed = [p for p in placed if bodies[p.support].role is not ObjectRole.MOVABLE]
    taken: dict[str, str] = {}
    matches = []
    for p in placed:
        a = bodies[p.obj]
        for q, (support, _) in slots.items():
            if support != p.support:
                continue
            distance, angle = _slot_errors(a, goal_scene.poses[q])
            m_pos = params.slot_position_tolerance - distance
            m_ang = params.slot_angle_tolerance - angle
            if m_pos > -params.ambiguity_band and m_ang > -params.angle_band:
                matches.append((-m_pos, p.obj, q, m_pos, m_ang))
    for _, obj, q, m_pos, m_ang in sorted(matches):
        holds = m_pos > 0 and m_ang > 0 and obj not in out.symbol_of and q not in taken
        ambiguous = abs(m_pos) < params.ambiguity_band or abs(m_ang) < params.angle_band
        if holds or ambiguous:
            out.relations.append(Relation("pose", (obj, q), holds, m_pos if holds else -abs(m_pos), "m", ambiguous))
        if ambiguous:
            out.warnings.append(
                GroundingWarning(
                    WarningKind.AMBIGUOUS,
                    (obj, q),
                    min(m_pos, m_ang),
                    f"(pose {obj} {q}) {'decided' if holds else 'rejected'} within {m_pos:+.4f} m / {m_ang:+.3f} rad "
                    "of the slot tolerances",
                )
            )
        if holds:
            out.symbol_of[obj], taken[q] = q, obj
    blocked = _blocking(bodies, goal_scene, slots, params, default_size)
    for p in placed:
        if p.obj in out.symbol_of:
            continue
        mine = {
            q: m
            for q, m in blocked.get(p.obj, {}).items()
            if m > 0
            and slots[q][0] == p.support
            and q not in taken
            and _tilt(bodies[p.obj], goal_scene.poses[q]) <= params.slot_angle_tolerance
        }  # a toppled object covering a slot does not take it: (pose o q) would say it stands there
        if mine:  # it takes the covered slot nearest its origin (picking frees it; `vacate` the others)
            xy = bodies[p.obj].T_world_object.translation[:2]
            near = {q: float(np.hypot(*(goal_scene.poses[q].translation[:2] - xy))) for q in mine}
            ranked = sorted(near, key=near.__getitem__)
            q = ranked[0]
            out.symbol_of[p.obj], taken[q] = q, p.obj
            gap = near[ranked[1]] - near[q] if len(ranked) > 1 else math.inf
            out.relations.append(Relation("pose", (p.obj, q), True, mine[q], "m", gap < params.ambiguity_band))
            if gap < params.ambiguity_band:
                out.warnings.append(
                    GroundingWarning(
                        WarningKind.AMBIGUOUS,
                        (p.obj, q, ranked[1]),
                        gap,
                        f"{p.obj} covers slots {q} and {ranked[1]}, nearly as near (within {gap * 1000:.1f} mm): "
                        f"it takes {q}",
                    )
                )
            continue
        symbol = _new_symbol(p.obj, goal_scene, out.new)
        out.new[symbol] = (
            _slot_here(bodies[p.obj], bodies[p.support], params),
            p.support,
            _pose_predicate(bodies[p.support]),
        )
        out.symbol_of[p.obj] = symbol
    holders = {n for n, q in out.symbol_of.items() if q in slots}  # movables at declared slots
    _occupancy(out, slots, taken, blocked, params, holders)
    return out


def _pose_predicate(support: Body) -> str:
    return "pose-in" if support.role is ObjectRole.CONTAINER else "pose-on"


def _new_symbol(obj: str, goal_scene: GoalScene, new: Mapping) -> str:
    base = NEW_SYMBOL_PREFIX + obj
    used = set(goal_scene.poses) | set(new) | set(goal_scene.initial.names) | set(goal_scene.geometries)
    symbol, k = base, 2
    while symbol in used:
        symbol, k = f"{base}-{k}", k + 1
    return symbol


def _slot_here(a: Body, support: Body, params: GroundingParams) -> Pose:
    """The slot frame T_world_slot for where `a` stands: on the support's top face (its floor for a
    container) under a's origin, yawed as a is; for an object not upright (tilted beyond
    `slot_angle_tolerance`), the frame that puts a exactly at its perceived pose."""
    if a.tilt > params.slot_angle_tolerance:
        return a.T_world_object @ Pose.from_xyz_rpy([0.0, 0.0, -a.shape.bottom_offset])
    if support.role is ObjectRole.CONTAINER:
        top = support.T_world_object.apply(np.array([[0.0, 0.0, support.shape.floor_height()]]))[0, 2]
    else:
        top = support.z_max
    x, y, _ = a.T_world_object.translation
    return Pose.from_xyz_rpy([x, y, top], [0.0, 0.0, a.yaw])


def _blocking(
    bodies: Mapping[str, Body],
    goal_scene: GoalScene,
    slots: Mapping[str, tuple[str, str]],
    params: GroundingParams,
    default_size: tuple[float, float],
) -> dict[str, dict[str, float]]:
    """Object -> slot -> overlap margin [m] (> 0: its grown footprint covers the slot), for the
    objects at each slot's height (not surfaces, not the slot's own container)."""
    out: dict[str, dict[str, float]] = {}
    for q, (support, _) in slots.items():
        poly = slot_support(goal_scene, q, default_size)
        z = goal_scene.poses[q].translation[2]
        level = z + params.contact_tolerance
        for b in bodies.values():
            if b.role is ObjectRole.SURFACE or b.name == support or not (b.z_min <= level <= b.z_max):
                continue
            out.setdefault(b.name, {})[q] = float(overlap_depth(b.footprint, poly)) + params.slot_clearance
    return out


def _occupancy(
    out: SlotResult, slots, taken: Mapping[str, str], blocked, params: GroundingParams, holders: set[str]
) -> None:
    """Free slots; a slot covered by one object only, a movable holding a declared slot, is
    (blocks object slot): put back, that object stands at its own slot's pose, clear of this one."""
    band = params.ambiguity_band
    for q in slots:
        if q in taken:
            continue
        cover = {obj: m[q] for obj, m in blocked.items() if q in m}
        worst = max(cover, key=cover.__getitem__, default=None)
        margin = -cover[worst] if worst is not None else math.inf
        if margin > 0:
            out.free.add(q)
        covering = [obj for obj, m in cover.items() if m > 0]
        if len(covering) == 1 and covering[0] in holders:
            out.blocks.append((covering[0], q))
        if math.isfinite(margin):
            out.relations.append(Relation("free", (q,), margin > 0, abs(margin), "m", abs(margin) < band))
        if abs(margin) < band:
            out.warnings.append(
                GroundingWarning(
                    WarningKind.AMBIGUOUS,
                    (q, worst or ""),
                    margin,
                    f"slot {q} is {'free' if margin > 0 else 'blocked'} by {worst} within {margin:+.4f} m",
                )
            )
