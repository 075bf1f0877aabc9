"""Goal scenes: a PDDL problem plus the one sidecar (`<name>.scene.toml`) with what PDDL cannot say.

The problem file's `:goal` is the desired scene; the sidecar gives every object's geometry, the
numeric pose of every pose symbol and the initial world for the simulator (format:
problems/README.md). `load_goal_scene` reads both, cross-checks them and returns a `GoalScene`.
The PDDL is read with a small s-expression reader here (objects, :init, :goal), so loading a scene
does not need Unified Planning; the planner parses the same files with UP.

Modules: `domain.pddl_reader` (the s-expression reader; its names are importable from here too),
`domain.sidecar_fields` (each sidecar field, checked as read), `domain.scene_checks` (the
cross-checks of the two files); this one holds `GoalScene` and `load_goal_scene`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType

from goalscene.domain import TABLETOP_DOMAIN
from goalscene.domain.errors import SceneFormatError, UnknownObjectError, choices_message
from goalscene.domain.fileio import parse_toml
from goalscene.domain.pddl_reader import (  # the PDDL reader's names, importable from here as before
    Fact,
    ProblemText,
    check_goal_objects,
    goal_facts,
    read_problem_text,
    read_sexprs,
    read_text,
)
from goalscene.domain.scene_checks import (
    bottom_offset,
    check_declared,
    check_goal_fits,
    check_goal_possible,
    check_grasp_rows,
    check_initial_world,
    facts_by,
)
from goalscene.domain.shapes import is_container
from goalscene.domain.sidecar_fields import check_keys, geometry_entry, grasp_rows, pose_entry, slot_entries, sub_table
from goalscene.domain.types import Geometry, ObjectRole, Pose, Scene, SceneObject

__all__ = [
    "FRAMES",
    "SIDECAR_SUFFIX",
    "Fact",
    "GoalScene",
    "bottom_offset",
    "check_goal_objects",
    "goal_facts",
    "load_goal_scene",
    "read_problem_text",
    "read_sexprs",
    "read_text",
    "sidecar_path",
]

SIDECAR_SUFFIX = ".scene.toml"
FRAMES = ("world", "support")  # the robot's world frame, or the support plane's (a frame without a camera pose)


@dataclass(frozen=True, eq=False)
class GoalScene:
    """A goal scene: the PDDL files, the initial world and the numbers behind the symbols.

    `initial` holds every movable, surface and container at its initial pose T_world_object;
    `poses` maps each pose symbol to its slot frame T_world_slot on the support's top face (an
    object in the slot has its lowest point at the slot origin: `T_world_at`); `geometries` maps
    each geometry symbol to its shape; `init` and `goal` are the problem's facts. `models` maps
    every object to its perception model name (the sidecar's `model`, default the object's own
    name); `slot_sizes` the pose symbols that declare a footprint `size` to it, (x, y) [m] in
    the slot frame; `frame` says which frame "world" is ("world": the robot's; "support": the
    support plane's, for a frame without a camera pose); `perceived` holds the perceived poses
    T_world_object of a grounded scene (`[perceived.<object>]`), apart from the slot poses.
    `grasps` maps each object whose geometry lists hand-picked grasp points (`grasps = [[x, y, z,
    ax, ay, az, width], ...]`: midpoint, closing axis, width, model frame) to those rows; grasping
    uses them instead of generated ones.
    """

    name: str
    problem: Path
    domain: Path
    sidecar: Path
    initial: Scene
    poses: Mapping[str, Pose]
    geometries: Mapping[str, Geometry]
    init: tuple[Fact, ...]
    goal: tuple[Fact, ...]
    models: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    slot_sizes: Mapping[str, tuple[float, float]] = field(default_factory=lambda: MappingProxyType({}))
    frame: str = "world"
    perceived: Mapping[str, Pose] = field(default_factory=lambda: MappingProxyType({}))
    grasps: Mapping[str, tuple[tuple[float, ...], ...]] = field(default_factory=lambda: MappingProxyType({}))

    def model_of(self, obj: str) -> str:
        """The perception model name of `obj` (its own name unless the sidecar maps it)."""
        return self.models.get(obj, obj)

    def moved(self, T_new_old: Pose, frame: str = "world") -> GoalScene:
        """This scene with every pose (objects, slots, perceived poses) carried into another frame by
        `T_new_old`, which then is `frame` (e.g. a support-plane scene set on a table before the robot)."""
        initial = Scene(tuple(replace(o, T_world_object=T_new_old @ o.T_world_object) for o in self.initial.objects))
        return replace(
            self,
            initial=initial,
            poses=MappingProxyType({q: T_new_old @ T for q, T in self.poses.items()}),
            perceived=MappingProxyType({n: T_new_old @ T for n, T in self.perceived.items()}),
            frame=frame,
        )

    def T_world_at(self, obj: str, pose_symbol: str) -> Pose:
        """T_world_object of `obj` resting in slot `pose_symbol` (its lowest point on the slot)."""
        lift = Pose.from_xyz_rpy([0.0, 0.0, bottom_offset(self.initial.get(obj).geometry)])
        return self.poses[pose_symbol] @ lift


def sidecar_path(problem: Path) -> Path:
    """`<dir>/<name>.pddl` -> `<dir>/<name>.scene.toml`."""
    problem = Path(problem)
    return problem.with_name(problem.stem + SIDECAR_SUFFIX)


def _domain_path(domain: object, base: Path, where: str) -> Path:
    """The sidecar's `domain` (a path relative to `base`, default the tabletop domain), which must exist."""
    if domain is None:
        domain_path = TABLETOP_DOMAIN
    elif isinstance(domain, str):
        domain_path = (base / domain).resolve()
    else:
        raise SceneFormatError(f"{where}: field 'domain' must be a path string")
    if not domain_path.is_file():
        raise SceneFormatError(f"{where}: field 'domain': no such file {domain_path}")
    return domain_path


def load_goal_scene(problem: str | Path) -> GoalScene:
    """Read the goal scene `problem` (a .pddl path) and its sidecar; cross-check them.

    Raises InputFileError (a file missing), PDDLSyntaxError, SceneFormatError (naming the bad
    field) and UnknownObjectError (a name in one file that the other does not define).
    """
    problem = Path(problem)
    sidecar = sidecar_path(problem)
    text = read_problem_text(problem)
    check_goal_objects(text, str(problem))
    data = parse_toml(read_text(sidecar), sidecar)
    where = str(sidecar)
    check_keys(data, {"domain", "frame", "geometry", "object", "pose", "perceived"}, where)
    frame = data.get("frame", "world")
    if frame not in FRAMES:
        raise SceneFormatError(f"{where}: field 'frame' must be one of {', '.join(FRAMES)}, got {frame!r}")
    base = sidecar.parent

    domain_path = _domain_path(data.get("domain"), base, where)
    geometries, hand_picked = _geometries(sub_table(data, "geometry", where), base, where)
    poses, slot_sizes = slot_entries(sub_table(data, "pose", where), where)
    objects = sub_table(data, "object", where)
    check_declared(text.objects, objects, poses, geometries, where)
    initial, models, grasps = _objects(objects, text, geometries, hand_picked, where)
    check_initial_world(text, initial, poses, where, by_hand="perceived" not in data)
    goal = goal_facts(text.goal, str(problem))
    check_goal_possible(goal, text, str(problem))
    check_goal_fits(goal, text, initial, poses, where)
    perceived = _perceived(sub_table(data, "perceived", where), objects, where)

    return GoalScene(
        name=text.name or problem.stem,
        problem=problem.resolve(),
        domain=domain_path,
        sidecar=sidecar.resolve(),
        initial=initial,
        poses=MappingProxyType(poses),
        geometries=MappingProxyType(geometries),
        init=text.init,
        goal=goal,
        models=MappingProxyType(models),
        slot_sizes=MappingProxyType(slot_sizes),
        frame=frame,
        perceived=MappingProxyType(perceived),
        grasps=MappingProxyType(grasps),
    )


Grasps = tuple[tuple[float, ...], ...]  # hand-picked grasp rows (`GoalScene.grasps`)


def _geometries(table: Mapping, base: Path, where: str) -> tuple[dict[str, Geometry], dict[str, Grasps]]:
    """Geometry symbol -> its shape, and -> its hand-picked grasp rows where it lists any."""
    geometries: dict[str, Geometry] = {}
    hand_picked: dict[str, Grasps] = {}
    for name, entry in table.items():
        entry = dict(entry) if isinstance(entry, dict) else {}
        rows = grasp_rows(entry.pop("grasps"), f"{where}: geometry.{name}.grasps") if "grasps" in entry else None
        geometries[name] = geometry_entry(entry, base, f"{where}: geometry.{name}")
        if rows is not None:
            check_grasp_rows(rows, geometries[name], f"{where}: geometry.{name}.grasps")
            hand_picked[name] = rows
    return geometries, hand_picked


def _objects(
    objects: Mapping,
    text: ProblemText,
    geometries: Mapping[str, Geometry],
    hand_picked: Mapping[str, Grasps],
    where: str,
) -> tuple[Scene, dict[str, str], dict[str, Grasps]]:
    """The initial world of the sidecar's `[object.*]` entries (each geometry as :init's `geom`
    says), every object's model name, and the grasp rows of those whose geometry lists some."""
    roles = {r.value: r for r in ObjectRole}
    geom_of: dict[str, str] = {args[0]: args[1] for args in facts_by(text.init, "geom")}
    scene_objects = []
    models: dict[str, str] = {}
    grasps: dict[str, Grasps] = {}
    for name, entry in objects.items():
        at = f"{where}: object.{name}"
        if not isinstance(entry, dict):
            raise SceneFormatError(f"{at} must be a table")
        check_keys(entry, {"geometry", "xyz", "rpy", "model"}, at)
        model = entry.get("model", name)
        if not isinstance(model, str) or not model:
            raise SceneFormatError(f"{at}.model: expected a model name string, got {model!r}")
        models[name] = model
        symbol = entry.get("geometry")
        if not isinstance(symbol, str):
            raise SceneFormatError(f"{at}: field 'geometry' must name a geometry symbol")
        if symbol not in geometries:
            raise UnknownObjectError(f"{at}.geometry: " + choices_message("geometry", symbol, list(geometries)))
        if geom_of.get(name) != symbol:
            raise SceneFormatError(
                f"{at}.geometry: '{symbol}' but the problem's :init says (geom {name} {geom_of.get(name)})"
            )
        role = roles[text.objects[name]]
        if is_container(geometries[symbol]) and role is not ObjectRole.CONTAINER:
            raise SceneFormatError(
                f"{at}.geometry: '{symbol}' is an open container ({geometries[symbol].kind.value}), so {name} "
                f"must be declared '{name} - container', not {role.value}"
            )
        scene_objects.append(SceneObject(name, role, geometries[symbol], pose_entry(entry, at)))
        if symbol in hand_picked:
            grasps[name] = hand_picked[symbol]
    return Scene(tuple(scene_objects)), models, grasps


def _perceived(table: Mapping, objects: Mapping, where: str) -> dict[str, Pose]:
    """The perceived poses T_world_object of a grounded scene (`[perceived.<object>]`)."""
    perceived = {}
    for name, entry in table.items():
        at = f"{where}: perceived.{name}"
        if name not in objects:
            raise UnknownObjectError(f"{at}: " + choices_message("object", name, list(objects)))
        if not isinstance(entry, dict):
            raise SceneFormatError(f"{at} must be a table")
        check_keys(entry, {"xyz", "rpy"}, at)
        perceived[name] = pose_entry(entry, at)
    return perceived
