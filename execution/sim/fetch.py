"""`SimFetch`: the robot backend in MuJoCo — the Fetch's joints driven along the commanded motions,
a gripper that holds what both its pads close on, physics that settles what it lets go.

Grasping as on the robot: closing moves each finger inwards until its pad touches something; if
both pads touch the same movable object, the object is held (welded to the gripper where it was
while the gripper stays closed), otherwise the gripper closes on nothing (or on the table) and
holds nothing. A gripper closed on nothing held keeps closing after each arm motion (it squeezes
on what stopped it, and closes fully once that is gone: an object left behind on the lift), so the
opening tells what it holds, as on the robot. Opening releases the object and the physics settles
the world, so a bad placement tips over and a bad stack falls. The robot's joints follow the commands exactly (kinematic drive);
a held object moves rigidly with the gripper.
"""

from __future__ import annotations

import warnings

import numpy as np

from goalscene.domain.types import CameraIntrinsics, Pose, Scene, SceneObject
from goalscene.execution.backend import (
    Command,
    FollowTrajectory,
    JointState,
    MoveGripper,
    PointHead,
    RobotBackend,
    initial_state,
)
from goalscene.execution.sim.camera import PRIMESENSE_NOISE, RayCamera
from goalscene.execution.sim.world import _quat_wxyz, _rotation, build_model
from goalscene.perception.frame_fields import DataNote
from goalscene.perception.synthetic import PRIMESENSE, NoiseModel

FINGER_STEP = 0.0005  # [m] finger travel per closing check
GRIPPER_SPEED = 0.1  # [m/s] opening speed
SETTLE_SPEED = 2e-3  # [m/s or rad/s] the world counts as settled below this speed of every object
SETTLE_TIME = 3.0  # [s] the longest settling after a release


class SimulatorWarning(DataNote):
    """A warning of MuJoCo's (e.g. an unstable step, after which it resets the simulation)."""


def _simulator_warning(message: str) -> None:
    warnings.warn(f"the simulator (MuJoCo): {message.strip()}", SimulatorWarning, stacklevel=2)


