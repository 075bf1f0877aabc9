"""The MuJoCo model of a goal scene's world with the Fetch in it.

Built with `mujoco.MjSpec` from a `domain.types.Scene` (world frame) and the robot's base pose:

* surfaces (a table, a shelf) are static boxes; containers are static floors and walls
  (`execution.containers.container_parts`), so objects can go in;
* a floor plane at z = 0 (not a scene object: what falls off the table lands on it);
* movable objects are free bodies — boxes, cylinders and spheres as those primitives, meshes as
  MuJoCo meshes, one per connected part (collision uses each part's convex hull, the ray caster
  their triangles);
* the Fetch comes from the project's own URDF (`execution/robot/fetch.urdf`), its links merged as
  MuJoCo merges fixed joints, placed at `T_world_base`. Its joints are driven kinematically by
  `SimFetch` (the positions follow the commanded trajectory; contacts push what the arm meets).

Geom groups: 0 the scene as the camera sees it, 1 the robot's arm and body, 2 the head, 3 the floor
and 4 the static parts' collision boxes (the camera's ray cast skips 2-4: it sits inside the head,
the estimator's support-plane fit is meant for the table, not for a floor that fills half the view,
and it sees static boxes as tiles, `_add_tiles`).
Robot geoms collide with the scene but not with each other (the motion planner checks self-collision).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from goalscene.domain.types import ObjectRole, Pose, Scene, ShapeKind
from goalscene.execution.containers import container_parts, part_owner
from goalscene.execution.fetch import ARM_WITH_TORSO, FINGERS, HEAD, URDF_PATH

TIMESTEP = 0.002  # [s]
DENSITY = 400.0  # [kg/m^3] of every movable object
FRICTION = (1.0, 0.01, 0.001)  # sliding, torsional, rolling
GRIPPER_OFFSET = 0.16645  # [m] gripper_link (the tool centre) from wrist_roll_link along x, as in the URDF
GROUP_SCENE, GROUP_ROBOT, GROUP_HEAD, GROUP_FLOOR, GROUP_STATIC = 0, 1, 2, 3, 4
TILE = 0.1  # [m] static boxes are ray cast as tiles of at most this size (see `_add_tiles`)
HEAD_LINKS = ("head_pan_link", "head_tilt_link")
ROBOT_CONTYPE, SCENE_CONTYPE = 2, 1
# stiff contacts (a few tenths of a millimetre of penetration under a block's weight; the default
# sinks objects by millimetres) with several contact points on flat faces (multi-CCD) so that
# cylinders and boxes come to rest instead of rocking
SOLREF = (0.004, 1.0)
SOLIMP = (0.99, 0.999, 0.0005, 0.5, 2.0)


@dataclass
class WorldIndex:
    """Where things are in the compiled model: qpos/qvel addresses and geom and body ids."""

    free_body: dict[str, int] = field(default_factory=dict)  # movable -> body id
    free_qpos: dict[str, int] = field(default_factory=dict)  # movable -> qpos address (7: xyz, wxyz)
    free_qvel: dict[str, int] = field(default_factory=dict)  # movable -> qvel address (6)
    geom_owner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # geom -> object index, -1 robot
    owners: tuple[str, ...] = ()  # object index -> name (scene objects)
    arm_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (8,)
    arm_qvel: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    finger_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (2,) right, left
    finger_qvel: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    head_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (2,) pan, tilt
    head_qvel: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    finger_geoms: tuple[frozenset[int], frozenset[int]] = (frozenset(), frozenset())  # right, left
    gripper_site: int = -1
    robot_geoms: frozenset[int] = frozenset()


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q


def _mesh_parts(geometry) -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices, faces) of each connected part of `geometry`'s mesh: MuJoCo collides with each
    part's convex hull, so a mesh made of convex parts (a pot with its spout and handle) keeps its
    concavities (a convex decomposition by connected components)."""
    from goalscene.domain.shapes import geometry_mesh, is_container

    if is_container(geometry):
        from goalscene.domain.errors import SceneFormatError

        raise SceneFormatError(f"an open container ({geometry.kind.value}) is simulated only as a container's parts")
    mesh = geometry_mesh(geometry)
    mesh.merge_vertices()  # a mesh file's triangles come unshared: join them into its parts
    parts = [p for p in mesh.split(only_watertight=False) if len(p.faces) >= 4] or [mesh]
    return [(np.asarray(p.vertices, dtype=float), np.asarray(p.faces, dtype=int)) for p in parts]


def _add_shape(spec, body, name: str, geometry, T_body_geom: Pose, group: int, density: float | None):
    """One geom of `geometry` on `body` at `T_body_geom`."""
    import mujoco

    kw = dict(
        name=name,
        pos=T_body_geom.translation,
        quat=_quat_wxyz(T_body_geom.rotation),
        group=group,
        contype=SCENE_CONTYPE,
        conaffinity=SCENE_CONTYPE | ROBOT_CONTYPE,
        friction=FRICTION,
        condim=4,
    )
    if density is not None:
        kw["density"] = density
    kind, size = geometry.kind, geometry.size
    if kind is ShapeKind.BOX:
        return body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=np.array(size) / 2, **kw)
    if kind is ShapeKind.CYLINDER:
        return body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[size[0], size[1] / 2, 0], **kw)
    if kind is ShapeKind.SPHERE:
        return body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[size[0], 0, 0], **kw)
    for k, (verts, faces) in enumerate(_mesh_parts(geometry)):
        spec.add_mesh(name=f"{name}-mesh{k}", uservert=verts.ravel().tolist(), userface=faces.ravel().tolist())
        kw["name"] = name if k == 0 else f"{name}/part{k}"
        geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{name}-mesh{k}", **kw)
    return geom


