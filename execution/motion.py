"""Collision-free arm_with_torso motions: OMPL joint-space planning and straight Cartesian moves.

A motion may start wherever the arm is (after a lift, at a pre-place pose, holding an object: see
`CollisionChecker.attach`). A plan tries routes of straight lines before searching: the cheapest
route from start to goal through fixed hub configurations (`DEFAULT_HUBS`: `execution.fetch.READY`
for moves out of the tuck, `LOOP_HUBS` for the loop's moves above the table), found lazily
(`execution.roadmap`: the straight line first, then one or more hubs, only the edges of the
cheapest candidate checked); when none is free, the gripper lifted straight up from either end
(out of a bin, off a stack) joins the hubs. The OMPL search, if still needed, runs between the
cheapest hubs each end reaches, and its path is shortcut by the same lazy route over its own
waypoints (the OMPL simplifier cost more than the search itself here). Most table-top queries are a few straight-line checks (see
bench/NOTES.md, "Arm motions" and "Motions for the loop (issue 14)").

Every path is re-validated densely before it is returned — joint limits and collisions at states
no more than 1 degree of any joint and 1 cm of travel of any robot point (the held object included)
apart, the states between the path's ends against scene primitives grown by 5 mm (the checker's
padding), so that the motion between two states cannot touch the scene either (a route's edges
are checked exactly so, which makes a route valid by construction) — and then
time-parameterised (`execution.timing`). A path that fails the re-check is never
returned: the planner tries again with a finer OMPL check resolution, and raises MotionError when
its time is up. `validate` judges the motion, not its sampling: a timed trajectory's positions pass
exactly when the path they were timed from does (`corners`). A route's start and goal only need to
be collision-free, but the states next to them are checked padded: an end less than 5 mm from the
scene can only be left by a move that gains that clearance within its first dense step.
"""

from __future__ import annotations

import math
import time

import numpy as np

from goalscene.domain.errors import MotionError, PlanningTimeoutError
from goalscene.domain.types import JointTrajectory, Pose
from goalscene.execution.collision import CollisionChecker
from goalscene.execution.fetch import GRIPPER_FRAME, READY
from goalscene.execution.kinematics import Kinematics
from goalscene.execution.ompl_search import planner_class, planner_names, search
from goalscene.execution.roadmap import RouteSearch, lazy_route
from goalscene.execution.timing import segment_profile, time_parameterize

DEFAULT_PLANNER = "RRTConnect"
__all__ = ["DEFAULT_HUBS", "DEFAULT_PLANNER", "LIFTS", "LOOP_HUBS", "MotionPlanner", "corners", "planner_names"]
MAX_JOINT_STEP = math.radians(1.0)  # [rad] dense re-check spacing in joint space
MAX_POINT_STEP = 0.01  # [m] dense re-check spacing of any robot point's travel

# Hubs for the loop's motions (starts after a lift, at a pre-place pose, holding an object), used
# beside READY: random configurations with the gripper at least 1 m up and clear of a table, chosen
# greedily to cover the loop queries of `bench.motion` seed 1 (not the benchmark's seed 0) that no
# route through READY and the lifts serves (2 of 200) (`python -m bench.motion --loop --search-hubs --seed 1 --queries 200`).
LOOP_HUBS = np.array(
    [
        [0.279, -0.177, -0.185, -0.504, -2.101, 2.163, 0.183, -0.707],
        [0.245, -1.283, -0.794, 2.531, -0.741, -1.049, -1.786, 1.859],
    ]
)
LOOP_HUBS.setflags(write=False)
DEFAULT_HUBS = np.vstack([READY, LOOP_HUBS])
DEFAULT_HUBS.setflags(write=False)
LIFTS = (0.05, 0.12, 0.25)  # [m] how far the gripper rises straight up from a route's ends when no hub route is free


