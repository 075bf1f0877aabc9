"""The first feasible grasp of a ranking: reachable, collision-free at grasp and pre-grasp, and a
straight approach between them.

Candidates are tried in rank order. Each goes through, cheapest first:

1. **reach**: a necessary condition from the arm's geometry alone (no IK): the wrist-flex joint,
   which sits a fixed distance behind the tool centre along the approach, must be within the
   upper arm plus forearm length of some shoulder-lift position (a circle about the pan axis,
   raised by the torso's travel), at the grasp and at the pre-grasp;
2. **the gripper alone**: its palm and pads, swept from the pre-grasp to the grasp, against every
   object but the target (FCL, no IK): the cheap test of most cluttered candidates;
3. **pre-grasp**: a collision-checked IK solution for the gripper `standoff` back along the
   approach, the gripper open at the approach opening, the robot against the table and every
   present object, the target included;
4. **approach**: the straight line from the pre-grasp to the grasp in IK steps of at most
   `approach_step` (no joint jumping more than `max_joint_jump` in a step), every state
   collision-checked with only the fingers allowed to touch the target; its last state is the
   grasp configuration.

A caller may skip ranks (`skip`: candidates that failed later, on the robot) and add its own test
(`check`, after the gripper-alone test and before any IK of the robot: the plan-and-execute loop
asks there whether the object, held so, can be put where its next action puts it).

A candidate that fails says why (`Rejection`): out of reach, no IK, which robot part hits which
object, or the caller's reason. When none passes, GraspError names the object and the most common
reason.
"""

from __future__ import annotations

import functools
from collections import Counter
from collections.abc import Callable, Collection
from dataclasses import dataclass

import numpy as np

from goalscene.domain.errors import GraspError, MotionError
from goalscene.domain.types import Grasp, Pose, Scene
from goalscene.execution.collision import CollisionChecker
from goalscene.execution.fetch import GRIPPER_FRAME, READY, FetchModel
from goalscene.grasping.gripper import FINGER_LINKS, GripperSpec, swept_boxes
from goalscene.grasping.ranking import GraspRanking


@dataclass(frozen=True)
class FeasibilityParams:
    """`standoff` [m]: the pre-grasp's distance back along the approach; `approach_step` [m]: the
    straight approach's IK step; `ik_restarts`: random restarts after the seeded first try of
    the pre-grasp IK; `max_candidates`: how many ranked candidates are tried at most."""

    standoff: float = 0.10
    approach_step: float = 0.01
    max_joint_jump: float = 0.2
    ik_restarts: int = 6
    max_candidates: int = 60


@dataclass(frozen=True)
class Rejection:
    """Why candidate `rank` (0-based) was not taken: `kind` is 'reach', 'ik', 'collision' or
    'check' (the caller's `check`); `obstacle` the object a collision was with ('' otherwise);
    `reason` one line for people."""

    rank: int
    kind: str
    reason: str
    obstacle: str = ""

    @property
    def summary(self) -> str:
        if self.kind == "check":
            return self.reason
        return {"reach": "out of the arm's reach", "ik": "no IK solution"}.get(
            self.kind, f"collides with {self.obstacle}"
        )


@dataclass(frozen=True, eq=False)
class FeasibleGrasp:
    """The chosen grasp: the ranking's candidate `rank` (0-based), its base-frame poses, the arm
    configurations (8,) at pre-grasp and grasp, the straight approach between them (N, 8)
    (pre-grasp first, grasp last), the gripper `opening` [m] to approach with, and why every
    higher-ranked candidate was rejected."""

    grasp: Grasp
    rank: int
    T_base_gripper: Pose
    T_base_pregrasp: Pose
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    approach_path: np.ndarray
    opening: float
    rejected: tuple[Rejection, ...]


