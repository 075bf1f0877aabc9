"""Grounding on synthetic configurations with known scene graphs, threshold cases, bad inputs."""

from __future__ import annotations

import dataclasses

import pytest
from _grounding_scenes import BLOCK, Z0, Config, configurations

from goalscene.domain.errors import PerceptionError, SceneFormatError, UnknownObjectError
from goalscene.domain.scenefile import load_goal_scene, read_problem_text
from goalscene.domain.types import Pose
from goalscene.perception.grounding import GroundingParams, RobotState, WarningKind, ground

CONFIGS = configurations()
UNSTABLE = {"leaning": {"a", "p"}, "overhang": {"a", "b"}}


def _ground(cfg: Config, tmp_path, poses=None, **kw):
    g = cfg.write(tmp_path / cfg.name)
    return ground(cfg.poses() if poses is None else poses, g, RobotState(holding=cfg.holding), **kw), g


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_known_scene_graph(name, tmp_path):
    cfg, holds, absent = CONFIGS[name]
    gp, _ = _ground(cfg, tmp_path)
    facts = {str(f) for f in gp.init}
    assert holds <= facts, holds - facts
    assert not (absent & facts), absent & facts
    # every movable in exactly one place
    for m in (n for n, o in cfg.objects.items() if o[0] == "movable"):
        places = [f for f in gp.init if (f.predicate in ("on", "in") and f.args[0] == m) or f.predicate == "has"]
        assert len([f for f in places if m in f.args]) == 1, (m, places)
    kinds = {w.kind for w in gp.warnings}
    if name in UNSTABLE:
        (w,) = [w for w in gp.warnings if w.kind is WarningKind.UNSTABLE]
        assert set(w.objects) >= UNSTABLE[name]
        assert WarningKind.IMPOSSIBLE not in kinds
    else:
        assert not gp.warnings, [str(w) for w in gp.warnings]


def test_decided_relations_carry_their_margins(tmp_path):
    gp, _ = _ground(CONFIGS["stack"][0], tmp_path)
    by_atom = {(r.predicate, r.args): r for r in gp.relations if r.holds}
    on_ab = by_atom[("on", ("a", "b"))]
    # exact contact: the margin is the full contact tolerance (the centre of mass is 25 mm inside)
    assert on_ab.margin == pytest.approx(GroundingParams().contact_tolerance, abs=1e-6)
    assert on_ab.unit == "m" and not on_ab.ambiguous
    assert by_atom[("pose", ("c", "q1"))].margin == pytest.approx(GroundingParams().slot_position_tolerance)
    assert ("free", ("q2",)) in by_atom


def _shifted(cfg: Config, name: str, dx=0.0, dz=0.0, dyaw=0.0) -> Config:
    typ, g, (x, y, z), (r, p, w) = cfg.objects[name]
    objects = {**cfg.objects, name: (typ, g, (x + dx, y, z + dz), (r, p, w + dyaw))}
    return dataclasses.replace(cfg, objects=objects)


def _ambiguous_about(gp, *names) -> bool:
    return any(w.kind is WarningKind.AMBIGUOUS and set(names) <= set(w.objects) for w in gp.warnings)


TOL = GroundingParams()


@pytest.mark.parametrize(
    "case,objects",
    [
        # a hovers exactly the contact tolerance above b
        (lambda c: _shifted(c, "a", dz=TOL.contact_tolerance), ("a", "b")),
        # a's centre of mass exactly over b's edge
        (lambda c: _shifted(c, "a", dx=0.025), ("a", "b")),
        # c exactly the slot tolerance away from its slot (and the stack with it)
        (
            lambda c: _shifted(
                _shifted(_shifted(c, "c", dx=TOL.slot_position_tolerance), "b", dx=TOL.slot_position_tolerance),
                "a",
                dx=TOL.slot_position_tolerance,
            ),
            ("c", "q1"),
        ),
    ],
)
def test_threshold_cases_are_ambiguous(case, objects, tmp_path):
    cfg = case(CONFIGS["stack"][0])
    gp, _ = _ground(cfg, tmp_path)
    assert _ambiguous_about(gp, *objects), [str(w) for w in gp.warnings]