def corners(path: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """The path (N, 8) without the samples that lie on the straight segment between their
    neighbours (moving on in the same direction, within `tol` [rad or m]) and without repeats:
    the same piecewise-linear motion through its corners only."""
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return path
    keep = [path[0]]
    for k in range(1, len(path)):
        q = path[k]
        if np.max(np.abs(q - keep[-1])) <= tol:
            continue
        if len(keep) >= 2:
            a, b = keep[-2], keep[-1]
            d, e = b - a, q - b
            along = float(e @ d) / float(d @ d)
            if along > 0 and np.max(np.abs(e - along * d)) <= tol:
                keep[-1] = q  # b lies on the segment a -> q
                continue
        keep.append(q)
    return np.array(keep)


class _Edges:
    """Lazy dense checks of the straight edges between `nodes` (M, 8), as `lazy_route` asks
    for them (stage 0: every 8th dense state and an end that is not the start or goal, nodes
    0 and 1, which are known valid; stage 1: the rest), against the padded scene: a route
    whose edges all pass passes `MotionPlanner.validate`. `nodes` may grow between searches."""

    def __init__(self, planner: MotionPlanner, nodes: np.ndarray) -> None:
        self.planner, self.nodes = planner, nodes
        self.arms = planner.lever_arms()
        self._cache: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, i: int, j: int, stage: int) -> bool:
        if (i, j) not in self._cache:
            dense = self.planner.dense_states(self.nodes[[i, j]], self.arms)
            coarse = np.arange(len(dense)) % 8 == 7
            coarse[[0, -1]] = (i > 1, j > 1)
            fine = ~coarse
            fine[[0, -1]] = False
            self._cache[i, j] = (dense[coarse], dense[fine])
        states = self._cache[i, j][stage]
        return len(states) == 0 or self.planner.checker.all_valid(states, padded=True) < 0


