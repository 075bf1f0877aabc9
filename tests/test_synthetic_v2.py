"""The v2 synthetic benchmark: the fixed mix holds on the generated set, the labels are right on
constructed cases, the sensor models behave as specified, seeds reproduce, v1 is untouched."""

import numpy as np
import pytest
import trimesh

from goalscene.domain.types import CameraIntrinsics, Pose
from goalscene.perception import synthetic_v2 as v2
from goalscene.perception.synthetic import PRIMESENSE, _look_at, synthetic_frame
from goalscene.perception.synthetic_v2_render import cast, raycaster, view_stats
from goalscene.perception.synthetic_v2_sensors import SENSORS, degrade_kinect, projector_shadow
from goalscene.perception.synthetic_v2_tabletop import support_labels

K = CameraIntrinsics(200.0, 200.0, 79.5, 59.5, 160, 120)


def _world(*boxes):
    """(vertices, faces) of boxes given as (extents, centre), then a table at z = 0."""
    out = []
    for ext, c in boxes:
        m = trimesh.creation.box(extents=ext)
        m.apply_translation(c)
        out.append((m.vertices, m.faces))
    out.append((np.array([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0.0]]), np.array([[0, 1, 2], [0, 2, 3]])))
    return out


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    return v2.v2_scenes(10, 0, tmp_path_factory.mktemp("v2"), image_scale=0.25)


def test_the_recipes_fix_the_mix_the_issue_asks_for():
    r = v2.RECIPES
    assert len(r) == 10
    assert sum(x.occluded for x in r) == 3 and sum(x.distractors[1] > 0 for x in r) == 3
    assert sum(x.border for x in r) == 2 and sum(x.objects[0] >= 6 for x in r) == 2
    assert all(x.distractors[0] >= 1 for x in r if x.distractors[1] > 0)
    assert {x.sensor for x in r} == set(SENSORS) and any(x.container for x in r)


def test_the_generated_set_has_the_mix_it_claims(scenes):
    labels = [lab for _, _, lab in scenes]
    n = len(labels)
    assert sum(lab.occluded for lab in labels) >= 0.3 * n
    assert sum(lab.distractors > 0 for lab in labels) == 0.3 * n
    assert sum(lab.border for lab in labels) == 0.2 * n
    assert sum(6 <= len(lab.objects) <= 8 for lab in labels) == 0.2 * n
    assert all(2 <= len(lab.objects) <= 8 for lab in labels)
    for (_, frame, lab), recipe in zip(scenes, v2.RECIPES, strict=True):
        assert lab.recipe == recipe.name and lab.border == recipe.border
        vis = [o.visible_fraction for o in lab.objects]
        assert min(vis) >= v2.MIN_VISIBLE
        if not recipe.occluded and not recipe.allow_occlusion:
            assert min(vis) >= v2.HEAVY_OCCLUSION
        # the frame knows the modelled objects only, with the same labels
        assert list(frame.ground_truth) == [o.name for o in lab.objects] == list(frame.model_paths)
        assert all(frame.object_info[o.name].visible_fraction == o.visible_fraction for o in lab.objects)
        assert not any(name.startswith(("distractor", "container")) for name in frame.ground_truth)
        if recipe.container:
            assert lab.container and any(o.in_container for o in lab.objects)
    assert any(o.stacked for lab in labels for o in lab.objects)
    assert any(o.size > 0.15 for lab in labels for o in lab.objects)  # tall objects are in the mix


def test_visible_fraction_of_a_half_hidden_box():
    # camera 1 m in front of a 10 cm cube (looking along +y); a thin slab 0.7 m away hides its right half
    a = ((0.1, 0.1, 0.1), (0.0, 0.0, 0.05))
    slab = ((0.05 * 0.7 / 0.95 * 2, 0.01, 0.15), (0.05 * 0.7 / 0.95, -0.3, 0.075))
    world = _world(a, slab)
    T_wc = _look_at(np.array([0.0, -1.0, 0.05]), np.array([0.0, 0.0, 0.05]))
    scene = raycaster(world)
    view = view_stats(scene, [raycaster([w]) for w in world[:2]], K, T_wc)
    assert view.visible[0] == pytest.approx(0.5, abs=0.06) and view.visible[1] == pytest.approx(1.0, abs=1e-9)
    assert not view.truncated.any()