def test_slot_occupancy_at_its_clearance_is_ambiguous(tmp_path):
    # the block's footprint ends exactly `slot_clearance` short of slot q2's footprint
    x = 0.3 - 0.05 - TOL.slot_clearance
    cfg = Config(
        "occ",
        BLOCK,
        {"a": ("movable", "block", (x, 0.0, 0.025), Z0)},
        {"q1": ("table", (x, 0.0, 0.0), 0.0, None), "q2": ("table", (0.3, 0.0, 0.0), 0.0, None)},
    )
    gp, _ = _ground(cfg, tmp_path)
    assert _ambiguous_about(gp, "q2", "a"), [str(w) for w in gp.warnings]
    far, _ = _ground(_shifted(cfg, "a", dx=-0.01), tmp_path / "far")
    assert not far.ambiguous


def test_rotation_by_the_symmetry_keeps_the_slot_and_a_quarter_turn_of_an_oblong_box_does_not(tmp_path):
    cube = Config("cube", BLOCK, {"a": ("movable", "block", (0.0, 0.0, 0.025), (0, 0, 1.5708))})
    cube.slots = {"q1": ("table", (0.0, 0.0, 0.0), 0.0, None)}
    assert "(pose a q1)" in {str(f) for f in _ground(cube, tmp_path)[0].init}
    brick = Config(
        "brick",
        {"brick": "box = [0.08, 0.04, 0.04]"},
        {"a": ("movable", "brick", (0.0, 0.0, 0.02), (0, 0, 1.5708))},
        {"q1": ("table", (0.0, 0.0, 0.0), 0.0, None)},
    )
    gp, _ = _ground(brick, tmp_path)
    assert "(pose a q1)" in {str(f) for f in gp.init}  # blocking its one slot, it still takes it ...
    (r,) = [r for r in gp.relations if r.predicate == "pose"]
    assert r.margin > TOL.slot_position_tolerance  # ... by the blocking rule (an overlap margin), not the angle test


def test_a_toppled_object_over_a_slot_does_not_take_it(tmp_path):
    """A brick on its side where a slot stands bricks upright covers the slot but does not stand in
    it: (pose a q1) would make a goal that wants it there hold (a spray bottle lying 22 cm from its
    slot did). It gets a pose of its own, and it blocks the slot."""
    lying = Config(
        "lying",
        {"brick": "box = [0.08, 0.04, 0.05]"},
        {"a": ("movable", "brick", (0.01, 0.0, 0.02), (1.5708, 0, 0))},
        {"q1": ("table", (0.0, 0.0, 0.0), 0.0, None)},
    )
    facts = {str(f) for f in _ground(lying, tmp_path)[0].init}
    assert "(pose a q1)" not in facts and "(pose a q-at-a)" in facts, facts
    assert "(free q1)" not in facts


def test_impossible_estimates_are_reported(tmp_path):
    stack = CONFIGS["stack"][0]
    floating, _ = _ground(_shifted(stack, "a", dz=0.05), tmp_path / "f")
    (w,) = [w for w in floating.warnings if w.kind is WarningKind.IMPOSSIBLE]
    assert "a" in w.objects and "floats" in w.message
    sunk, _ = _ground(_shifted(stack, "a", dz=-0.02), tmp_path / "s")
    assert any(w.kind is WarningKind.IMPOSSIBLE and {"a", "b"} <= set(w.objects) for w in sunk.warnings)


def _twins(tmp_path):
    cfg = Config(
        "twins",
        BLOCK,
        {
            "s1": ("movable", "block", (0.0, 0.0, 0.025), Z0),
            "s2": ("movable", "block", (0.2, 0.0, 0.025), Z0),
        },
        {"q1": ("table", (0.0, 0.0, 0.0), 0.0, None), "q2": ("table", (0.2, 0.0, 0.0), 0.0, None)},
    )
    g = cfg.write(tmp_path / "twins")
    sidecar = g.sidecar
    text = sidecar.read_text().replace(
        '[object.s1]\ngeometry = "block"', '[object.s1]\ngeometry = "block"\nmodel = "cube"'
    )
    sidecar.write_text(
        text.replace('[object.s2]\ngeometry = "block"', '[object.s2]\ngeometry = "block"\nmodel = "cube"')
    )
    return load_goal_scene(g.problem)