@dataclass(frozen=True)
class _ArmReach:
    """The numbers of the reach test, from the model's joint placements [m]."""

    wrist_back: float  # tool centre -> wrist-flex joint, along -x of the gripper
    arm: float  # shoulder-lift -> wrist-flex, stretched
    arm_folded: float  # shoulder-lift -> wrist-flex with the elbow at its limit
    pan_xy: np.ndarray  # (2,) the shoulder-pan axis in the base frame
    shoulder_radius: float  # the shoulder-lift joint's distance from the pan axis
    z_lo: float  # the shoulder-lift joint's height range over the torso's travel
    z_hi: float


@functools.lru_cache(maxsize=4)
def _arm_reach(fetch: FetchModel) -> _ArmReach:
    m = fetch.model

    def t(name: str) -> float:
        return float(np.linalg.norm(m.jointPlacements[m.getJointId(name)].translation))

    def xyz(name: str) -> np.ndarray:
        return np.array(m.jointPlacements[m.getJointId(name)].translation)

    torso, pan, lift = xyz("torso_lift_joint"), xyz("shoulder_pan_joint"), xyz("shoulder_lift_joint")
    upper = t("upperarm_roll_joint") + t("elbow_flex_joint")  # shoulder-lift -> elbow-flex
    fore = t("forearm_roll_joint") + t("wrist_flex_joint")  # elbow-flex -> wrist-flex
    elbow = float(m.upperPositionLimit[m.joints[m.getJointId("elbow_flex_joint")].idx_q])
    folded = float(np.sqrt(upper**2 + fore**2 + 2 * upper * fore * np.cos(elbow)))  # law of cosines
    frame = m.frames[fetch.frame_id(GRIPPER_FRAME)]
    wrist_back = t("wrist_roll_joint") + float(np.linalg.norm(frame.placement.translation))
    z0 = float(torso[2] + pan[2] + lift[2])
    return _ArmReach(
        wrist_back,
        upper + fore,
        folded,
        (torso + pan)[:2],
        float(np.linalg.norm(lift[:2])),
        z0 + float(fetch.lower[0]),
        z0 + float(fetch.upper[0]),
    )


def within_reach(fetch: FetchModel, T_base_gripper: np.ndarray, margin: float = 0.005) -> np.ndarray:
    """(B,) a necessary condition for gripper poses (B, 4, 4) to have an IK solution: the wrist-flex
    joint within the stretched arm (+ `margin` [m]) of the nearest point of the shoulder-lift
    joint's reachable set (a circle about the pan axis swept over the torso's travel), and no
    closer than the arm folded at the elbow's limit (- `margin`) to its farthest point."""
    r = _arm_reach(fetch)
    T = np.asarray(T_base_gripper, dtype=float).reshape(-1, 4, 4)
    w = T[:, :3, 3] - r.wrist_back * T[:, :3, 0]
    rho = np.linalg.norm(w[:, :2] - r.pan_xy, axis=1)
    dz_near = np.maximum(0.0, np.maximum(r.z_lo - w[:, 2], w[:, 2] - r.z_hi))
    dz_far = np.maximum(np.abs(w[:, 2] - r.z_lo), np.abs(w[:, 2] - r.z_hi))
    near = np.hypot(rho - r.shoulder_radius, dz_near)
    far = np.hypot(rho + r.shoulder_radius, dz_far)
    return (near <= r.arm + margin) & (far >= r.arm_folded - margin)


def pregrasp(T_base_gripper: np.ndarray, standoff: float) -> np.ndarray:
    """Pre-grasp poses (..., 4, 4): the grasps (..., 4, 4) moved `standoff` [m] back along their
    approach (x)."""
    T = np.array(T_base_gripper, dtype=float)
    T[..., :3, 3] -= standoff * T[..., :3, 0]
    return T


def world_checker(scene: Scene, T_world_base: Pose | None = None) -> CollisionChecker:
    """A collision checker of the robot against every object of `scene` (world frame)."""
    return CollisionChecker(scene=scene, T_world_base=T_world_base)


