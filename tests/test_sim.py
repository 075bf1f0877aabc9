"""The simulated Fetch (execution.sim): settling, tipping, the ray-cast head camera, two-pad grasping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from goalscene.domain.errors import MotionError
from goalscene.domain.types import Geometry, JointTrajectory, ObjectRole, Pose, Scene, SceneObject
from goalscene.execution.backend import GRIPPER_OPEN, head_angles_towards
from goalscene.execution.fetch import ARM_WITH_TORSO
from goalscene.execution.kinematics import Kinematics, T_base_camera
from goalscene.execution.sim.fetch import SimFetch

TOP = 0.75  # [m] the table top


def _scene(*movables: SceneObject) -> Scene:
    table = SceneObject(
        "table", ObjectRole.SURFACE, Geometry("box", (0.8, 1.2, 0.05)), Pose.from_xyz_rpy([0.85, 0, 0.725])
    )
    return Scene((table, *movables))


def _box(name: str, xyz, size=(0.05, 0.05, 0.05), rpy=(0.0, 0.0, 0.0)) -> SceneObject:
    return SceneObject(name, ObjectRole.MOVABLE, Geometry("box", size), Pose.from_xyz_rpy(xyz, rpy))


def _tilt(T: Pose) -> float:
    """The angle [rad] between the object's z axis and the world's."""
    return math.acos(float(np.clip(T.rotation[2, 2], -1.0, 1.0)))


def _top_down(xyz, yaw: float = 0.0) -> Pose:
    """A gripper pose pointing down at `xyz`, fingers closing along the world direction `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = np.array([0.0, 0.0, -1.0]), np.array([c, s, 0.0])
    return Pose.from_rt(np.stack([x, y, np.cross(x, y)], axis=1), xyz)


def _arm_at(sim: SimFetch, T_base_gripper: Pose) -> None:
    """Put the arm at an IK solution for `T_base_gripper` (a straight, slow move there)."""
    q = Kinematics().solve_ik(T_base_gripper, np.random.default_rng(0))
    path = np.linspace(sim.joint_state().arm, q, 200)
    sim.execute(JointTrajectory(ARM_WITH_TORSO, path, np.linspace(0.0, 4.0, 200)))


def test_objects_settle_where_placed():
    sim = SimFetch(
        _scene(_box("a", [0.65, 0.0, TOP + 0.025]), _box("b", [0.65, 0.0, TOP + 0.075])), np.random.default_rng(0)
    )
    for name, z in (("a", TOP + 0.025), ("b", TOP + 0.075)):
        T = sim.true_pose(name)
        assert np.allclose(T.translation, [0.65, 0.0, z], atol=1e-3), (name, T.translation)
        assert _tilt(T) < math.radians(1.0)


def test_a_tipping_placement_falls_and_a_stable_one_stays():
    tall = (0.03, 0.03, 0.20)
    sim = SimFetch(_scene(_box("t", [0.65, 0.2, TOP + 0.1], tall)), np.random.default_rng(0))
    assert _tilt(sim.true_pose("t")) < math.radians(1.0)
    # released tilted by 25 degrees on its edge: its centre of mass is beyond the edge, it falls
    lean = Pose.from_xyz_rpy([0.65, 0.2, TOP + 0.1 * math.cos(0.44) + 0.015 * math.sin(0.44) + 0.002], [0.44, 0, 0])
    sim.move_object("t", lean)
    assert _tilt(sim.true_pose("t")) > math.radians(60.0)
    # tilted by 3 degrees only: it rights itself
    sim.move_object("t", Pose.from_xyz_rpy([0.65, -0.2, TOP + 0.1 + 0.002], [0.05, 0, 0]))
    assert _tilt(sim.true_pose("t")) < math.radians(1.0)


def test_depth_sees_the_objects_where_they_are():
    """The clean ray-cast depth against a pinhole projection worked out by hand: the centre of a
    box's top face appears at its projected pixel with its camera-frame depth, the table beside it
    too (points clear of the tucked arm, whose pixels are masked)."""
    sim = SimFetch(_scene(_box("a", [0.65, 0.1, TOP + 0.04], (0.06, 0.06, 0.08))), np.random.default_rng(0), noise=None)
    sim.look_at([0.65, 0.0, TOP])
    frame = sim.observe()
    k = frame.intrinsics
    T_cw = frame.T_world_camera.inverse()
    for point in ([0.65, 0.1, TOP + 0.08], [0.65, 0.25, TOP], [0.8, 0.0, TOP]):
        p = T_cw.apply(np.array([point]))[0]
        u, v = k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy
        assert 0 <= u < k.width and 0 <= v < k.height
        assert frame.depth[int(round(v)), int(round(u))] == pytest.approx(p[2], abs=2e-3)
    # the camera pose is the Fetch head camera's (FK of the head and torso)
    pan, tilt = sim.joint_state().head
    assert frame.T_world_camera.isclose(T_base_camera(pan, tilt, sim.joint_state().arm[0]), atol=1e-9)


def test_noisy_depth_has_missing_pixels_and_small_noise():
    scene = _scene(_box("a", [0.65, 0.0, TOP + 0.025]))
    clean = SimFetch(scene, np.random.default_rng(0), noise=None)
    noisy = SimFetch(scene, np.random.default_rng(0))
    for s in (clean, noisy):
        s.look_at([0.65, 0.0, TOP])
    a, b = clean.observe().depth, noisy.observe().depth
    both = (a > 0) & (b > 0)
    assert 0.0 < np.mean((a > 0) & (b == 0)) < 0.1  # some pixels lost, not most
    assert 5e-4 < np.std(a[both] - b[both]) < 5e-3  # millimetres of noise at about a metre


def test_head_angles_point_the_optical_axis_at_the_target():
    for target in ([0.7, 0.2, 0.75], [0.6, -0.3, 0.8], [1.0, 0.0, 0.7]):
        pan, tilt = head_angles_towards(np.array(target))
        T = T_base_camera(pan, tilt)
        d = np.asarray(target) - T.translation
        assert np.degrees(math.acos(float(T.rotation[:, 2] @ d / np.linalg.norm(d)))) < 0.5


def test_grasp_holds_only_on_two_pad_contact():
    box = _box("a", [0.65, 0.0, TOP + 0.04], (0.04, 0.04, 0.08))
    # both pads close on the box: held, and it lifts with the gripper
    sim = SimFetch(_scene(box), np.random.default_rng(0))
    _arm_at(sim, _top_down([0.65, 0.0, TOP + 0.065]))
    assert sim.close_gripper()
    assert sim.held == "a"
    assert sim.joint_state().gripper == pytest.approx(0.04, abs=2e-3)
    _arm_at(sim, _top_down([0.65, 0.0, TOP + 0.165]))
    assert sim.true_pose("a").translation[2] == pytest.approx(TOP + 0.14, abs=3e-3)
    sim.open_gripper()
    assert sim.held is None
    assert sim.true_pose("a").translation[2] < TOP + 0.045  # released, it fell back onto the table
    # one pad beside the box, the other over the table: closes on nothing that both pads touch
    sim = SimFetch(_scene(box), np.random.default_rng(0))
    _arm_at(sim, _top_down([0.65, 0.065, TOP + 0.065]))
    sim.close_gripper()
    assert sim.held is None
    # in the air: closes fully, holds nothing
    sim = SimFetch(_scene(box), np.random.default_rng(0))
    _arm_at(sim, _top_down([0.65, -0.25, TOP + 0.15]))
    assert not sim.close_gripper()
    assert sim.held is None and sim.joint_state().gripper < 1e-3
    assert sim.open_gripper() == GRIPPER_OPEN


def test_a_gripper_that_lifts_nothing_closes_fully():
    """Each pad stops on a different box: the gripper stopped open (on something), holds neither;
    lifted, it leaves both behind and closes fully, so its opening tells the loop it holds nothing."""
    size = (0.025, 0.04, 0.08)
    a, b = _box("a", [0.6325, 0.0, TOP + 0.04], size), _box("b", [0.6675, 0.0, TOP + 0.04], size)
    sim = SimFetch(_scene(a, b), np.random.default_rng(0))
    _arm_at(sim, _top_down([0.65, 0.0, TOP + 0.065]))
    assert sim.close_gripper() and sim.held is None
    assert sim.joint_state().gripper == pytest.approx(0.06, abs=3e-3)
    _arm_at(sim, _top_down([0.65, 0.0, TOP + 0.165]))
    assert sim.joint_state().gripper < 1e-3
    for name, x in (("a", 0.6325), ("b", 0.6675)):
        np.testing.assert_allclose(sim.true_pose(name).translation, [x, 0.0, TOP + 0.04], atol=3e-3)


def test_a_trajectory_must_start_where_the_arm_is():
    sim = SimFetch(_scene(), np.random.default_rng(0), settle=False)
    q = np.array(sim.joint_state().arm)
    far = q - np.array([0.0, 0.3, 0, 0, 0, 0, 0, 0])
    with pytest.raises(MotionError, match="starts"):
        sim.execute(JointTrajectory(ARM_WITH_TORSO, np.stack([far, far]), np.array([0.0, 1.0])))
    with pytest.raises(MotionError, match="a trajectory must be over torso_lift_joint"):
        sim.execute(JointTrajectory(ARM_WITH_TORSO[:2], np.zeros((2, 2)), np.array([0.0, 1.0])))


def test_an_unstable_step_is_a_warning_not_a_log_file_in_the_working_folder(tmp_path, monkeypatch):
    from goalscene.execution.sim.fetch import SimulatorWarning

    monkeypatch.chdir(tmp_path)
    sim = SimFetch(_scene(_box("a", (0.7, 0.0, 0.775))), np.random.default_rng(0))
    sim.data.qvel[:] = 1e30
    with pytest.warns(SimulatorWarning, match=r"^the simulator \(MuJoCo\): Nan, Inf or huge value"):
        sim._mj.mj_step(sim.model, sim.data)
    assert not list(tmp_path.iterdir())  # MuJoCo's default handler wrote MUJOCO_LOG.TXT here