def _add_tiles(spec, part) -> None:
    """The camera's copy of a static box: tiles of at most TILE a side that do not collide.

    `mj_multiRay` culls geoms by the angular box of their bounding box's corners, seen from the
    ray origin; for a box as large as a table and as near as the head camera that box is too small
    (the table's front edge is steeper than its corners) and rays through the gap miss the box.
    Small tiles keep the culling exact enough; the physics uses the one box (group GROUP_STATIC)."""
    import itertools

    import mujoco

    size = np.array(part.geometry.size)
    n = np.maximum(1, np.ceil(size / TILE)).astype(int)
    step = size / n
    for k, (i, j, m) in enumerate(itertools.product(*(range(c) for c in n))):
        centre = -size / 2 + step * (np.array([i, j, m]) + 0.5)
        T = part.T_world_object @ Pose.from_xyz_rpy(centre)
        spec.worldbody.add_geom(
            name=f"{part.name}/tile{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=step / 2,
            pos=T.translation,
            quat=_quat_wxyz(T.rotation),
            group=GROUP_SCENE,
            contype=0,
            conaffinity=0,
        )


def _robot_spec(T_world_base: Pose):
    """A spec holding the Fetch URDF with its base at `T_world_base`; the scene is added to it."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(URDF_PATH))
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_TRUE
    spec.compiler.discardvisual = False  # keep the camera's non-colliding tiles (the URDF has no visuals)
    for g in spec.geoms:
        g.group = GROUP_HEAD if g.parent.name in HEAD_LINKS else GROUP_ROBOT
        g.contype, g.conaffinity = ROBOT_CONTYPE, SCENE_CONTYPE
        g.friction = FRICTION
        g.condim = 4
    for b in spec.bodies:
        if b.name != "world":
            b.gravcomp = 1.0
    spec.body("wrist_roll_link").add_site(name="gripper", pos=[GRIPPER_OFFSET, 0.0, 0.0])
    # the URDF's root (base_link) is MuJoCo's world: move its geoms and its one child body to the base pose
    for element in [*spec.worldbody.geoms, *spec.worldbody.bodies]:
        T = T_world_base @ Pose.from_rt(_rotation(element.quat), element.pos)
        element.pos, element.quat = T.translation, _quat_wxyz(T.rotation)
    return spec


def _rotation(quat_wxyz) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    w, x, y, z = quat_wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def build_model(scene: Scene, T_world_base: Pose | None = None, timestep: float = TIMESTEP):
    """The compiled `mujoco.MjModel` of `scene` with the Fetch at `T_world_base`, and its `WorldIndex`."""
    import mujoco

    spec = _robot_spec(T_world_base if T_world_base is not None else Pose.identity())
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_MULTICCD
    owners = scene.names
    # the floor under everything (z = 0): what falls off the table lands there
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[5.0, 5.0, 0.1],
        group=GROUP_FLOOR,
        contype=SCENE_CONTYPE,
        conaffinity=SCENE_CONTYPE,
        friction=FRICTION,
    )
    for obj in scene.objects:
        if obj.role is ObjectRole.MOVABLE:
            body = spec.worldbody.add_body(name=obj.name, pos=obj.T_world_object.translation)
            body.quat = _quat_wxyz(obj.T_world_object.rotation)
            body.add_freejoint(name=f"{obj.name}-free")
            _add_shape(spec, body, obj.name, obj.geometry, Pose.identity(), GROUP_SCENE, DENSITY)
        else:
            for part in container_parts(obj):
                if part.geometry.kind is ShapeKind.BOX:
                    _add_shape(spec, spec.worldbody, part.name, part.geometry, part.T_world_object, GROUP_STATIC, None)
                    _add_tiles(spec, part)
                else:
                    _add_shape(spec, spec.worldbody, part.name, part.geometry, part.T_world_object, GROUP_SCENE, None)
    for g in spec.geoms:
        g.solref, g.solimp = SOLREF, SOLIMP
    model = spec.compile()
    return model, _index(model, owners)


def _index(model, owners: tuple[str, ...]) -> WorldIndex:
    import mujoco

    def joint_addr(names):
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        return np.array([model.jnt_qposadr[i] for i in ids]), np.array([model.jnt_dofadr[i] for i in ids])

    idx = WorldIndex(owners=owners)
    idx.arm_qpos, idx.arm_qvel = joint_addr(ARM_WITH_TORSO)
    idx.finger_qpos, idx.finger_qvel = joint_addr(FINGERS)
    idx.head_qpos, idx.head_qvel = joint_addr(HEAD)
    owner = np.full(model.ngeom, -1, dtype=int)
    robot = set()
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        base = part_owner(name)
        if base in owners:
            owner[g] = owners.index(base)
        else:
            robot.add(g)
    idx.geom_owner = owner
    idx.robot_geoms = frozenset(robot)
    fingers = []
    for link in ("r_gripper_finger_link", "l_gripper_finger_link"):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
        fingers.append(frozenset(int(g) for g in np.flatnonzero(model.geom_bodyid == b)))
    idx.finger_geoms = (fingers[0], fingers[1])
    idx.gripper_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "gripper")
    for name in owners:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if b >= 0 and model.body_jntnum[b] == 1:
            j = model.body_jntadr[b]
            idx.free_body[name] = int(b)
            idx.free_qpos[name] = int(model.jnt_qposadr[j])
            idx.free_qvel[name] = int(model.jnt_dofadr[j])
    return idx