class SimFetch(RobotBackend):
    """The simulated Fetch in the world `scene` (true initial poses, world frame).

    `rng` draws the depth noise; `noise=None` renders clean depth. `settle` steps the physics
    until the world is at rest before the first observation (objects may have been placed a little
    above or into their supports)."""

    name = "sim"
    _state: JointState

    def __init__(
        self,
        scene: Scene,
        rng: np.random.Generator,
        T_world_base: Pose | None = None,
        intrinsics: CameraIntrinsics = PRIMESENSE,
        noise: NoiseModel | None = PRIMESENSE_NOISE,
        settle: bool = True,
    ) -> None:
        import mujoco

        mujoco.set_mju_user_warning(_simulator_warning)  # not into MUJOCO_LOG.TXT in the working folder
        super().__init__(initial_state(), intrinsics, T_world_base)
        self._mj = mujoco
        self.scene = scene
        self.model, self.index = build_model(scene, self.T_world_base)
        self.data = mujoco.MjData(self.model)
        self.rng = rng
        self.camera = RayCamera(intrinsics, noise)
        self.held: str | None = None
        self._closed = False  # the gripper was last commanded closed
        self._T_gripper_held = np.eye(4)
        self.sim_time = 0.0  # [s] simulated time spent executing
        self._fingers = np.full(2, 0.5 * self._state.gripper)  # (right, left) finger joints [m]
        self._set_robot(self._state.arm, self._state.head)
        mujoco.mj_forward(self.model, self.data)
        if settle:
            self.settle()

    # --- the world as it is -----------------------------------------------------------------------

    def true_pose(self, name: str) -> Pose:
        """T_world_object of object `name` in the simulator now."""
        if name in self.index.free_qpos:
            a = self.index.free_qpos[name]
            q = self.data.qpos[a : a + 7]
            return Pose.from_rt(_rotation(q[3:7]), q[:3])
        return self.scene.get(name).T_world_object

    def true_scene(self) -> Scene:
        """Every object of the world at its simulated pose now."""
        return Scene(tuple(SceneObject(o.name, o.role, o.geometry, self.true_pose(o.name)) for o in self.scene.objects))

    def move_object(self, name: str, T_world_object: Pose, settle: bool = True) -> None:
        """Put movable `name` at `T_world_object` (a hand from outside: the tests' disturbance)."""
        a, v = self.index.free_qpos[name], self.index.free_qvel[name]
        self.data.qpos[a : a + 3] = T_world_object.translation
        self.data.qpos[a + 3 : a + 7] = _quat_wxyz(T_world_object.rotation)
        self.data.qvel[v : v + 6] = 0.0
        self._mj.mj_forward(self.model, self.data)
        if settle:
            self.settle()

    def settle(self, max_time: float = SETTLE_TIME) -> float:
        """Step the physics, robot held still, until every free object is at rest; the time [s] taken."""
        dt = self.model.opt.timestep
        vel = np.array([self.index.free_qvel[n] + k for n in self.index.free_qvel for k in range(6)], dtype=int)
        steps, still = 0, 0
        while steps * dt < max_time:
            self._step()
            steps += 1
            moving = vel.size and float(np.max(np.abs(self.data.qvel[vel]))) > SETTLE_SPEED
            still = 0 if moving else still + 1
            if still >= 25:
                break
        return steps * dt

    def gripper_pose(self) -> Pose:
        """T_world_gripper (the tool centre between the pads) now."""
        s = self.index.gripper_site
        return Pose.from_rt(self.data.site_xmat[s].reshape(3, 3), self.data.site_xpos[s])

    # --- the backend's two methods ------------------------------------------------------------------

    def _apply(self, command: Command) -> JointState:
        s = self._state
        if isinstance(command, FollowTrajectory):
            self._follow(command.trajectory)
            q = command.trajectory.positions[-1]
            if self._closed and self.held is None:  # closed on nothing held: the fingers close in again
                return JointState(q, s.head, self._close())
            return JointState(q, s.head, s.gripper)
        if isinstance(command, PointHead):
            self._set_robot(s.arm, (command.pan, command.tilt))
            self._mj.mj_forward(self.model, self.data)
            return JointState(s.arm, (command.pan, command.tilt), s.gripper)
        if isinstance(command, MoveGripper):
            if command.opening >= s.gripper:
                self._closed = False
                return JointState(s.arm, s.head, self._open(command.opening))
            self._closed = command.opening <= 0.0  # narrower but open (a pre-shape) is not closed
            return JointState(s.arm, s.head, self._close(command.opening))
        raise TypeError(f"unknown command {command!r}")

    def _capture(self) -> np.ndarray:
        held = (self.held,) if self.held is not None else ()
        return self.camera.render(self.model, self.data, self.index, self.T_world_camera(), self.rng, held)

    def _ground_truth(self, T_world_camera: Pose) -> dict[str, Pose]:
        T_cw = T_world_camera.inverse()
        return {n: T_cw @ self.true_pose(n) for n in self.index.free_qpos}

    # --- stepping -----------------------------------------------------------------------------------

    def _set_robot(self, arm: np.ndarray, head: tuple[float, float]) -> None:
        d, i = self.data, self.index
        d.qpos[i.arm_qpos] = arm
        d.qpos[i.finger_qpos] = self._fingers
        d.qpos[i.head_qpos] = head
        for adr in (i.arm_qvel, i.finger_qvel, i.head_qvel):
            d.qvel[adr] = 0.0

    def _place_held(self) -> None:
        """Move the held object rigidly with the gripper (kinematics must be current)."""
        if self.held is None:
            return
        T = self.gripper_pose().matrix @ self._T_gripper_held
        a, v = self.index.free_qpos[self.held], self.index.free_qvel[self.held]
        self.data.qpos[a : a + 3] = T[:3, 3]
        self.data.qpos[a + 3 : a + 7] = _quat_wxyz(T[:3, :3])
        self.data.qvel[v : v + 6] = 0.0

    def _step(self, arm=None) -> None:
        """One physics step with the robot at `arm` (default: where it is)."""
        s = self._state
        self._set_robot(s.arm if arm is None else arm, s.head)
        if self.held is not None:
            self._mj.mj_kinematics(self.model, self.data)
            self._place_held()
        self._mj.mj_step(self.model, self.data)
        self.sim_time += self.model.opt.timestep

    def _follow(self, trajectory) -> None:
        """Drive the arm along `trajectory`, sampled at the physics step, then hold its last point."""
        dt = self.model.opt.timestep
        P, t = trajectory.positions, trajectory.times
        if t.size == 0 or t[-1] <= 0:
            samples = P
        else:
            ts = np.arange(0.0, t[-1] + dt, dt)
            samples = np.stack([np.interp(ts, t, P[:, j]) for j in range(P.shape[1])], axis=1)
        for q in samples:
            self._step(arm=q)
        self._state = JointState(P[-1], self._state.head, self._state.gripper)
        for _ in range(10):
            self._step()

    def _open(self, opening: float) -> float:
        """Release what is held and open the fingers to `opening` [m]; the world then settles."""
        self.held = None
        start = self._fingers.copy()
        n = max(1, int(np.ceil((opening - start.sum()) / (GRIPPER_SPEED * self.model.opt.timestep))))
        for k in range(1, n + 1):
            self._fingers = start + (0.5 * opening - start) * k / n
            self._step()
        self._state = JointState(self._state.arm, self._state.head, opening)
        self.settle()
        return opening

    def _finger_contacts(self) -> tuple[set[int], set[int]]:
        """The geoms each finger pad (right, left) touches now."""
        d, i = self.data, self.index
        right, left = set(), set()
        for c in d.contact[: d.ncon]:
            if c.dist > 1e-4:
                continue
            for pad, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if pad in i.finger_geoms[0]:
                    right.add(int(other))
                elif pad in i.finger_geoms[1]:
                    left.add(int(other))
        return right, left

    def _close(self, opening: float = 0.0) -> float:
        """Move each finger in until its pad touches something or the fingers are at `opening` [m]
        (0: closed); hold the movable that both pads touch, if any. The opening reached [m]."""
        mj, d, i = self._mj, self.data, self.index
        q = self._fingers.copy()
        stop = 0.5 * max(0.0, opening)
        moving = q > stop
        touched: tuple[set[int], set[int]] = (set(), set())
        while np.any(moving):
            q[moving] = np.maximum(q[moving] - FINGER_STEP, stop)
            d.qpos[i.finger_qpos] = q
            mj.mj_forward(self.model, d)
            touched = self._finger_contacts()
            for f in range(2):
                if moving[f] and (touched[f] or q[f] <= stop):
                    moving[f] = False
        self._fingers = q
        opening = float(q.sum())
        self._state = JointState(self._state.arm, self._state.head, opening)
        owners = i.geom_owner
        both = {int(owners[g]) for g in touched[0]} & {int(owners[g]) for g in touched[1]}
        names = [i.owners[k] for k in both if k >= 0 and i.owners[k] in i.free_qpos]
        if names:
            self.held = names[0]
            self._T_gripper_held = self.gripper_pose().inverse().matrix @ self.true_pose(self.held).matrix
        return opening