class MotionPlanner:
    """Plans arm_with_torso (8,) motions for one `CollisionChecker` world (which may change between
    calls: attach, detach, add objects)."""

    def __init__(
        self,
        checker: CollisionChecker,
        kinematics: Kinematics | None = None,
        hubs: np.ndarray = DEFAULT_HUBS,
        lifts: tuple[float, ...] = LIFTS,
        rng: np.random.Generator | None = None,
    ) -> None:
        """`hubs` (H, 8): configurations that routes of straight lines may pass through before
        any search (default READY and LOOP_HUBS; an empty (0, 8) array leaves the straight line);
        `lifts` [m]: how far the gripper may rise straight up from a route's ends (`route`);
        `rng`: where each OMPL search draws its seed (`ompl_search.search`), so that the same
        generator state gives the same search whatever ran before; None leaves OMPL's own
        time-based seed (not reproducible)."""
        self.rng = rng
        self.checker = checker
        self.hubs = np.asarray(hubs, dtype=float).reshape(-1, 8)
        self.lifts = tuple(float(dz) for dz in lifts)
        self.fetch = checker.fetch
        self.kinematics = kinematics or Kinematics(self.fetch, checker.q_rest)

    # --- dense re-validation -----------------------------------------------------------------

    def lever_arms(self) -> np.ndarray:
        """(8,) an upper bound on how far any robot point moves per unit of each joint [m/rad, m/m]:
        the chain length from the joint to the wrist plus the reach of what the wrist carries."""
        model = self.fetch.model
        wrist = model.frames[self.fetch.frame_id(GRIPPER_FRAME)].parentJoint
        carried = max(
            np.linalg.norm(s.T_joint_shape[:3, 3]) + s.radius for s in self.checker.shapes if s.joint == wrist
        )
        ids = [model.getJointId(n) for n in self.fetch.joint_names]
        arms = np.empty(len(ids))
        for k, jid in enumerate(ids):
            if model.joints[jid].shortname().startswith("JointModelP"):
                arms[k] = 1.0
                continue
            reach, j = carried, wrist
            while j != jid:
                reach += np.linalg.norm(model.jointPlacements[j].translation)
                j = model.parents[j]
            arms[k] = reach
        return arms

    def dense_states(self, path: np.ndarray, arms: np.ndarray | None = None) -> np.ndarray:
        """The path (N, 8) subdivided so consecutive states are at most 1 degree of any joint and
        1 cm of any robot point's travel apart (`arms`: `lever_arms()`, computed if not given)."""
        path = np.asarray(path, dtype=float)
        arms = self.lever_arms() if arms is None else arms
        out = [path[:1]]
        for q0, q1 in zip(path[:-1], path[1:]):
            d = np.abs(q1 - q0)
            n = max(1, math.ceil(max(np.max(d) / MAX_JOINT_STEP, float(d @ arms) / MAX_POINT_STEP)))
            s = np.arange(1, n + 1)[:, None] / n
            out.append(q0 + s * (q1 - q0))
        return np.concatenate(out)

    def _first_invalid(self, dense: np.ndarray, exact_ends: tuple[bool, bool]) -> int:
        """The index of an invalid one of dense states (M, 8) (ends first, then every 8th state,
        then the rest: a blocked path fails fast), -1 if none. The states between
        the ends are checked against the padded scene (so the motion between them is clear too,
        the padding being at least half the point step); each end exactly if `exact_ends` says so
        (a motion's start and goal may be closer to the scene than the padding), padded otherwise."""
        checker = self.checker
        exact = np.zeros(len(dense), dtype=bool)
        exact[0] = exact_ends[0]
        exact[-1] |= exact_ends[1]
        idx = np.arange(len(dense))
        coarse = (idx % 8 == 7) & ~exact
        for mask, padded in ((exact, False), (coarse, True), (~coarse & ~exact, True)):
            k = checker.all_valid(dense[mask], padded=padded)
            if k >= 0:
                return int(idx[mask][k])
        return -1

    def passes(self, path: np.ndarray, exact_ends: tuple[bool, bool] = (True, True)) -> bool:
        """Whether every dense state of `path` (N, 8) is in limits and collision-free (the states
        between its ends against the padded scene; see `_first_invalid`)."""
        return self._first_invalid(self.dense_states(path), exact_ends) < 0

    def validate(self, path: np.ndarray) -> None:
        """Raise MotionError unless every dense state of `path` (N, 8) is in limits and collision-free,
        the states between its ends clear of the padded scene too.

        The check is of the motion, not of its sampling: samples on one straight segment (a timed
        trajectory's `positions`) are merged into it first (`corners`), so a trajectory passes
        exactly when the path it was timed from does."""
        dense = self.dense_states(corners(path))
        k = self._first_invalid(dense, (True, True))
        if k >= 0:
            q = dense[k]
            if not self.fetch.within_limits(q):
                raise MotionError(f"path leaves the joint limits at {np.round(q, 3).tolist()}")
            hits = self.checker.colliding_pairs(q)
            if not hits:
                raise MotionError(
                    f"path comes within {1e3 * self.checker.padding:.0f} mm of the scene at {np.round(q, 3).tolist()}"
                )
            raise MotionError(f"path collides ({hits[0][0]} with {hits[0][1]}) at {np.round(q, 3).tolist()}")

    def _check_endpoint(self, q: np.ndarray, what: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self.fetch.joint_names),):
            raise MotionError(f"{what} must be an arm_with_torso 8-vector, got shape {q.shape}")
        if not self.fetch.within_limits(q):
            raise MotionError(f"{what} is outside the joint limits: {np.round(q, 3).tolist()}")
        hits = self.checker.colliding_pairs(q)
        if hits:
            raise MotionError(f"{what} is in collision: " + ", ".join(f"{a}-{b}" for a, b in hits))
        return q

    def _trajectory(self, path: np.ndarray) -> JointTrajectory:
        return time_parameterize(path, self.fetch.joint_names, self.fetch.velocity, self.fetch.acceleration)

    # --- joint-space planning ----------------------------------------------------------------

    def plan(
        self,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        planner: str = DEFAULT_PLANNER,
        time_limit: float = 1.0,
        simplify: bool = True,
        resolution: float = 0.004,
        simplify_time: float = 0.1,
        max_range: float | None = None,
    ) -> JointTrajectory:
        """A collision-free timed motion from `q_start` to `q_goal` (8,) with the named OMPL planner.

        The start may be anywhere (after a lift, at a pre-place pose, ...); an object held in the
        gripper (`CollisionChecker.attach`) moves with the arm and is checked like a link.
        First the cheapest straight-line route through `self.hubs` (the straight line itself, or
        one or more hubs; `route`), then, if none is free, the OMPL search between the cheapest
        hubs joined to each end (else the ends themselves).

        `time_limit` [s] bounds the routes (at most half of it) and the search; a searched path
        is then shortcut (`simplify`: the cheapest route through its own waypoints whose edges
        pass the dense checks, for at most `simplify_time` [s]) or, unshortcut, densely
        re-checked; the timing runs after it. `resolution` is OMPL's state-check spacing as a
        fraction of the space's extent (halved on each retry after a failed dense re-check);
        `max_range` [rad], if set, the planner's longest extension.
        Raises MotionError for an invalid start or goal or a path that keeps failing the re-check,
        PlanningTimeoutError when the planner finds nothing in time.
        """
        t0 = time.perf_counter()
        deadline = t0 + time_limit
        cls = planner_class(planner)
        q_start = self._check_endpoint(q_start, "start configuration")
        q_goal = self._check_endpoint(q_goal, "goal configuration")
        nodes, found = self.route(q_start, q_goal, deadline=t0 + 0.5 * time_limit)
        if found.path is not None:
            return self._trajectory(nodes[found.path])
        # the search runs between the cheapest hubs each end reaches (out of the cramped region)
        cost = self._route_costs(nodes)
        ends = []
        for end, other in ((0, 1), (1, 0)):
            joined = found.connected(end)
            ends.append(min(joined, key=lambda h: cost[end, h] + cost[h, other]) if joined else end)
        a, b = ends
        if a == b:  # one hub joined to both ends: only the deadline stopped the route
            a = 0
        prefix = nodes[[0]] if a != 0 else nodes[:0]
        suffix = nodes[[1]] if b != 1 else nodes[:0]
        path = self._search(
            cls, nodes[a], nodes[b], deadline, prefix, suffix, resolution, simplify, simplify_time, max_range
        )
        return self._trajectory(path)

    def route(
        self, q_start: np.ndarray, q_goal: np.ndarray, deadline: float = math.inf
    ) -> tuple[np.ndarray, RouteSearch]:
        """The cheapest route of straight lines from `q_start` to `q_goal` (8,) (both already
        valid) through hubs clear of the padded scene, found lazily (see
        `execution.roadmap`): nodes (M, 8) (start, goal, hubs, lifts) and the search's outcome,
        whose `path` indexes the nodes (None when no route is free). When no route through the
        hubs is free, the gripper lifted straight up from each end (`LIFTS`, the held object
        with it: out of a bin, off a stack) joins the nodes. Edge cost: the rest-to-rest time of
        the move; edge checks: the dense states between the ends, against the padded scene,
        every 8th first."""
        edges = _Edges(self, np.array([q_start, q_goal, *self.hubs]))
        found = lazy_route(self._route_costs(edges.nodes), edges, 0, 1, deadline)
        if found.path is None and self.lifts and time.perf_counter() < deadline:
            lifts = [self._lifted(q, dz) for q in (q_start, q_goal) for dz in self.lifts]
            edges.nodes = np.array([*edges.nodes, *(q for q in lifts if q is not None)])
            found = lazy_route(self._route_costs(edges.nodes), edges, 0, 1, deadline, known=found)
        nodes = edges.nodes
        if found.path is None:  # a search will follow: finish checking the most promising edge off each end
            cost = self._route_costs(nodes)
            for end, other in ((0, 1), (1, 0)):
                if found.connected(end):
                    continue
                half = [e for e in found.coarse - found.valid - found.invalid if end in e]
                for e in sorted(half, key=lambda e: cost[e] + cost[sum(e) - end, other]):
                    if edges(e[0], e[1], 1):
                        found.valid.add(e)
                        break
                    found.invalid.add(e)
        return nodes, found

    def _clear(self, q: np.ndarray) -> bool:
        """Whether `q` (8,) is in limits and clear of the padded scene."""
        return self.checker.all_valid(q[None], padded=True) < 0

    def _lifted(self, q: np.ndarray, dz: float) -> np.ndarray | None:
        """The configuration (8,) near `q` (the same IK branch) with the gripper `dz` [m] higher and
        turned the same (to 2 mm and 0.02 rad: a waypoint), if there is one clear of the padded scene."""
        T = self.kinematics.forward(q).matrix.copy()
        T[2, 3] += dz
        try:
            q_up = self.kinematics.solve_ik(  # no restarts (the rng is unused); a waypoint need not be exact
                Pose(T), np.random.default_rng(0), q_seed=q, restarts=0, tol_position=2e-3, tol_rotation=2e-2
            )
        except MotionError:
            return None
        return q_up if self._clear(q_up) else None

    def _route_costs(self, nodes: np.ndarray) -> np.ndarray:
        """(M, M) the rest-to-rest time [s] of the straight move between each pair of nodes."""
        m = len(nodes)
        cost = np.zeros((m, m))
        for i in range(m):
            for j in range(i + 1, m):
                t = segment_profile(nodes[j] - nodes[i], self.fetch.velocity, self.fetch.acceleration)[0]
                cost[i, j] = cost[j, i] = t
        return cost

    def _search(
        self,
        cls,
        q_from: np.ndarray,
        q_to: np.ndarray,
        deadline: float,
        prefix: np.ndarray,
        suffix: np.ndarray,
        resolution: float,
        simplify: bool,
        simplify_time: float,
        max_range: float | None,
    ) -> np.ndarray:
        """An OMPL path (K, 8) q_from -> q_to by planner class `cls` before `deadline`, with
        `prefix` and `suffix` (waypoints already joined to its ends by free straight lines)
        around it, the whole densely re-validated; the search starts again at half the check
        resolution after a failed re-check."""
        time_limit = deadline - time.perf_counter()
        last_error = None
        while deadline - time.perf_counter() > 0:
            seed = None if self.rng is None else int(self.rng.integers(1, 2**31))
            found = search(cls, self.checker, q_from, q_to, deadline, resolution, False, 0.0, max_range, seed=seed)
            if found is None:
                raise PlanningTimeoutError(f"{cls.__name__} found no motion within {time_limit:.3g} s")
            path = np.concatenate([prefix, found, suffix])
            if simplify:
                shortcut = self._shortcut(path, min(deadline, time.perf_counter() + simplify_time))
                if shortcut is not None:
                    return shortcut
            try:
                self.validate(path)
                return path
            except MotionError as exc:
                last_error = exc
                resolution *= 0.5
        if last_error is not None:
            raise MotionError(f"no path passed the dense re-check within {time_limit:.3g} s: {last_error}")
        raise PlanningTimeoutError(f"{cls.__name__} found no motion within {time_limit:.3g} s")

    def _shortcut(self, path: np.ndarray, deadline: float) -> np.ndarray | None:
        """The cheapest route (K', 8) of straight lines from the first to the last waypoint of
        `path` (K, 8) through some of the others, whose edges pass the dense checks (`lazy_route`
        over all waypoint pairs: valid by construction); None if there is none by `deadline`."""
        edges = _Edges(self, path[np.r_[0, len(path) - 1, 1 : len(path) - 1]])
        found = lazy_route(self._route_costs(edges.nodes), edges, 0, 1, deadline)
        return None if found.path is None else edges.nodes[found.path]

    def plan_to_pose(
        self,
        q_start: np.ndarray,
        T_base_goal: Pose,
        rng: np.random.Generator,
        planner: str = DEFAULT_PLANNER,
        time_limit: float = 1.0,
        frame: str = GRIPPER_FRAME,
    ) -> JointTrajectory:
        """Plan to a collision-free IK solution for `frame` at `T_base_goal` (seeded restarts from `rng`)."""
        q_goal = self.kinematics.solve_ik(T_base_goal, rng, q_seed=q_start, frame=frame, accept=self.checker.is_valid)
        return self.plan(q_start, q_goal, planner=planner, time_limit=time_limit)

    # --- straight Cartesian moves ------------------------------------------------------------

    def cartesian_path(
        self,
        q_start: np.ndarray,
        T_base_goal: Pose,
        step: float = 0.005,
        max_joint_jump: float = 0.2,
        frame: str = GRIPPER_FRAME,
    ) -> JointTrajectory:
        """Move `frame` along the straight line (orientation slerped) from its pose at `q_start`
        (8,) to `T_base_goal`, in IK steps of at most `step` [m] and 1 degree of rotation.

        Raises MotionError when an IK step fails, a joint jumps more than `max_joint_jump` [rad]
        in one step (a branch flip), or the path fails the dense re-check.
        """
        import pinocchio as pin

        kin = self.kinematics
        q = self._check_endpoint(q_start, "start configuration")
        T0 = kin.forward(q, frame).matrix
        T1 = np.asarray(T_base_goal.matrix, dtype=float)
        rot_log = pin.log3(T0[:3, :3].T @ T1[:3, :3])
        dist = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
        n = max(1, math.ceil(max(dist / step, float(np.linalg.norm(rot_log)) / math.radians(1.0))))
        no_restarts = np.random.default_rng(0)  # unused: restarts=0 keeps IK on the seeded branch
        waypoints = [q]
        for k in range(1, n + 1):
            s = k / n
            T = np.eye(4)
            T[:3, :3] = T0[:3, :3] @ pin.exp3(s * rot_log)
            T[:3, 3] = (1 - s) * T0[:3, 3] + s * T1[:3, 3]
            try:
                q_next = kin.solve_ik(Pose(T), no_restarts, q_seed=q, frame=frame, restarts=0, max_iterations=50)
            except MotionError as exc:
                raise MotionError(f"Cartesian path stops at {100 * (k - 1) / n:.0f} %: {exc}") from exc
            jump = float(np.max(np.abs(q_next - q)))
            if jump > max_joint_jump:
                raise MotionError(f"Cartesian path jumps {jump:.3f} rad in one step at {100 * s:.0f} %")
            waypoints.append(q_next)
            q = q_next
        path = np.array(waypoints)
        self.validate(path)
        return self._trajectory(path)
