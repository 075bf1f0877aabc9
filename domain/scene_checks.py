"""Cross-checks of a goal scene's initial world (the sidecar's poses) against the problem's :init.

An object said to rest at a pose symbol (`(pose X q)`) rests there (its lowest point on the slot,
within `POSE_TOLERANCE`); an object on another movable lies above it, its centre over the lower
one's footprint; a slot on a surface or in a container lies within that object's box in the world
(within `SLOT_TOLERANCE`), and a level slot on a level box or cylinder surface on its top face; no
movable stands over a slot said to be free, and no two movables overlap; every movable is in
exactly one place (on, in or has), at most `MAX_MOVABLE` across, and fits the interior of any open
container the goal puts it in (`check_goal_fits`). `check_declared`: every
declared object and symbol has its sidecar entry and every entry a declaration.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from goalscene.domain.errors import SceneFormatError, UnknownObjectError, choices_message
from goalscene.domain.pddl_reader import Fact, ProblemText
from goalscene.domain.shapes import geometry_bounds
from goalscene.domain.types import Geometry, ObjectRole, Pose, Scene, SceneObject, ShapeKind

POSE_TOLERANCE = 1e-3  # [m] or [rad]: how closely an initial pose must match its pose symbol
# A slot's origin lies within its surface's or container's world box, with SLOT_TOLERANCE [m] to
# spare on every side (a slot may overhang an edge) and SLOT_RISE [m] above it (a tilted slot's
# origin is its object's origin less the bottom offset, so it may lie well above the top face).
SLOT_TOLERANCE = 0.05
SLOT_RISE = 0.3
UPRIGHT = 0.985  # cos 10 deg: a slot or surface whose z axis is this close to the world's is level
# [m] the largest extent of a movable: the Fetch's gripper opens 0.10 m and its arm reaches about
# 1 m, so an object larger than this is a size given in the wrong unit (a mesh file in millimetres)
MAX_MOVABLE = 1.0


def bottom_offset(geometry: Geometry) -> float:
    """How far [m] the lowest point of `geometry` lies below its model origin, along model z."""
    kind = geometry.kind.value
    if kind in ("box", "open_box"):
        return geometry.size[2] / 2
    if kind in ("cylinder", "open_cylinder"):
        return geometry.size[1] / 2
    if kind == "sphere":
        return geometry.size[0]
    from goalscene.domain.shapes import geometry_bounds  # STL / OBJ vertices without trimesh

    return float(-geometry_bounds(geometry)[0, 2])


def facts_by(init: tuple[Fact, ...], predicate: str) -> list[tuple[str, ...]]:
    """The argument tuples of the facts of `predicate` in `init`, in order."""
    return [f.args for f in init if f.predicate == predicate]


def check_declared(
    typed: Mapping[str, str],
    objects: Mapping,
    poses: Mapping[str, Pose],
    geometries: Mapping[str, Geometry],
    where: str,
) -> None:
    """Every object and symbol the problem declares (`typed`: name -> type) has its sidecar entry
    (SceneFormatError), and every sidecar entry names one of the right type (UnknownObjectError)."""
    roles = {r.value for r in ObjectRole}
    for name, typ in typed.items():
        if typ == "pose-symbol":
            if name not in poses:
                raise SceneFormatError(f"{where}: pose symbol '{name}' has no field pose.{name}")
        elif typ == "geometry-symbol":
            if name not in geometries:
                raise SceneFormatError(f"{where}: geometry symbol '{name}' has no field geometry.{name}")
        elif typ in roles:
            if name not in objects:
                raise SceneFormatError(f"{where}: object '{name}' has no field object.{name}")
    for section, table, kind in (
        ("object", objects, roles),
        ("pose", poses, {"pose-symbol"}),
        ("geometry", geometries, {"geometry-symbol"}),
    ):
        for name in table:
            if typed.get(name) not in kind:
                valid = [n for n, t in typed.items() if t in kind]
                raise UnknownObjectError(f"{where}: {section}.{name}: " + choices_message(section, name, valid))


def check_initial_world(
    text: ProblemText, initial: Scene, poses: Mapping[str, Pose], where: str, by_hand: bool = True
) -> None:
    """The sidecar's initial poses agree with :init: slot poses match, stacks go upwards, slots lie
    on their surfaces and in their containers; in a scene written `by_hand` (not grounded from
    perception, whose estimates may sink into each other: grounding reports those), level slots lie
    on their tables' top faces, free slots are uncovered and no two movables overlap. Every movable
    is at most `MAX_MOVABLE` across."""
    _check_facts_agree(text, text.source or text.name)
    for name, typ in text.objects.items():
        if typ == "movable" and name in initial.names:
            check_movable_size(initial.get(name), where)
    for predicate, relation in (("pose-on", "on"), ("pose-in", "in")):
        for q, holder in facts_by(text.init, predicate):
            if q in poses and holder in initial.names:
                check_slot_within(q, poses[q], initial.get(holder), relation, where)
                if relation == "in":
                    check_slot_inside(q, poses[q], initial.get(holder), where)
                if relation == "on" and by_hand:
                    check_slot_on_top(q, poses[q], initial.get(holder), where)
    for obj, q in facts_by(text.init, "pose"):
        if obj in initial.names and q in poses:
            T = initial.get(obj).T_world_object
            lift = Pose.from_xyz_rpy([0.0, 0.0, bottom_offset(initial.get(obj).geometry)])
            if not T.isclose(poses[q] @ lift, atol=POSE_TOLERANCE):
                raise SceneFormatError(
                    f"{where}: object.{obj}: initial pose is not resting at pose.{q}, but :init says (pose {obj} {q})"
                )
    for obj, support in facts_by(text.init, "on"):
        if text.objects.get(support) == "movable" and obj in initial.names and support in initial.names:
            z_obj = initial.get(obj).T_world_object.translation[2]
            z_sup = initial.get(support).T_world_object.translation[2]
            if not z_obj > z_sup:
                raise SceneFormatError(
                    f"{where}: object.{obj}: :init says (on {obj} {support}) but it is not above {support}"
                )
            check_over(initial.get(obj), initial.get(support), where)
    for name, typ in text.objects.items():
        if typ != "movable":
            continue
        held = [
            f
            for f in text.init
            if (f.predicate in ("on", "in") and f.args[:1] == (name,))
            or (f.predicate == "has" and f.args[1:2] == (name,))
        ]
        if len(held) != 1:
            raise SceneFormatError(
                f"{text.source or text.name}: :init must put movable '{name}' in exactly one place (on, in or has), "
                f"found {len(held)}"
            )
    if by_hand:
        _check_hand_written(text, initial, poses, where)


def check_movable_size(obj: SceneObject, where: str) -> None:
    """SceneFormatError unless `obj` is at most MAX_MOVABLE [m] across (its model-frame box)."""
    extent = np.ptp(geometry_bounds(obj.geometry), axis=0)
    if extent.max() > MAX_MOVABLE:
        what = "its mesh file" if obj.geometry.kind is ShapeKind.MESH else "its geometry"
        size = " x ".join(f"{v:.3g}" for v in extent)
        raise SceneFormatError(
            f"{where}: object.{obj.name}: {what} is {size} m across, more than a movable can be "
            f"({MAX_MOVABLE:g} m); sizes and mesh files are in metres (is it in millimetres?)"
        )


# [m] the widest hand-picked grasp: the Fetch's fingers open 0.10 m and leave 5 mm either side
# (`grasping.gripper.GripperSpec().max_width`, which a test keeps equal)
MAX_GRASP_WIDTH = 0.09
GRASP_REACH = 0.01  # [m] how far outside its geometry's box a hand-picked grasp's midpoint may lie


def check_grasp_rows(rows, geometry: Geometry, where: str) -> None:
    """SceneFormatError for a hand-picked grasp row (midpoint, axis, width; model frame) that no
    gripper takes: wider than MAX_GRASP_WIDTH, its midpoint off the geometry's box (GRASP_REACH to
    spare), or wider than the box along its closing axis."""
    lo, hi = geometry_bounds(geometry)
    for k, r in enumerate(rows):
        mid, axis, width = np.asarray(r[:3]), np.asarray(r[3:6]) / np.linalg.norm(r[3:6]), r[6]
        if width > MAX_GRASP_WIDTH:
            raise SceneFormatError(
                f"{where}[{k}]: width {width:g} m is more than the gripper takes ({MAX_GRASP_WIDTH:g} m: it opens "
                "0.10 m and leaves 5 mm either side)"
            )
        if np.any(mid < lo - GRASP_REACH) or np.any(mid > hi + GRASP_REACH):
            raise SceneFormatError(
                f"{where}[{k}]: midpoint {[round(float(v), 4) for v in mid]} lies outside the geometry's box "
                f"({np.round(lo, 4).tolist()} .. {np.round(hi, 4).tolist()}, model frame)"
            )
        across = float(np.abs(axis) @ (hi - lo))  # the box's extent along the closing axis
        if width > across + GRASP_REACH:
            raise SceneFormatError(
                f"{where}[{k}]: width {width:g} m is more than the geometry is across along its axis ({across:.3f} m)"
            )


def check_goal_possible(goal: tuple[Fact, ...], text: ProblemText, source: str) -> None:
    """UnsolvableGoalError, saying why, for a goal no scene can hold, which the planner would only
    call unreachable: an object in two places, two objects in one slot, a cycle of `on`, an object
    on one whose shape is not `flat-top`."""
    from goalscene.domain.errors import UnsolvableGoalError

    def fail(why: str) -> None:
        raise UnsolvableGoalError(f"{source}: the goal cannot hold: {why}")

    place: dict[str, Fact] = {}
    slot: dict[str, str] = {}
    below: dict[str, str] = {}
    flat = {f.args[0] for f in text.init if f.predicate == "flat-top"}
    shape = {f.args[0]: f.args[1] for f in text.init if f.predicate == "geom" and len(f.args) == 2}
    for f in goal:
        if f.predicate in ("on", "in") and len(f.args) == 2:
            o, where = f.args
            if o in place and place[o] != f:
                fail(f"{place[o]} and {f} put {o} in two places")
            place[o] = f
            if f.predicate == "on" and text.objects.get(where) == "movable":
                below[o] = where
                if where in shape and shape[where] not in flat:
                    fail(
                        f"{f} stands {o} on {where}, whose shape {shape[where]} is not flat-top (nothing stands on it)"
                    )
        elif f.predicate == "pose" and len(f.args) == 2:
            o, q = f.args
            if q in slot and slot[q] != o:
                fail(f"(pose {slot[q]} {q}) and (pose {o} {q}) put two objects in slot {q}")
            slot[q] = o
    for start in below:
        chain, o = [start], start
        while o in below:
            o = below[o]
            if o == start:
                fail("the on facts form a cycle: " + " on ".join([*chain, start]))
            if o in chain:
                break
            chain.append(o)


def check_goal_fits(
    goal: tuple[Fact, ...], text: ProblemText, initial: Scene, poses: Mapping[str, Pose], where: str
) -> None:
    """SceneFormatError if the goal puts a movable in an open container (`(in o c)`, or `(pose o q)`
    with `(pose-in q c)`) whose interior it cannot fit, standing as its slots stand it: its
    footprint, turned to lie best, wider than the interior (a box's floor; a cylinder's inner disc)."""
    slots = {q: c for q, c in facts_by(text.init, "pose-in")}
    wanted: dict[tuple[str, str], list[str]] = {}  # (object, container) -> the slots it may take
    for f in goal:
        if f.predicate == "in" and len(f.args) == 2:
            wanted.setdefault((f.args[0], f.args[1]), []).extend(q for q, c in slots.items() if c == f.args[1])
        elif f.predicate == "pose" and len(f.args) == 2 and f.args[1] in slots:
            wanted[(f.args[0], slots[f.args[1]])] = [f.args[1]]
    for (name, holder), qs in wanted.items():
        if name not in initial.names or holder not in initial.names:
            continue
        obj, container = initial.get(name), initial.get(holder)
        interior = _interior(container.geometry)
        footprints = [_footprint(obj.geometry, container.T_world_object.inverse() @ poses[q]) for q in qs if q in poses]
        if interior is None or not footprints or any(_fits(f, interior) for f in footprints):
            continue
        a, b = min(footprints, key=lambda f: f[0] * f[1])
        inside = (
            f"{interior[0] * 100:.1f} cm across"
            if interior[1] == 0
            else " x ".join(f"{v * 100:.1f}" for v in interior) + " cm"
        )
        raise SceneFormatError(
            f"{where}: the goal puts {name} in {holder}, but {name}'s footprint ({a * 100:.1f} x {b * 100:.1f} cm) "
            f"does not fit {holder}'s interior ({inside})"
        )


FIT_TOLERANCE = 1e-3  # [m] how much wider than a container's interior a footprint may be and still fit


def _interior(geometry: Geometry) -> tuple[float, float] | None:
    """An open container's interior, sorted (narrow, wide) [m] for an open box, (diameter, 0) for
    an open cylinder; None for any other shape (its walls are the simulator's, not the scene's)."""
    if geometry.kind is ShapeKind.OPEN_BOX:
        x, y, _, wall = geometry.size[:4]
        lo, hi = sorted((x - 2 * wall, y - 2 * wall))
        return lo, hi
    if geometry.kind is ShapeKind.OPEN_CYLINDER:
        r, _, wall = geometry.size[:3]
        return 2 * (r - wall), 0.0
    return None


def _footprint(geometry: Geometry, T_container_slot: Pose) -> tuple[float, float]:
    """The sorted (narrow, wide) horizontal extents [m] of `geometry`'s box standing as slot frame
    `T_container_slot` stands it, measured along its own two most level axes (its turn about the
    vertical is the placement's to choose)."""
    ext = np.ptp(geometry_bounds(geometry), axis=0)
    if geometry.kind is ShapeKind.SPHERE:
        return float(ext[0]), float(ext[0])
    up = int(np.argmax(np.abs(T_container_slot.rotation[2, :])))  # the model axis nearest the vertical
    lo, hi = sorted(float(ext[i]) for i in range(3) if i != up)
    return lo, hi


def _fits(footprint: tuple[float, float], interior: tuple[float, float]) -> bool:
    a, b = footprint
    if interior[1] == 0:  # a disc of that diameter: a round footprint by its width, a box by its diagonal
        return a <= interior[0] + FIT_TOLERANCE if a == b else float(np.hypot(a, b)) <= interior[0] + FIT_TOLERANCE
    return a <= interior[0] + FIT_TOLERANCE and b <= interior[1] + FIT_TOLERANCE


def _check_facts_agree(text: ProblemText, source: str) -> None:
    """:init's facts agree with each other: nothing stands on an object said `clear`; an object
    `on` a surface (or `in` a container) is not at another one's slot (`pose-on`, `pose-in`)."""
    on_top = {args[1]: args[0] for args in facts_by(text.init, "on")}
    for (x,) in facts_by(text.init, "clear"):
        if x in on_top:
            raise SceneFormatError(f"{source}: :init says (clear {x}) but also (on {on_top[x]} {x})")
    slot_of = {args[0]: args[1] for args in facts_by(text.init, "pose")}
    for predicate, holder_of_slot in (("on", "pose-on"), ("in", "pose-in")):
        slots = {args[0]: args[1] for args in facts_by(text.init, holder_of_slot)}
        for o, holder in facts_by(text.init, predicate):
            q = slot_of.get(o)
            if q is None or text.objects.get(holder) == "movable":
                continue
            placed = _slot_fact(text, q)
            if placed and slots.get(q) != holder:  # the slot is another holder's (one placed nowhere is left)
                raise SceneFormatError(
                    f"{source}: :init says ({predicate} {o} {holder}) and (pose {o} {q}), so ({holder_of_slot} {q} "
                    f"{holder}), but ({placed})"
                )


def _slot_fact(text: ProblemText, q: str) -> str:
    return next((str(f)[1:-1] for f in text.init if f.predicate in ("pose-on", "pose-in") and f.args[:1] == (q,)), "")


def _check_hand_written(text: ProblemText, initial: Scene, poses: Mapping[str, Pose], where: str) -> None:
    """No movable stands over a slot :init says is free, and no two movables overlap."""
    spheres = {
        f.args[1]
        for f in text.init
        if f.predicate == "geom"
        and f.args[0] in initial.names
        and initial.get(f.args[0]).geometry.kind is ShapeKind.SPHERE
    }
    for (g,) in facts_by(text.init, "flat-top"):
        if g in spheres:
            raise SceneFormatError(
                f"{text.source or text.name}: :init says (flat-top {g}), but {g} is a sphere: nothing stands on it"
            )
    held = {args[1] for args in facts_by(text.init, "has")}  # in the gripper: over nothing, whatever its pose
    movables = [o for o in initial.objects if o.role is ObjectRole.MOVABLE and o.name not in held]
    for (q,) in facts_by(text.init, "free"):
        if q in poses:
            check_slot_uncovered(q, poses[q], movables, where)
    for i, a in enumerate(movables):
        for b in movables[i + 1 :]:
            check_apart(a, b, where)


def check_over(obj: SceneObject, support: SceneObject, where: str) -> None:
    """SceneFormatError unless `obj`'s centre (its bounding box's, in the world) lies over `support`'s
    footprint: the xy extent [m] of support's model-frame bounding box placed in the world (within
    POSE_TOLERANCE)."""
    xy = world_corners(support)[:, :2]
    centre = _box_frame(obj)[0].translation[:2]
    if np.any(centre < xy.min(axis=0) - POSE_TOLERANCE) or np.any(centre > xy.max(axis=0) + POSE_TOLERANCE):
        raise SceneFormatError(
            f"{where}: object.{obj.name}: :init says (on {obj.name} {support.name}) but its centre "
            f"({centre[0]:.3f}, {centre[1]:.3f}) m is not over {support.name}'s footprint "
            f"(x {xy[:, 0].min():.3f}..{xy[:, 0].max():.3f}, y {xy[:, 1].min():.3f}..{xy[:, 1].max():.3f}) m"
        )


def world_corners(obj: SceneObject) -> np.ndarray:
    """The 8 corners (8, 3) [m] of `obj`'s model-frame bounding box, placed in the world."""
    from goalscene.domain.shapes import geometry_bounds  # STL / OBJ vertices without trimesh

    lo, hi = geometry_bounds(obj.geometry)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    T = obj.T_world_object
    return corners @ T.rotation.T + T.translation


def check_slot_within(name: str, slot: Pose, holder: SceneObject, relation: str, where: str) -> None:
    """SceneFormatError unless slot `name`'s origin lies within the world-aligned box around `holder`'s
    placed bounding box, SLOT_TOLERANCE [m] to spare on every side and SLOT_RISE above it
    (`relation`: "on" or "in", for the message). A slot metres below its table or beside its bin is
    a typing slip, not a scene."""
    corners = world_corners(holder)
    lo, hi = corners.min(axis=0) - SLOT_TOLERANCE, corners.max(axis=0) + SLOT_TOLERANCE
    hi[2] += SLOT_RISE - SLOT_TOLERANCE
    p = slot.translation
    if np.any(p < lo) or np.any(p > hi):
        axis = "xyz"[int(np.argmax(np.maximum(lo - p, p - hi)))]
        raise SceneFormatError(
            f"{where}: pose.{name}: :init puts the slot {relation} {holder.name}, but its position "
            f"({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m is outside {holder.name}'s extent "
            f"(x {lo[0]:.3f}..{hi[0]:.3f}, y {lo[1]:.3f}..{hi[1]:.3f}, z {lo[2]:.3f}..{hi[2]:.3f}) m along {axis}"
        )


INSIDE_TOLERANCE = 0.005  # [m] how far beyond a container's interior a slot in it may lie


def check_slot_inside(name: str, slot: Pose, container: SceneObject, where: str) -> None:
    """SceneFormatError unless slot `name`, which :init puts in open `container`, lies over its
    interior (within INSIDE_TOLERANCE), not over or beyond a wall (the 5 cm a surface's slot may
    overhang would put a container's slot outside it)."""
    interior = _interior(container.geometry)
    if interior is None:
        return
    p = container.T_world_object.inverse().apply(slot.translation[None])[0]
    if container.geometry.kind is ShapeKind.OPEN_CYLINDER:
        off, limit = float(np.hypot(p[0], p[1])), interior[0] / 2
        inside = off <= limit + INSIDE_TOLERANCE
        what = f"{off * 100:.1f} cm from its axis, its interior's radius {limit * 100:.1f} cm"
    else:
        x, y = container.geometry.size[:2]
        wall = container.geometry.size[3]
        hx, hy = x / 2 - wall, y / 2 - wall
        inside = abs(p[0]) <= hx + INSIDE_TOLERANCE and abs(p[1]) <= hy + INSIDE_TOLERANCE
        what = f"at ({p[0] * 100:.1f}, {p[1] * 100:.1f}) cm in its frame, its interior +-{hx * 100:.1f} x +-{hy * 100:.1f} cm"
    if not inside:
        raise SceneFormatError(
            f"{where}: pose.{name}: :init puts the slot in {container.name}, but it lies outside its interior ({what})"
        )


def check_slot_on_top(name: str, slot: Pose, surface: SceneObject, where: str) -> None:
    """SceneFormatError unless a level slot on a level box or cylinder surface lies on its top face
    (within SLOT_TOLERANCE / 5 [m]): one 20 cm in the air or 5 cm inside the table is a typing
    slip. Tilted slots and other surfaces have only `check_slot_within`."""
    level = slot.rotation[2, 2] > UPRIGHT and surface.T_world_object.rotation[2, 2] > UPRIGHT
    if not level or surface.geometry.kind not in (ShapeKind.BOX, ShapeKind.CYLINDER):
        return
    top = float(world_corners(surface)[:, 2].max())
    height = float(slot.translation[2]) - top
    if abs(height) > SLOT_TOLERANCE / 5:
        where_to = "above" if height > 0 else "below"
        raise SceneFormatError(
            f"{where}: pose.{name}: :init puts the slot on {surface.name}, but it lies {abs(height):.3f} m "
            f"{where_to} {surface.name}'s top face (z = {top:.3f} m)"
        )


def _box_frame(obj: SceneObject) -> tuple[Pose, np.ndarray]:
    """`obj`'s model-frame bounding box as (T_world_box: its pose, centred on the box; half extents (3,) [m])."""
    from goalscene.domain.shapes import geometry_bounds  # STL / OBJ vertices without trimesh

    lo, hi = geometry_bounds(obj.geometry)
    return obj.T_world_object @ Pose.from_xyz_rpy((lo + hi) / 2), (hi - lo) / 2


def _in_footprint(points: np.ndarray, obj: SceneObject, shrink: float = 1.0) -> np.ndarray:
    """Whether each world point (N, 3) lies over `obj`'s model-frame bounding box (its xy extent,
    scaled by `shrink` about its centre), in obj's own frame."""
    T_world_box, half = _box_frame(obj)
    local = T_world_box.inverse().apply(points)
    return np.all(np.abs(local[:, :2]) <= shrink * half[:2], axis=1)


def check_slot_uncovered(name: str, slot: Pose, movables: list[SceneObject], where: str) -> None:
    """SceneFormatError if :init says slot `name` is free but a movable stands over its origin (over
    90 % of its bounding box's footprint, about its centre, at the slot's height: grounding's own
    blocking rule decides the margins, this catches a slot typed under an object)."""
    origin = slot.translation[None, :]
    for o in movables:
        corners = world_corners(o)
        at_height = corners[:, 2].min() - SLOT_TOLERANCE / 5 <= slot.translation[2] <= corners[:, 2].max()
        if at_height and _in_footprint(origin, o, shrink=0.9).any():
            raise SceneFormatError(
                f"{where}: pose.{name}: :init says (free {name}), but object.{o.name} stands over it"
            )


def check_apart(a: SceneObject, b: SceneObject, where: str) -> None:
    """SceneFormatError if two movables overlap at the start: the centre of one's bounding box lies
    inside the other's, shrunk to 80 % (a coarse test: it never rejects objects that only touch)."""
    for p, q in ((a, b), (b, a)):
        centre = _box_frame(p)[0].translation
        T_world_box, half = _box_frame(q)
        if np.all(np.abs(T_world_box.inverse().apply(centre[None, :])[0]) <= 0.8 * half):
            raise SceneFormatError(
                f"{where}: object.{p.name} and object.{q.name} overlap in the initial world "
                f"({p.name}'s centre lies inside {q.name})"
            )