def test_a_box_cut_by_the_right_border():
    world = _world(((0.1, 0.1, 0.1), (0.0, 0.0, 0.05)))
    T_wc = _look_at(np.array([0.0, -1.0, 0.05]), np.array([0.0, 0.0, 0.05]))
    view = view_stats(raycaster(world), [raycaster(world[:1])], K, T_wc)
    assert not view.truncated[0] and view.visible[0] == pytest.approx(1.0)
    # pan the camera so that the cube's centre lands on the right border: about half of it is cut
    a = -np.arctan((K.width - 0.5 - K.cx) / K.fx)
    c, s = np.cos(a), np.sin(a)
    T_wc = T_wc @ Pose.from_rt(np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), np.zeros(3))
    view = view_stats(raycaster(world), [raycaster(world[:1])], K, T_wc)
    assert view.truncated[0] and view.visible[0] == pytest.approx(0.5, abs=0.05)


def test_stacked_and_in_container_labels():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1)).vertices
    pts = {
        "on_table": box + [0, 0, 0.05],
        "on_top": box + [0, 0, 0.15],
        "in_box": box + [0.5, 0, 0.055],  # on the container's 5 mm floor
        "beside": box + [0.8, 0, 0.05],
    }
    inner = (np.array([0.43, -0.07]), np.array([0.57, 0.07]), 0.06)
    stacked, inside = support_labels(pts, inner, floor=0.005)
    assert stacked == {"on_top"} and inside == {"in_box"}


def test_projector_shadow_lies_beside_a_box_on_the_far_side_from_the_projector():
    world = _world(((0.1, 0.1, 0.2), (0.0, 0.0, 0.1)))
    T_wc = Pose.from_xyz_rpy([0, 0, 1.0], [np.pi, 0, 0])  # 1 m up, looking down; camera x = world x
    scene = raycaster(world)
    depth, _ = cast(scene, K, T_wc)
    shadow = projector_shadow(scene, depth, K, T_wc, baseline=0.075)
    row = shadow[int(K.cy)]
    u = np.arange(K.width)
    # the projector at x = +7.5 cm: on the table, x in (-8.1, -6.25) cm is lit by nobody and seen by the camera
    x = (u - K.cx) / K.fx * 1.0
    assert np.all(row[(x < -0.0825) | (x > -0.061)] == 0)
    assert 3 <= row[(x > -0.085) & (x < -0.06)].sum() <= 5


def test_kinect_v1_depth_is_quantised_in_disparity_and_millimetres():
    rng = np.random.default_rng(0)
    d = degrade_kinect(np.full((120, 160), 1.0, np.float32), rng)
    mm = d[d > 0] * 1000
    assert np.allclose(mm, np.round(mm), atol=1e-3)
    steps = np.diff(np.unique(np.round(mm)))
    assert np.median(steps) == pytest.approx(1000 * 0.125 / (580 * 0.075), abs=1.0)  # about 2.9 mm
    assert 0.01 < np.mean(d == 0) < 0.2


def test_same_seed_same_scene_and_labels_round_trip(tmp_path):
    r = v2.RECIPES[7]
    a, la = v2.synthetic_frame_v2(np.random.default_rng([2, 5, 7]), tmp_path / "a", r, image_scale=0.25)
    b, lb = v2.synthetic_frame_v2(np.random.default_rng([2, 5, 7]), tmp_path / "b", r, image_scale=0.25)
    c, _ = v2.synthetic_frame_v2(np.random.default_rng([2, 6, 7]), tmp_path / "c", r, image_scale=0.25)
    assert np.array_equal(a.depth, b.depth) and la == lb and not np.array_equal(a.depth, c.depth)
    assert v2.SceneLabels.from_dict(la.to_dict()) == la


def test_v1_scenes_are_as_they_were(tmp_path):
    """Seed 0 of the v1 generator, pinned: v2 draws from its own module and seed stream."""
    f = synthetic_frame(np.random.default_rng(0), tmp_path, intrinsics=PRIMESENSE.scaled(0.5))
    assert list(f.ground_truth) == ["box_0", "cylinder_1", "box_2", "cylinder_3", "box_4"]
    assert np.allclose(f.ground_truth["box_0"].translation, [0.06850381, 0.019744174, 0.713590558], atol=1e-7)
    assert np.allclose(f.ground_truth["box_4"].translation, [-0.032235737, -0.153785359, 0.626978142], atol=1e-7)