def first_feasible(
    ranking: GraspRanking,
    checker: CollisionChecker,
    rng: np.random.Generator,
    *,
    params: FeasibilityParams | None = None,
    gripper: GripperSpec | None = None,
    q_seed: np.ndarray | None = None,
    skip: Collection[int] = (),
    check: Callable[[int], str] | None = None,
) -> FeasibleGrasp:
    """The first candidate of `ranking` (in rank order) that passes the checks of the module
    docstring in `checker`'s world, which must hold the target as an obstacle (it is allowed to
    touch the fingers only during the approach). `q_seed` (8,): where IK starts first (default the
    raised-arm hub READY[0]). The ranks in `skip` are not tried (nor listed as rejected);
    `check(rank)`, if given, returns why a candidate that passed the gripper-alone test cannot
    serve ('' if it can). Raises GraspError naming the object and the most common reason."""
    params = params or FeasibilityParams()
    gripper = gripper or GripperSpec()
    target = ranking.object
    if target not in checker.object_names:
        raise GraspError(f"the collision world has no object {target!r} to grasp")
    seed = np.asarray(READY[0] if q_seed is None else q_seed, dtype=float)
    rest = checker.q_rest.copy()
    fingers = tuple(f for f in FINGER_LINKS if not checker.is_allowed(f, target))  # allowed here, then undone
    rejected: list[Rejection] = []
    skipped = 0
    reach_ok = within_reach(checker.fetch, ranking.T_base_gripper) & within_reach(
        checker.fetch, pregrasp(ranking.T_base_gripper, params.standoff)
    )
    try:
        for k in range(min(len(ranking), params.max_candidates)):
            if k in skip:
                skipped += 1
                continue
            if not reach_ok[k]:
                rejected.append(Rejection(k, "reach", "the wrist cannot get there (workspace bound)"))
                continue
            opening = float(gripper.opening(ranking.widths[k]))
            blocked = _gripper_blocked(checker, ranking, k, opening, params.standoff)
            if blocked:
                rejected.append(Rejection(k, "collision", f"the gripper's approach hits {blocked}", blocked))
                continue
            why = check(k) if check is not None else ""
            if why:
                rejected.append(Rejection(k, "check", why))
                continue
            checker.set_rest(
                checker.fetch.configuration(checker.q_rest[checker.fetch.arm_idx], _head(checker), opening)
            )
            result = _try(ranking, k, checker, rng, params, seed, fingers)
            if isinstance(result, Rejection):
                rejected.append(result)
                continue
            q_pre, path = result
            T_bg = Pose(ranking.T_base_gripper[k])
            return FeasibleGrasp(
                ranking.grasp(k),
                k,
                T_bg,
                Pose(pregrasp(T_bg.matrix, params.standoff)),
                q_pre,
                path[-1].copy(),
                path,
                opening,
                tuple(rejected),
            )
    finally:
        checker.set_rest(rest)
    raise GraspError(_failure_message(target, rejected, len(ranking), skipped))


def _gripper_blocked(checker: CollisionChecker, ranking: GraspRanking, k: int, opening: float, standoff: float) -> str:
    """The first object (not the target) that the gripper alone touches while it moves straight
    from the pre-grasp to candidate k's grasp, '' if none: a test without IK."""
    T = ranking.T_base_gripper[k]
    boxes = [(b.half, T @ b.T_gripper_box) for b in swept_boxes(opening, standoff)]
    hit = checker.boxes_hit(boxes, skip=(ranking.object,))
    return hit[0] if hit else ""


def _head(checker: CollisionChecker) -> tuple[float, float]:
    q = checker.q_rest[checker.fetch.head_idx]
    return float(q[0]), float(q[1])


