"""The small vocabulary of frozen data types that every stage passes along.

Stages hand each other only these (and NumPy arrays), never a framework object: a Unified Planning
problem, an open3d cloud or a Pinocchio model stays inside the stage that made it.

Conventions: transforms are named by their frames, `T_a_b` maps coordinates in frame b to frame a
(4x4 homogeneous, metres); angles in radians.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from goalscene.domain.errors import quoted


def _frozen_array(a, shape: tuple[int | None, ...] | None = None, dtype=np.float64) -> np.ndarray:
    try:
        arr = np.array(a, dtype=dtype, copy=True)
    except (TypeError, ValueError):
        what = f"an array of shape {shape}" if shape is not None else "an array"
        raise ValueError(f"expected {what} of numbers, got {quoted(a)}") from None
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape)):
            raise ValueError(f"expected an array of shape {shape}, got one of shape {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid transform T_parent_child: `matrix` (4, 4), rotation and translation [m].

    The matrix must be finite, its last row [0, 0, 0, 1] and its rotation a proper one: R^T R
    within `ROTATION_TOLERANCE` of the identity (elementwise) and det R > 0; else ValueError.
    """

    matrix: np.ndarray

    ROTATION_TOLERANCE: ClassVar[float] = 1e-2

    def __post_init__(self) -> None:
        m = _frozen_array(self.matrix, (4, 4))
        if not np.all(np.isfinite(m)):
            raise ValueError("a pose matrix must be finite (it holds NaN or infinity)")
        if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
            raise ValueError("the last row of a pose matrix must be [0, 0, 0, 1]")
        R = m[:3, :3]
        with np.errstate(all="ignore"):  # a huge entry overflows to inf, which fails the check below
            off = float(np.abs(R.T @ R - np.eye(3)).max())
            det = float(np.linalg.det(R))
        if not off <= self.ROTATION_TOLERANCE or not det > 0:
            raise ValueError(
                f"the rotation of a pose matrix must be orthonormal with det +1 (|R^T R - I| = {off:.3g}, det = {det:.3g})"
            )
        object.__setattr__(self, "matrix", m)

    @classmethod
    def identity(cls) -> Pose:
        return cls(np.eye(4))

    @classmethod
    def from_rt(cls, rotation: np.ndarray, translation) -> Pose:
        m = np.eye(4)
        m[:3, :3] = rotation
        m[:3, 3] = translation
        return cls(m)

    @classmethod
    def from_xyz_rpy(cls, xyz, rpy=(0.0, 0.0, 0.0)) -> Pose:
        """Fixed-axis roll-pitch-yaw, R = Rz(yaw) Ry(pitch) Rx(roll), as in URDF."""
        r, p, y = rpy
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        rot = np.array(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ]
        )
        return cls.from_rt(rot, xyz)

    @property
    def rotation(self) -> np.ndarray:
        return self.matrix[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        return self.matrix[:3, 3]

    def inverse(self) -> Pose:
        rt = self.rotation.T
        return Pose.from_rt(rt, -rt @ self.translation)

    def __matmul__(self, other: Pose) -> Pose:
        return Pose(self.matrix @ other.matrix)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map points (N, 3) from the child frame to the parent frame."""
        return np.asarray(points) @ self.rotation.T + self.translation

    def isclose(self, other: Pose, atol: float = 1e-9) -> bool:
        return bool(np.allclose(self.matrix, other.matrix, atol=atol))

    def to_list(self) -> list[list[float]]:
        return self.matrix.tolist()


class ShapeKind(str, enum.Enum):
    MESH = "mesh"
    BOX = "box"
    CYLINDER = "cylinder"
    SPHERE = "sphere"
    OPEN_BOX = "open_box"  # a container: box walls and floor of one thickness, open at +z
    OPEN_CYLINDER = "open_cylinder"  # a container: a cylindrical wall and floor, open at +z


@dataclass(frozen=True)
class Geometry:
    """An object's shape in its own model frame [m].

    box: `size` = (x, y, z) full extents, centred; cylinder: `size` = (radius, height), axis z,
    centred; sphere: `size` = (radius,); mesh: `mesh` is a path to a mesh file in metres.
    Containers, open at +z, centred on their outer bounding box: open_box: `size` = (x, y, z,
    wall), outer extents and the thickness of the walls and the floor; open_cylinder: `size` =
    (radius, height, wall). Their triangle meshes: `goalscene.domain.shapes.geometry_mesh`.
    """

    kind: ShapeKind
    size: tuple[float, ...] = ()
    mesh: Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", ShapeKind(self.kind))
        object.__setattr__(self, "size", tuple(float(s) for s in self.size))
        need = {
            ShapeKind.BOX: 3,
            ShapeKind.CYLINDER: 2,
            ShapeKind.SPHERE: 1,
            ShapeKind.MESH: 0,
            ShapeKind.OPEN_BOX: 4,
            ShapeKind.OPEN_CYLINDER: 3,
        }
        if len(self.size) != need[self.kind]:
            raise ValueError(f"a {self.kind.value} needs {need[self.kind]} size values, got {len(self.size)}")
        if any(s <= 0 for s in self.size):
            raise ValueError(f"{self.kind.value} sizes must be positive, got {self.size}")
        if self.kind is ShapeKind.OPEN_BOX and not 2 * self.size[3] < min(self.size[:3]):
            raise ValueError(f"an open_box's wall must be under half its smallest extent, got {self.size}")
        if self.kind is ShapeKind.OPEN_CYLINDER and not self.size[2] < min(self.size[0], self.size[1] / 2):
            raise ValueError(f"an open_cylinder's wall must be under its radius and half its height, got {self.size}")
        if (self.kind is ShapeKind.MESH) != (self.mesh is not None):
            raise ValueError("a mesh geometry needs a mesh path, and only a mesh geometry has one")
        if self.mesh is not None:
            object.__setattr__(self, "mesh", Path(self.mesh))


class ObjectRole(str, enum.Enum):
    """The PDDL type an object is declared with."""

    MOVABLE = "movable"
    SURFACE = "surface"
    CONTAINER = "container"


@dataclass(frozen=True)
class SceneObject:
    """One object of a scene: its name (the PDDL object), role, shape and pose in the world."""

    name: str
    role: ObjectRole
    geometry: Geometry
    T_world_object: Pose


@dataclass(frozen=True)
class Scene:
    """A whole world: every object with its pose. The support surfaces are objects too."""

    objects: tuple[SceneObject, ...]

    def __post_init__(self) -> None:
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate object names in a scene: {sorted(names)}")

    def get(self, name: str) -> SceneObject:
        for o in self.objects:
            if o.name == name:
                return o
        from goalscene.domain.errors import UnknownObjectError, choices_message

        raise UnknownObjectError(choices_message("object", name, [o.name for o in self.objects]))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)


# --- perception -------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CameraIntrinsics:
    """A pinhole camera [pixels]; image `width` x `height`."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def scaled(self, factor: float) -> CameraIntrinsics:
        """The same camera at `factor` times the resolution (pixel centres kept consistent)."""
        return CameraIntrinsics(
            self.fx * factor,
            self.fy * factor,
            (self.cx + 0.5) * factor - 0.5,
            (self.cy + 0.5) * factor - 0.5,
            int(round(self.width * factor)),
            int(round(self.height * factor)),
        )


@dataclass(frozen=True, eq=False)
class ObjectEstimate:
    """The estimated pose of one object, with its spread over the particle set."""

    name: str
    T_camera_object: Pose
    T_world_object: Pose
    spread_translation: float  # [m] standard deviation of the position over the particles
    spread_rotation: float  # [rad] mean angular distance of the particles' rotations to the estimate


@dataclass(frozen=True, eq=False)
class SceneEstimate:
    """What a perception plugin returns: every expected object's pose, and how it got there."""

    objects: tuple[ObjectEstimate, ...]
    T_world_camera: Pose
    score: float  # the best particle's log-likelihood
    trace: tuple[float, ...] = ()  # the best log-likelihood per iteration
    estimator: str = ""

    def get(self, name: str) -> ObjectEstimate:
        for o in self.objects:
            if o.name == name:
                return o
        from goalscene.domain.errors import UnknownObjectError, choices_message

        raise UnknownObjectError(choices_message("object", name, [o.name for o in self.objects]))


# --- planning ---------------------------------------------------------------------------------


class PlanStatus(str, enum.Enum):
    SOLVED = "solved"
    UNSOLVABLE = "unsolvable"
    TIMEOUT = "timeout"
    REJECTED = "rejected"  # the engine cannot read the domain or problem, or does not support what it uses
    ERROR = "error"


@dataclass(frozen=True)
class Action:
    """A ground action: `(name arg ...)`."""

    name: str
    args: tuple[str, ...]

    def __str__(self) -> str:
        return "(" + " ".join((self.name, *self.args)) + ")"


@dataclass(frozen=True)
class Plan:
    actions: tuple[Action, ...]

    def __len__(self) -> int:
        return len(self.actions)

    def to_text(self) -> str:
        """The IPC / VAL plan-file format: one `(action arg ...)` a line."""
        return "".join(f"{a}\n" for a in self.actions)


@dataclass(frozen=True)
class PlanResult:
    """A planner's answer. `plan` is set only when `status` is SOLVED (and then it was validated)."""

    status: PlanStatus
    plan: Plan | None
    engine: str
    solve_time: float  # [s] wall time inside the engine
    total_time: float  # [s] including parsing, grounding and validation
    message: str = ""


# --- grasping and motion ----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Grasp:
    """A candidate grasp of `object`: the gripper (tool-centre) frame relative to the object."""

    object: str
    T_object_gripper: Pose
    score: float
    width: float  # [m] gripper opening needed
    terms: tuple[float, ...] = ()  # the score's parts (the seed's S_dsupp, S_dobj, S_H)


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A timed joint path: `positions` (N, n) [m or rad] at `times` (N,) [s] for `joint_names`,
    with `velocities` (N, n) [m/s or rad/s] at the same samples (empty (0,) when not given).

    `to_ros` / `from_ros` convert to and from a dict in the shape of a ROS 2
    `trajectory_msgs/msg/JointTrajectory` (JSON-ready; times to the nanosecond)."""

    joint_names: tuple[str, ...]
    positions: np.ndarray
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    velocities: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        pos = _frozen_array(self.positions, (None, len(self.joint_names)))
        object.__setattr__(self, "positions", pos)
        times = _frozen_array(self.times, (None,))
        if times.size and times.size != pos.shape[0]:
            raise ValueError(f"{times.size} times for {pos.shape[0]} waypoints")
        if times.size and np.any(np.diff(times) < 0):
            raise ValueError("trajectory times must not decrease")
        object.__setattr__(self, "times", times)
        vel = np.asarray(self.velocities, dtype=float)
        vel = _frozen_array(np.zeros(0) if vel.size == 0 else vel, (0,) if vel.size == 0 else pos.shape)
        if not np.all(np.isfinite(vel)):
            raise ValueError("trajectory velocities must be finite")
        object.__setattr__(self, "velocities", vel)

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if self.times.size else 0.0

    def to_ros(self) -> dict:
        """A ROS 2 `trajectory_msgs/msg/JointTrajectory` as a dict: `header` (zero stamp, empty
        frame), `joint_names`, `points` with `positions`, `velocities` (empty when not given),
        empty `accelerations` and `effort`, and `time_from_start` as {sec, nanosec}.
        ValueError for an untimed trajectory."""
        if self.times.size != self.positions.shape[0]:
            raise ValueError("only a timed trajectory can be exported (no times)")
        points = []
        for k, (q, t) in enumerate(zip(self.positions, self.times)):
            ns = int(round(float(t) * 1e9))
            points.append(
                {
                    "positions": q.tolist(),
                    "velocities": self.velocities[k].tolist() if self.velocities.size else [],
                    "accelerations": [],
                    "effort": [],
                    "time_from_start": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
                }
            )
        header = {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
        return {"header": header, "joint_names": list(self.joint_names), "points": points}

    @classmethod
    def from_ros(cls, msg: dict) -> JointTrajectory:
        """The trajectory of a `to_ros`-shaped dict (a parsed ROS 2 JointTrajectory message);
        ValueError naming what is missing or malformed."""
        try:
            names = tuple(str(n) for n in msg["joint_names"])
            points = list(msg["points"])
            positions = [p["positions"] for p in points]
            times = [int(p["time_from_start"]["sec"]) + 1e-9 * int(p["time_from_start"]["nanosec"]) for p in points]
            velocities = [p.get("velocities", []) for p in points]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"not a JointTrajectory message: missing or malformed {exc}") from exc
        if any(len(v) != len(names) for v in velocities):
            if any(len(v) for v in velocities):
                raise ValueError("JointTrajectory points must all have velocities for every joint, or none")
            velocities = []
        return cls(
            names, np.array(positions, dtype=float).reshape(-1, len(names)), np.array(times), np.array(velocities)
        )
