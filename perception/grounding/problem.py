"""`GroundedProblem`: a goal scene's problem with its `:init` from perception, written as PDDL and
as a sidecar that `domain.scenefile.load_goal_scene` reads back."""

from __future__ import annotations

import functools
import math
import os
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from goalscene.domain.scenefile import SIDECAR_SUFFIX, Fact, GoalScene, read_problem_text, read_text
from goalscene.domain.types import Geometry, Pose, Scene, ShapeKind
from goalscene.perception.grounding.report import GroundingWarning, Relation, WarningKind

TYPE_ORDER = ("robot", "surface", "container", "movable", "pose-symbol", "geometry-symbol")


@dataclass(frozen=True, eq=False)
class GroundedProblem:
    """The facts grounding found, with what it needs to write them.

    `init`: the initial state; `new_poses`: new pose symbol -> slot frame T_world_slot; `world`:
    every object at the pose its facts imply (slot poses for objects with a pose symbol);
    `perceived`: object -> perceived T_world_object; `relations`: every decided relation with its
    margin; `warnings`: ambiguous relations, impossible or unstable estimates; `frame`: "world"
    (the robot's) or "support" (the support plane's).
    """

    goal_scene: GoalScene
    init: tuple[Fact, ...]
    new_poses: Mapping[str, Pose]
    world: Scene
    perceived: Mapping[str, Pose]
    relations: tuple[Relation, ...]
    warnings: tuple[GroundingWarning, ...]
    frame: str = "world"

    @property
    def goal(self) -> tuple[Fact, ...]:
        return self.goal_scene.goal

    @property
    def ambiguous(self) -> tuple[GroundingWarning, ...]:
        return tuple(w for w in self.warnings if w.kind is WarningKind.AMBIGUOUS)

    def objects(self) -> dict[str, str]:
        """Object -> PDDL type: the goal scene's objects and the new pose symbols."""
        typed = dict(problem_objects(self.goal_scene.problem))
        typed.update((q, "pose-symbol") for q in self.new_poses)
        return typed

    def to_pddl(self) -> str:
        """The PDDL problem: the goal scene's objects (plus new pose symbols), this `:init`, its `:goal`."""
        by_type: dict[str, list[str]] = {}
        for name, typ in self.objects().items():
            by_type.setdefault(typ, []).append(name)
        order = [t for t in TYPE_ORDER if t in by_type] + [t for t in by_type if t not in TYPE_ORDER]
        lines = [
            f"; {self.goal_scene.name}: :init grounded from perception (goalscene ground), frame {self.frame}",
            f"(define (problem {self.goal_scene.name})",
            f"  (:domain {_domain_name(self.goal_scene.domain)})",
            "  (:objects",
            *(f"    {' '.join(by_type[t])} - {t}" for t in order),
            "  )",
            "  (:init",
            *(f"    {f}" for f in self.init),
            "  )",
            "  (:goal (and",
            *(f"    {f}" for f in self.goal),
            "  ))",
            ")",
        ]
        return "\n".join(lines) + "\n"

    def to_sidecar(self, directory: str | Path | None = None) -> str:
        """The sidecar TOML; paths (domain, meshes) relative to `directory` (absolute if None)."""
        g = self.goal_scene
        rel = functools.partial(_relative, directory=directory)
        out = [
            f"# {g.name}: grounded from perception; [perceived.*] are the perceived poses, [object.*] the",
            "# poses the pose symbols imply (slot poses), in the frame named below.",
            f'frame = "{self.frame}"',
            f'domain = "{rel(g.domain)}"',
            "",
        ]
        for name, geom in g.geometries.items():
            out += [f"[geometry.{name}]", _geometry_line(geom, rel)]
        symbol_of = _geom_facts(self.init)
        for o in self.world.objects:
            out += [f"[object.{o.name}]", f'geometry = "{symbol_of.get(o.name, "")}"', *_pose_lines(o.T_world_object)]
            if g.model_of(o.name) != o.name:
                out.append(f'model = "{g.model_of(o.name)}"')
        for q, T in [*g.poses.items(), *self.new_poses.items()]:
            out += [f"[pose.{q}]", *_pose_lines(T)]
            if q in g.slot_sizes:
                out.append(f"size = [{g.slot_sizes[q][0]:.6f}, {g.slot_sizes[q][1]:.6f}]")
        for name, T in self.perceived.items():
            out += [f"[perceived.{name}]", *_pose_lines(T)]
        return "\n".join(out) + "\n"

    def write(self, directory: str | Path, stem: str = "problem", extra=()) -> tuple[Path, Path]:
        """Write `<directory>/<stem>.pddl` and its sidecar, with `extra` (path, writer) files of the
        same result (`fileio.atomic_write_all`: all or none); returns both paths."""
        from goalscene.domain.fileio import atomic_write_all

        pddl, sidecar = self.paths(directory, stem)
        texts = self.to_sidecar(Path(directory)), self.to_pddl()
        atomic_write_all(
            [(sidecar, lambda p: p.write_text(texts[0])), (pddl, lambda p: p.write_text(texts[1])), *extra]
        )
        return pddl, sidecar

    @staticmethod
    def paths(directory: str | Path, stem: str = "problem") -> tuple[Path, Path]:
        """The (problem, sidecar) paths `write` writes."""
        return Path(directory) / f"{stem}.pddl", Path(directory) / f"{stem}{SIDECAR_SUFFIX}"

    def plan(self, engine: str | None = None, timeout: float | None = None):
        """Plan this problem in memory; returns the planner's PlanResult. Where the planner takes
        problem text (`planner.planning.PDDLSource`) no file is written; otherwise the files live
        in a private temporary directory, removed after."""
        from goalscene.planner import plan_problem

        kwargs: dict = {}
        if engine is not None:
            kwargs["engine"] = engine
        if timeout is not None:
            kwargs["timeout"] = timeout
        try:
            from goalscene.planner.planning import PDDLSource
        except ImportError:
            with tempfile.TemporaryDirectory(prefix="goalscene-ground-") as tmp:
                pddl, _ = self.write(tmp)
                return plan_problem(pddl, self.goal_scene.domain, **kwargs)
        source = PDDLSource(self.to_pddl(), f"<grounded {self.goal_scene.name}>")
        return plan_problem(source, self.goal_scene.domain, **kwargs)