def _try(ranking: GraspRanking, k: int, checker: CollisionChecker, rng, params: FeasibilityParams, seed, fingers):
    """(q_pregrasp, approach path) for candidate k, or the Rejection saying why not. `fingers`: the
    finger links to allow on the target for the approach (and disallow again after)."""
    target = ranking.object
    kin = checker.kinematics
    T_grasp = ranking.T_base_gripper[k]
    T_pre = pregrasp(T_grasp, params.standoff)
    hits: Counter[tuple[str, str]] = Counter()

    def accept(q) -> bool:
        pairs = checker.colliding_pairs(q)
        hits.update(pairs[:1])
        return not pairs

    try:
        q_pre = kin.solve_ik(Pose(T_pre), rng, q_seed=seed, restarts=params.ik_restarts, accept=accept)
    except MotionError:
        if hits:
            (part, obj), _ = hits.most_common(1)[0]
            return Rejection(k, "collision", f"pre-grasp: {part} hits {obj}", obj)
        return Rejection(k, "ik", "no IK solution at the pre-grasp")
    for f in fingers:
        checker.allow(f, target)
    try:
        return q_pre, _approach(ranking, k, checker, q_pre, T_pre, T_grasp, params)
    except _Blocked as b:
        return b.rejection
    finally:
        for f in fingers:
            checker.disallow(f, target)


class _Blocked(Exception):
    def __init__(self, rejection: Rejection) -> None:
        self.rejection = rejection


def _approach(ranking, k, checker: CollisionChecker, q_pre, T_pre, T_grasp, params: FeasibilityParams) -> np.ndarray:
    """The joint path (N, 8) of the straight move T_pre -> T_grasp (same orientation), each state
    collision-checked; raises _Blocked with the reason."""
    kin = checker.kinematics
    n = max(1, int(np.ceil(params.standoff / params.approach_step)))
    no_restarts = np.random.default_rng(0)  # restarts=0: IK stays on the pre-grasp's branch
    path = [q_pre]
    for i in range(1, n + 1):
        T = np.array(T_pre)
        T[:3, 3] = T_pre[:3, 3] + (i / n) * (T_grasp[:3, 3] - T_pre[:3, 3])
        try:
            q = kin.solve_ik(Pose(T), no_restarts, q_seed=path[-1], restarts=0, max_iterations=50)
        except MotionError:
            raise _Blocked(Rejection(k, "ik", f"no IK solution {100 * i // n} % along the approach")) from None
        if np.max(np.abs(q - path[-1])) > params.max_joint_jump:
            raise _Blocked(Rejection(k, "ik", f"the approach flips the arm {100 * i // n} % along"))
        path.append(q)
    path_arr = np.array(path)
    bad = checker.all_valid(path_arr[1:])
    if bad >= 0:
        pairs = checker.colliding_pairs(path_arr[1 + bad])
        part, obj = pairs[0] if pairs else ("arm", "joint limits")
        where = "grasp" if bad == len(path_arr) - 2 else f"approach {100 * (bad + 1) // n} %"
        raise _Blocked(Rejection(k, "collision", f"{where}: {part} hits {obj}", obj))
    return path_arr


def _failure_message(target: str, rejected: list[Rejection], n: int, skipped: int = 0) -> str:
    """GraspError's line: how many of the `n` candidates were tried (and `skipped` by the caller),
    and the most common reason."""
    left_out = f", {skipped} skipped" if skipped else ""
    if not rejected and skipped:  # every candidate left was one the caller had tried before
        return f"no feasible grasp for object {target!r}: none of its {n} candidates tried{left_out}"
    if not rejected:
        return f"object {target!r} has no grasp candidate"
    (common, count), *_ = Counter(r.summary for r in rejected).most_common(1)
    # the candidates the arm could reach failed for another reason: the one to fix
    rest = ""
    for reason, k in Counter(r.summary for r in rejected if r.kind != "reach").most_common(1):
        rest = f"; of those in reach, most often {reason} ({k})" if reason != common else ""
    return (
        f"no feasible grasp for object {target!r}: {len(rejected)} of its {n} candidates tried{left_out}, "
        f"most often {common} ({count}){rest}"
    )