def test_same_model_objects_go_to_their_nearest_expected_poses(tmp_path):
    g = _twins(tmp_path)
    assert g.model_of("s1") == g.model_of("s2") == "cube"
    near_q2 = Pose.from_xyz_rpy((0.205, 0.0, 0.025))
    near_q1 = Pose.from_xyz_rpy((-0.004, 0.0, 0.025))
    gp = ground({"cube#1": near_q2, "cube#2": near_q1}, g)
    assert {"(pose s1 q1)", "(pose s2 q2)"} <= {str(f) for f in gp.init}
    assert not gp.warnings
    # a prior belief that puts s1 at q2 swaps them
    prior = {"s1": Pose.from_xyz_rpy((0.2, 0, 0.025)), "s2": Pose.from_xyz_rpy((0, 0, 0.025))}
    swapped = ground({"cube#1": near_q2, "cube#2": near_q1}, g, prior=prior)
    assert {"(pose s1 q2)", "(pose s2 q1)"} <= {str(f) for f in swapped.init}
    # equidistant: a close call
    mid = ground({"cube#1": Pose.from_xyz_rpy((0.1, 0.0, 0.025)), "cube#2": Pose.from_xyz_rpy((0.1, 0.3, 0.025))}, g)
    assert _ambiguous_about(mid, "s1", "s2")


def test_bad_inputs_name_the_problem(tmp_path):
    cfg = CONFIGS["stack"][0]
    g = cfg.write(tmp_path / "stack")
    with pytest.raises(UnknownObjectError, match="'z'") as err:
        ground({**cfg.poses(), "z": Pose.identity()}, g)
    assert err.value.exit_code == 6
    with pytest.raises(UnknownObjectError, match="'b'.*not in the estimate"):
        ground({k: v for k, v in cfg.poses().items() if k != "b"}, g)
    with pytest.raises(SceneFormatError, match="camera pose.*pose symbols"):
        ground(cfg.poses(), g, frame="support")
    with pytest.raises(UnknownObjectError, match="table"):
        ground(cfg.poses(), g, RobotState(holding="table"))
    with pytest.raises(ValueError, match="contact_tolerance"):
        GroundingParams(contact_tolerance=-1.0)


def test_written_problem_and_sidecar_read_back(tmp_path):
    cfg = CONFIGS["blocked-slot"][0]
    poses = {**cfg.poses(), "a": Pose.from_xyz_rpy((0.405, 0.003, 0.025), (0.0, 0.0, 0.05))}
    gp, _ = _ground(cfg, tmp_path, poses=poses)
    pddl, sidecar = gp.write(tmp_path / "out")
    back = load_goal_scene(pddl)
    assert set(back.init) == set(gp.init) == set(read_problem_text(pddl).init)
    assert set(back.goal) == set(gp.goal)
    assert back.perceived["a"].isclose(poses["a"], atol=1e-6)
    assert back.initial.get("a").T_world_object.isclose(back.T_world_at("a", "q3"), atol=1e-6)  # the slot pose
    assert back.slot_sizes["q1"] == (0.06, 0.06) and back.frame == "world"
    near = CONFIGS["near-slot"][0]
    tilted = {"a": Pose.from_xyz_rpy((0.1, 0.01, 0.0255), (0.02, -0.01, 0.3))}
    gp, _ = _ground(near, tmp_path / "near", poses=tilted)
    back = load_goal_scene(gp.write(tmp_path / "near-out")[0])
    assert set(back.init) == set(gp.init) and "(pose a q-at-a)" in {str(f) for f in back.init}
    assert back.poses["q-at-a"].isclose(gp.new_poses["q-at-a"], atol=1e-6)
    T = back.poses["q-at-a"]  # upright: on the table top under the object, its yaw
    assert T.translation == pytest.approx([0.1, 0.01, 0.0]) and T.rotation[2, 2] == pytest.approx(1.0)
    assert back.perceived["a"].isclose(tilted["a"], atol=1e-6)


def test_robot_state_names_are_checked(tmp_path):
    cfg = CONFIGS["stack"][0]
    g = cfg.write(tmp_path / "stack")
    with pytest.raises(UnknownObjectError, match="robot 'pr2'; valid: fetch"):
        ground(cfg.poses(), g, RobotState(name="pr2"))
    with pytest.raises(UnknownObjectError, match="'cup'"):
        ground(cfg.poses(), g, RobotState(holding="cup"))


