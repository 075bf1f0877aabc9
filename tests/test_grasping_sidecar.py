"""Hand-picked grasp points from a goal scene's sidecar (`geometry.<symbol>.grasps`), as the seed had."""

import shutil

import numpy as np
import pytest

from goalscene.domain.errors import SceneFormatError
from goalscene.domain.scenefile import load_goal_scene
from goalscene.grasping import rank_grasps
from goalscene.problems import resolve_problem

ROWS = "grasps = [[0.0, 0.0, 0.08, 1.0, 0.0, 0.0, 0.09], [0.0, 0.0, 0.11, 0.0, 1.0, 0.0, 0.03]]\n"


def seed_copy(tmp_path, extra: str):
    src = resolve_problem("seed")
    shutil.copy(src, tmp_path / "seed.pddl")
    shutil.copytree(src.parent / "meshes", tmp_path / "meshes")
    text = (src.parent / "seed.scene.toml").read_text()
    text = text.replace('mesh = "meshes/spray_bottle.stl"\n', 'mesh = "meshes/spray_bottle.stl"\n' + extra)
    (tmp_path / "seed.scene.toml").write_text(text)
    return tmp_path / "seed.pddl"


def test_sidecar_grasps_are_used_instead_of_generated_ones(tmp_path):
    gs = load_goal_scene(seed_copy(tmp_path, ROWS))
    assert set(gs.grasps) == {"spray1", "spray2"}  # both bottles share the geometry symbol
    hp = {k: np.array(v) for k, v in gs.grasps.items()}
    r = rank_grasps(gs.initial, "spray1", hand_picked=hp)
    assert r.grasps.hand_picked and len(r.lgp_points) == 2
    np.testing.assert_allclose(r.lgp_points[:, 2], 0.875 + np.array([0.08, 0.11]))
    assert r.lgp[0] == 1 and r.widths[0] == pytest.approx(0.03)  # the higher one first (S_H)
    assert load_goal_scene(resolve_problem("seed")).grasps == {}  # optional: none by default


@pytest.mark.parametrize(
    "rows, needle",
    [
        ("grasps = [[0, 0, 0, 1, 0, 0]]\n", "list of 7"),
        ("grasps = [[0, 0, 0, 0, 0, 0, 0.03]]\n", "non-zero"),
        ("grasps = 3\n", "rows"),
        ("grasps = [[0, 0, 0, 1, 0, 0, 0.095]]\n", r"\[0\]: width 0.095 m is more than the gripper takes"),
        ("grasps = [[0, 0, 0.08, 0, 0, 1, 0.03], [0, 0, 0.4, 1, 0, 0, 0.03]]\n", r"\[1\]: midpoint .* outside"),
        ("grasps = [[0, 0, 0, 0, 1, 0, 0.085]]\n", r"more than the geometry is across along its axis \(0.070 m\)"),
    ],
)
def test_bad_sidecar_grasps_name_the_field(tmp_path, rows, needle):
    with pytest.raises(SceneFormatError, match=needle) as info:
        load_goal_scene(seed_copy(tmp_path, rows))
    assert "geometry.spray-bottle.grasps" in str(info.value)


def test_the_widest_hand_picked_grasp_is_the_grippers():
    from goalscene.domain.scene_checks import MAX_GRASP_WIDTH
    from goalscene.grasping.gripper import GripperSpec

    assert pytest.approx(GripperSpec().max_width) == MAX_GRASP_WIDTH


def test_run_grasps_with_the_sidecars_hand_picked_points(tmp_path):
    """`run`'s grasp source ranks a geometry's hand-picked points, as `goalscene grasps` does (it
    ranked generated ones and ignored them)."""
    from goalscene.execution.run import gps_grasps

    gs = load_goal_scene(seed_copy(tmp_path, ROWS))
    ranking = gps_grasps(None, gs.grasps)("spray1", gs.initial, False)
    assert ranking.grasps.hand_picked and set(np.round(ranking.widths, 3)) == {0.03, 0.09}
    assert not gps_grasps(None, gs.grasps)("pot", gs.initial, False).grasps.hand_picked  # its geometry lists none