@functools.lru_cache(maxsize=32)
def _problem_objects_cached(path: str, mtime_ns: int) -> tuple[tuple[str, str], ...]:
    return tuple(read_problem_text(Path(path)).objects.items())


def problem_objects(path: Path) -> tuple[tuple[str, str], ...]:
    """(name, type) of every object the problem file declares (read once per file version)."""
    return _problem_objects_cached(str(path), Path(path).stat().st_mtime_ns)


def _domain_name(domain: Path) -> str:
    m = re.search(r"\(\s*domain\s+([^\s()]+)\s*\)", read_text(domain), flags=re.IGNORECASE)
    return m.group(1).lower() if m else "tabletop"


def _geom_facts(init: tuple[Fact, ...]) -> dict[str, str]:
    return {f.args[0]: f.args[1] for f in init if f.predicate == "geom"}


def _relative(path: Path, directory: str | Path | None) -> str:
    if directory is None:
        return str(Path(path).resolve())
    return Path(os.path.relpath(Path(path).resolve(), Path(directory).resolve())).as_posix()


def _geometry_line(geom: Geometry, rel) -> str:
    s = [f"{v:.6f}" for v in geom.size]
    if geom.kind is ShapeKind.MESH:
        return f'mesh = "{rel(geom.mesh)}"'
    if geom.kind is ShapeKind.OPEN_BOX:
        return f"open_box = {{ outer = [{', '.join(s[:3])}], wall = {s[3]} }}"
    if geom.kind is ShapeKind.OPEN_CYLINDER:
        return f"open_cylinder = {{ radius = {s[0]}, height = {s[1]}, wall = {s[2]} }}"
    return f"{geom.kind.value} = [{', '.join(s)}]"


def rpy_of(T: Pose) -> tuple[float, float, float]:
    """Fixed-axis roll, pitch, yaw [rad] of T's rotation, R = Rz Ry Rx (the sidecar's convention)."""
    R = T.rotation
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    if abs(R[2, 0]) < 1 - 1e-9:
        return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])
    return math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0  # gimbal lock: yaw folded into roll


def _pose_lines(T: Pose) -> list[str]:
    x, y, z = T.translation
    r, p, w = rpy_of(T)
    return [f"xyz = [{x:.9f}, {y:.9f}, {z:.9f}]", f"rpy = [{r:.9f}, {p:.9f}, {w:.9f}]"]