def test_a_support_frame_estimate_puts_the_one_table_under_the_objects(tmp_path):
    """A world-frame goal scene without pose symbols grounds a support-plane estimate: its table's
    top becomes the plane z = 0, under the objects."""
    cfg = Config(
        "far",
        BLOCK,
        {"a": ("movable", "block", (1.0, 0.0, 0.775), Z0), "b": ("movable", "block", (1.0, 0.2, 0.775), Z0)},
    )
    g = cfg.write(tmp_path / "far")  # its table at z = -0.025: move it to the robot's 0.725
    text = g.sidecar.read_text().replace("xyz = [0.0, 0.0, -0.025]", "xyz = [1.0, 0.0, 0.725]")
    g.sidecar.write_text(text)
    g = load_goal_scene(g.problem)
    on_plane = {"a": Pose.from_xyz_rpy((0.02, -0.1, 0.025)), "b": Pose.from_xyz_rpy((-0.05, 0.1, 0.025))}
    gp = ground(on_plane, g, frame="support")
    assert {"(on a table)", "(on b table)", "(clear a)", "(clear b)"} <= {str(f) for f in gp.init}
    assert not gp.warnings and gp.frame == "support"
    table = gp.world.get("table").T_world_object.translation
    assert table[2] == pytest.approx(-0.025) and table[:2] == pytest.approx([-0.015, 0.0])


def test_half_inside_a_dish_is_ambiguous(tmp_path):
    """A cup on the floor of a dish whose rim (plus the interior slack) is at the cup's
    mid-height: half its volume inside."""
    dish = "open_cylinder = { radius = 0.08, height = 0.040, wall = 0.005 }"
    cfg = Config(
        "dish",
        {"cup": "cylinder = [0.03, 0.08]", "dish": dish},
        {"d": ("container", "dish", (0.0, 0.0, 0.020), Z0), "m": ("movable", "cup", (0.0, 0.0, 0.045), Z0)},
    )
    gp, _ = _ground(cfg, tmp_path)
    assert _ambiguous_about(gp, "m", "d"), [str(w) for w in gp.warnings]
    (r,) = [r for r in gp.relations if r.predicate == "in"]
    assert abs(r.margin) < TOL.fraction_band and r.unit == "share" and r.ambiguous


@pytest.mark.parametrize("dx", [0.7, -0.7])
def test_object_off_every_support_is_an_impossible_estimate_not_an_on_fact(dx, tmp_path):
    # a pushed off the 1 m table, 0.7 m from the stack: its footprint overlaps nothing below it
    cfg = _shifted(CONFIGS["stack"][0], "a", dx=dx)
    with pytest.raises(PerceptionError, match=r"impossible pose estimate: a is off every support") as err:
        _ground(cfg, tmp_path)
    assert err.value.exit_code == 12
    # at the table's edge (its footprint still overlapping the table's), it is grounded on the table
    edge, _ = _ground(_shifted(CONFIGS["stack"][0], "a", dx=0.51 if dx > 0 else -0.51), tmp_path / "edge")
    assert "(on a table)" in {str(f) for f in edge.init}


def test_two_estimates_sunk_into_each_other_are_never_each_on_the_other(tmp_path):
    # two 1 cm plates 2 mm apart in height: each one's bottom is within the contact tolerance of the
    # other's top, but only the higher one can rest on the lower
    cfg = Config(  # the goal scene has them apart on the table; the estimate sinks them into each other
        "sunk",
        {"plate": "box = [0.1, 0.1, 0.01]"},
        {"a": ("movable", "plate", (0.0, 0.0, 0.005), Z0), "b": ("movable", "plate", (0.0, 0.2, 0.005), Z0)},
    )
    sunk = {"a": Pose.from_xyz_rpy([0.0, 0.0, 0.03]), "b": Pose.from_xyz_rpy([0.0, 0.0, 0.032])}
    gp, _ = _ground(cfg, tmp_path, poses=sunk)
    on = {f.args for f in gp.init if f.predicate == "on"}
    assert ("b", "a") in on and ("a", "b") not in on, on
