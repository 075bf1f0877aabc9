"""Goal-scene sidecars: the shipped ones load and agree with their problems; bad ones name the field."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from goalscene.domain.errors import InputFileError, PDDLSyntaxError, SceneFormatError, UnknownObjectError
from goalscene.domain.pddl_reader import line_of
from goalscene.domain.scenefile import Fact, load_goal_scene, read_sexprs
from goalscene.domain.types import ObjectRole
from goalscene.problems import PROBLEMS_DIR, shipped_scenes


@pytest.mark.parametrize("scene", sorted(shipped_scenes()))
def test_shipped_scene_loads_consistently(scene):
    g = load_goal_scene(PROBLEMS_DIR / f"{scene}.pddl")
    init = {str(f) for f in g.init}
    for obj, q in (f.args for f in g.init if f.predicate == "pose"):
        assert g.initial.get(obj).T_world_object.isclose(g.T_world_at(obj, q), atol=1e-3)
    for o in g.initial.objects:
        assert f"(geom {o.name} " in " ".join(init)
    assert g.goal and all(isinstance(f, Fact) for f in g.goal)


def test_seed_scene_contents():
    g = load_goal_scene(PROBLEMS_DIR / "seed.pddl")
    assert set(g.initial.names) == {"table", "spray1", "spray2", "pot"}
    assert g.initial.get("table").role is ObjectRole.SURFACE
    assert g.initial.get("pot").geometry.mesh.is_file()
    assert Fact("pose", ("pot", "q-spray1")) in g.goal
    # An object resting in a slot stands with its lowest point on the slot: table top 0.75 m.
    import trimesh

    mesh = trimesh.load(g.initial.get("pot").geometry.mesh, force="mesh")
    lowest = g.T_world_at("pot", "q-left").apply(mesh.vertices)[:, 2].min()
    assert lowest == pytest.approx(0.75, abs=1e-6)


def test_container_scene_roles():
    g = load_goal_scene(PROBLEMS_DIR / "container.pddl")
    assert g.initial.get("bin").role is ObjectRole.CONTAINER
    assert set(g.goal) == {Fact("in", ("mug", "bin")), Fact("in", ("can", "bin"))}


def _copy(tmp_path, scene="seed"):
    for suffix in (".pddl", ".scene.toml"):
        shutil.copy(PROBLEMS_DIR / f"{scene}{suffix}", tmp_path / f"{scene}{suffix}")
    shutil.copytree(PROBLEMS_DIR / "meshes", tmp_path / "meshes")
    return tmp_path / f"{scene}.pddl", tmp_path / f"{scene}.scene.toml"


@pytest.mark.parametrize(
    "old,new,error,field",
    [
        ("xyz = [0.70, 0.20, 0.875]", "xzy = [0.70, 0.20, 0.875]", SceneFormatError, "'xzy'"),
        ("xyz = [0.70, 0.20, 0.875]", "xyz = [0.70, 0.20]", SceneFormatError, "object.spray1.xyz"),
        ("xyz = [0.70, 0.20, 0.875]", "xyz = [0.70, 0.20, 0.95]", SceneFormatError, "object.spray1"),
        ("[pose.q-right]\nxyz = [0.95, -0.35, 0.75]\nrpy = [0.0, 0.0, -1.5708]", "", SceneFormatError, "pose.q-right"),
        (
            'mesh = "meshes/watering_pot.stl"',
            'mesh = "meshes/nope.stl"',
            InputFileError,  # a missing file: exit 3, the field named
            "geometry.watering-pot.mesh",
        ),
        (
            'mesh = "meshes/watering_pot.stl"',
            "cylinder = [0.07, -0.2]",
            SceneFormatError,
            "geometry.watering-pot.cylinder",
        ),
        ('geometry = "watering-pot"', 'geometry = "spray-bottle"', SceneFormatError, "object.pot.geometry"),
        ('geometry = "watering-pot"', 'geometry = "kettle"', UnknownObjectError, "object.pot.geometry"),
        (
            "[object.pot]",
            '[object.pan]\ngeometry = "watering-pot"\nxyz = [0, 0, 0]\n[object.pot]',
            UnknownObjectError,
            "object.pan",
        ),
        ("[pose.q-left]", "[pose.q-nowhere]\nxyz = [0, 0, 0]\n[pose.q-left]", UnknownObjectError, "pose.q-nowhere"),
        ("[geometry.tabletop]", 'colour = "red"\n[geometry.tabletop]', SceneFormatError, "'colour'"),
        ("[object.spray1]", "[object.spray1\n", SceneFormatError, "TOML"),
        # a free slot metres below its table, beside it, or far above it
        (
            "xyz = [0.95, 0.35, 0.75]",
            "xyz = [0.95, 0.35, -2.25]",
            SceneFormatError,
            "pose.q-left: .* on table.* along z",
        ),
        (
            "xyz = [0.95, 0.35, 0.75]",
            "xyz = [0.95, 0.9, 0.75]",
            SceneFormatError,
            "pose.q-left: .* on table.* along y",
        ),
        ("xyz = [0.95, 0.35, 0.75]", "xyz = [0.95, 0.35, 1.2]", SceneFormatError, "pose.q-left: .* on table.* along z"),
        (
            "xyz = [0.95, 0.35, 0.75]",
            "xyz = [0.95, 0.35, 0.95]",
            SceneFormatError,
            r"q-left: .* 0\.200 m above table's top",
        ),
        (
            "xyz = [0.95, 0.35, 0.75]",
            "xyz = [0.95, 0.35, 0.70]",
            SceneFormatError,
            r"q-left: .* 0\.050 m below table's top",
        ),
        (
            "xyz = [0.95, 0.35, 0.75]",
            "xyz = [0.71, 0.21, 0.75]",
            SceneFormatError,
            r"\(free q-left\), but object\.spray1 stands",
        ),
        (
            "rpy = [0.0, 0.0, 1.5708]",
            "rpy = [0.0, 0.0, 90]",
            SceneFormatError,
            r"pose\.q-left\.rpy: .* look like degrees",
        ),
    ],
)
def test_bad_sidecar_names_the_field(tmp_path, old, new, error, field):
    problem, sidecar = _copy(tmp_path)
    text = sidecar.read_text()
    assert old in text
    sidecar.write_text(text.replace(old, new, 1))
    with pytest.raises(error) as err:
        load_goal_scene(problem)
    assert re.search(field, str(err.value))


def test_object_without_sidecar_entry(tmp_path):
    problem, sidecar = _copy(tmp_path)
    text = sidecar.read_text()
    start = text.index("[object.spray2]")
    sidecar.write_text(text[:start] + text[text.index("[object.pot]") :])
    with pytest.raises(SceneFormatError, match="object.spray2"):
        load_goal_scene(problem)


def test_init_must_place_each_movable_once(tmp_path):
    problem, _ = _copy(tmp_path)
    problem.write_text(problem.read_text().replace("(on spray2 table) ", ""))
    with pytest.raises(SceneFormatError, match="spray2") as caught:
        load_goal_scene(problem)
    assert str(caught.value).startswith(f"{problem}: :init must put movable 'spray2' in exactly one place")


def test_unknown_object_in_goal(tmp_path):
    problem, _ = _copy(tmp_path)
    problem.write_text(problem.read_text().replace("(pose pot q-spray1)", "(pose pot q-moon)"))
    with pytest.raises(UnknownObjectError, match="q-moon"):
        load_goal_scene(problem)


def test_sexpr_reader_reports_unbalanced_parentheses():
    top = read_sexprs("(a (B c) ; comment )\n d)")
    assert top == [["a", ["b", "c"], "d"]] and [top[0][0].line, top[0][2].line] == [1, 2]
    import copy
    import pickle

    assert [copy.deepcopy(top)[0][2].line, pickle.loads(pickle.dumps(top))[0][2].line] == [2, 2]
    with pytest.raises(PDDLSyntaxError, match="line 1: .* never closed"):
        read_sexprs("(a\n (b c)", "x.pddl")
    with pytest.raises(PDDLSyntaxError, match="unexpected"):
        read_sexprs("(a))", "x.pddl")
    with pytest.raises(PDDLSyntaxError, match=r"x.pddl: PDDL names .*'b\.c' on line 2"):
        read_sexprs("(a\n (b.c))", "x.pddl")


def test_a_movable_in_millimetres_is_named(tmp_path):
    """A mesh file (or a size) in millimetres makes a movable metres across: said so at load, not as
    an object that does not rest at its slot."""
    import trimesh

    problem, sidecar = _copy(tmp_path)
    mesh = trimesh.load(tmp_path / "meshes" / "spray_bottle.stl")
    mesh.apply_scale(1000.0)
    mesh.export(tmp_path / "meshes" / "spray_bottle.stl")
    with pytest.raises(SceneFormatError, match=r"object.spray1: its mesh file is 90 x 70 x 250 m across.*millimetres"):
        load_goal_scene(problem)
    mesh.apply_scale(0.0039)  # 0.98 m tall: large, but a size a movable may have (a new file: meshes are cached)
    mesh.export(tmp_path / "meshes" / "tall_bottle.stl")
    sidecar.write_text(sidecar.read_text().replace("spray_bottle.stl", "tall_bottle.stl"))
    with pytest.raises(SceneFormatError, match="not resting"):  # the slots do not fit it; the size passes
        load_goal_scene(problem)


@pytest.mark.parametrize(
    "bin_geometry,error",
    [
        ("open_box = { outer = [0.30, 0.20, 0.12], wall = 0.01 }", None),  # as shipped: 28 x 18 cm inside
        (
            "open_box = { outer = [0.30, 0.095, 0.12], wall = 0.01 }",
            r"mug's footprint \(8.0 x 8.0 cm\).*\(7.5 x 28.0 cm\)",
        ),
        ("open_box = { outer = [0.30, 0.10, 0.12], wall = 0.01 }", None),  # 8 cm inside: the 8 cm mug just fits
        ("open_cylinder = { radius = 0.045, height = 0.12, wall = 0.01 }", r"mug's footprint.*\(7.0 cm across\)"),
        ("open_cylinder = { radius = 0.05, height = 0.12, wall = 0.01 }", None),
    ],
)
def test_a_goal_container_too_small_for_its_object_is_named(tmp_path, bin_geometry, error):
    """The goal puts a mug (8 cm across) and a can in the bin: a bin whose interior cannot take the
    mug's footprint is named at load, not after a run's motions fail."""
    problem, sidecar = _copy(tmp_path, "container")
    text = sidecar.read_text()
    shipped = "open_box = { outer = [0.30, 0.20, 0.12], wall = 0.01 }"
    assert shipped in text
    text = text.replace(shipped, bin_geometry)
    if "cylinder" in bin_geometry:  # both slots near the bin's centre, as a round bin would have them
        text = text.replace("xyz = [0.88, 0.30, 0.76]", "xyz = [0.94, 0.30, 0.76]").replace(
            "xyz = [1.02, 0.30, 0.76]", "xyz = [0.96, 0.30, 0.76]"
        )
    sidecar.write_text(text)
    if error is None:
        assert load_goal_scene(problem).goal
    else:
        with pytest.raises(SceneFormatError, match=f"the goal puts mug in bin, but {error}"):
            load_goal_scene(problem)


def test_a_container_slot_beyond_its_interior_is_named(tmp_path):
    """A (pose-in q bin) slot over the bin's wall or just beyond it (within the 5 cm a table's slot
    may overhang) is refused at load: it is not in the bin. Over the interior's edge it is fine."""
    problem, sidecar = _copy(tmp_path, "container")
    text = sidecar.read_text()
    for y, error in ((0.38, None), (0.394, None), (0.41, "outside its interior .*interior \\+-14.0 x \\+-9.0 cm")):
        sidecar.write_text(text.replace("xyz = [0.88, 0.30, 0.76]", f"xyz = [0.95, {y}, 0.76]"))
        if error is None:
            load_goal_scene(problem)
        else:
            with pytest.raises(SceneFormatError, match=f"pose.bin-q1: :init puts the slot in bin, but it lies {error}"):
                load_goal_scene(problem)


@pytest.mark.parametrize(
    "goal,init_less,why",
    [
        ("(on a b) (on b a)", "", "the on facts form a cycle: a on b on a"),
        ("(on a b) (on b c) (on c a)", "", "the on facts form a cycle: a on b on c on a"),
        ("(on a b) (on a c)", "", "(on a b) and (on a c) put a in two places"),
        ("(pose a q2) (pose b q2)", "", "(pose a q2) and (pose b q2) put two objects in slot q2"),
        ("(on a c)", "(flat-top wide)", "(on a c) stands a on c, whose shape wide is not flat-top"),
    ],
)
def test_a_goal_no_scene_can_hold_says_why(tmp_path, goal, init_less, why):
    """The planner would only say 'unreachable' (exit 7); the load names the reason."""
    from goalscene.domain.errors import UnsolvableGoalError

    problem = tmp_path / "stack2.pddl"
    for suffix in (".pddl", ".scene.toml"):
        shutil.copy(PROBLEMS_DIR / f"stack2{suffix}", tmp_path / f"stack2{suffix}")
    text = problem.read_text().replace("(on a b)\n  ))", f"{goal}\n  ))")
    problem.write_text(text.replace(init_less, "") if init_less else text)
    with pytest.raises(UnsolvableGoalError, match=re.escape(f"{problem}: the goal cannot hold: {why}")):
        load_goal_scene(problem)
    problem.write_text(text.replace(f"{goal}\n  ))", "(on a b) (pose c q2)\n  ))"))  # a scene: no false alarm
    assert len(load_goal_scene(problem).goal) == 2


@pytest.mark.parametrize(
    "scene,old,new,why",
    [
        ("box-on-can", "(on b table) (pose b q4)", "(on b m)", r":init says \(clear m\) but also \(on b m\)"),
        (
            "container",
            "(pose mug q-mug)",
            "(pose mug bin-q1)",
            r"\(on mug table\) and \(pose mug bin-q1\), so \(pose-on bin-q1 table\), but \(pose-in bin-q1 bin\)",
        ),
    ],
)
def test_init_facts_that_contradict_each_other_are_named(tmp_path, scene, old, new, why):
    """Before the geometry's checks (which blamed a pose or a height): the facts themselves disagree."""
    problem, _ = _copy(tmp_path, scene)
    text = problem.read_text()
    assert old in text
    problem.write_text(text.replace(old, new, 1))
    with pytest.raises(SceneFormatError, match=why):
        load_goal_scene(problem)


def test_a_sphere_is_never_flat_top(tmp_path):
    problem, sidecar = _copy(tmp_path, "stack2")
    sidecar.write_text(sidecar.read_text().replace("box = [0.0500, 0.0500, 0.0500]", "sphere = [0.025]", 1))
    with pytest.raises(SceneFormatError, match=r":init says \(flat-top block\), but block is a sphere"):
        load_goal_scene(problem)


def test_an_empty_list_keeps_its_line(tmp_path):
    """An empty `()` holds no token, so its place is the line its '(' opened on: both the goal-scene
    loader and the planner front end name it (they said "line 0" or nothing)."""
    import copy
    import pickle

    from goalscene.planner.planning import load_task

    top = read_sexprs("(a\n ()\n (b))")
    assert top == [["a", [], ["b"]]] and [line_of(top[0][1]), line_of(top[0][2])] == [2, 3]
    assert [line_of(copy.deepcopy(top)[0][1]), line_of(pickle.loads(pickle.dumps(top))[0][1])] == [2, 2]
    problem, _ = _copy(tmp_path)
    text = problem.read_text()
    goal_line = text[: text.index("(:goal")].count("\n") + 1
    problem.write_text(text.replace("(:goal (and", "(:goal (and\n ()", 1))
    for read, words in ((load_goal_scene, "expected an atom"), (load_task, "expected a formula")):
        with pytest.raises(PDDLSyntaxError, match=rf"line {goal_line + 1}: :goal: {words}, got \(\)"):
            read(problem)


_OPEN_INIT = """(define (problem p) (:domain tabletop)
  (:objects a - movable)
  (:init (handempty fetch)
    (on a table) (clear a)
  (:goal (on a table)))
"""


def test_an_unclosed_section_is_placed_by_the_next_section_keyword(tmp_path):
    """The PDDL reader (the goal-scene loader's and the planner front end's) points at the line
    before which a ')' is missing, not only at (define ...), the list left open at the end."""
    from goalscene.planner.planning import load_task

    hint = r"line 1: '\(' is never closed; a '\)' is likely missing before line 5, where \(:goal opens inside \(:init$"
    with pytest.raises(PDDLSyntaxError, match=hint):
        read_sexprs(_OPEN_INIT, "p.pddl")
    with pytest.raises(PDDLSyntaxError, match=r"never closed$"):  # no section after the slip: no hint
        read_sexprs(_OPEN_INIT.replace("(:goal (on a table))", ""), "p.pddl")
    (tmp_path / "p.pddl").write_text(_OPEN_INIT)
    for read in (load_goal_scene, load_task):  # both stages read with it
        with pytest.raises(PDDLSyntaxError, match=hint):
            read(tmp_path / "p.pddl")


def test_an_atom_left_open_is_placed_by_the_next_list_inside_it():
    """An atom of :init or :goal holds names only, so a list opening inside one is where a ')' is
    missing (the hint pointed at the next section instead); lists inside connectives, quantifiers
    and `=` are PDDL and give no such hint."""
    slip = _OPEN_INIT.replace("(on a table) (clear a)\n", "(on a table\n (clear a))\n")
    with pytest.raises(PDDLSyntaxError, match=r"before line 5, where \(clear opens inside \(on a table of \(:init$"):
        read_sexprs(slip, "p.pddl")
    goal_slip = _OPEN_INIT.replace("(clear a)\n", "(clear a))\n").replace(
        "(:goal (on a table)))", "(:goal (on a\n (b)))"
    )
    with pytest.raises(PDDLSyntaxError, match=r"before line 6, where \(b opens inside \(on a of \(:goal$"):
        read_sexprs(goal_slip, "p.pddl")
    nested = "(define (problem p)\n (:init (= (total-cost) 0)\n (:goal (forall (?x - t) (and (not (on ?x a)))))"
    with pytest.raises(PDDLSyntaxError, match=r"never closed; a '\)' is likely missing before line 3, where \(:goal"):
        read_sexprs(nested, "p.pddl")


@pytest.mark.parametrize("scene", ["container", "rearrange10"])
def test_pddl_writer_round_trip(tmp_path, scene):
    """A problem written with UP's PDDLWriter reads back with the same objects, init and goal,
    and writing it again gives the same text."""
    from unified_planning.io import PDDLReader, PDDLWriter

    from goalscene.planner import load_problem

    def facts(p):
        return {str(k) for k, v in p.initial_values.items() if v.bool_constant_value()}

    original = load_problem(PROBLEMS_DIR / f"{scene}.pddl")
    texts = []
    problem = original
    for i in range(2):
        writer = PDDLWriter(problem)
        writer.write_domain(str(tmp_path / f"d{i}.pddl"))
        writer.write_problem(str(tmp_path / f"p{i}.pddl"))
        texts.append(((tmp_path / f"d{i}.pddl").read_text(), (tmp_path / f"p{i}.pddl").read_text()))
        problem = PDDLReader().parse_problem(str(tmp_path / f"d{i}.pddl"), str(tmp_path / f"p{i}.pddl"))
        assert {(o.name, o.type.name) for o in problem.all_objects} == {
            (o.name, o.type.name) for o in original.all_objects
        }
        assert facts(problem) == facts(original)
        assert {str(g) for g in problem.goals} == {str(g) for g in original.goals}
        assert {a.name: len(a.parameters) for a in problem.actions} == {
            a.name: len(a.parameters) for a in original.actions
        }
    assert texts[0][0].replace(texts[0][0].split()[2], "") == texts[1][0].replace(texts[1][0].split()[2], "")


def test_random_tower_scene_is_seeded():
    from goalscene.problems.towers import problem_text, random_scene

    a = problem_text(random_scene(8, np.random.default_rng(3)))
    b = problem_text(random_scene(8, np.random.default_rng(3)))
    c = problem_text(random_scene(8, np.random.default_rng(4)))
    assert a == b and a != c


# --- containers, model names, slot sizes, frames, perceived poses ---------------------------------


def test_container_scene_bin_is_an_open_box_with_walls_and_floor():
    from goalscene.domain.shapes import geometry_mesh, is_container
    from goalscene.domain.types import ShapeKind

    g = load_goal_scene(PROBLEMS_DIR / "container.pddl")
    bin_ = g.initial.get("bin").geometry
    assert bin_.kind is ShapeKind.OPEN_BOX and bin_.size == (0.30, 0.20, 0.12, 0.01) and is_container(bin_)
    mesh = geometry_mesh(bin_)
    assert np.allclose(mesh.bounds, [[-0.15, -0.10, -0.06], [0.15, 0.10, 0.06]])
    v = mesh.vertices  # nothing inside the cavity (inner walls at 0.14 / 0.09, floor top at -0.05)
    inside = (np.abs(v[:, 0]) < 0.14 - 1e-9) & (np.abs(v[:, 1]) < 0.09 - 1e-9) & (v[:, 2] > -0.05 + 1e-9)
    assert not inside.any()
    # its slots lie on its floor: 1 cm above the table top
    assert g.poses["bin-q1"].translation[2] == pytest.approx(g.initial.get("bin").T_world_object.translation[2] - 0.05)
    assert g.slot_sizes["bin-q1"] == (0.12, 0.16)


def test_open_cylinder_mesh():
    from goalscene.domain.shapes import geometry_mesh
    from goalscene.domain.types import Geometry

    mesh = geometry_mesh(Geometry("open_cylinder", (0.1, 0.08, 0.005)))
    assert np.allclose(mesh.bounds, [[-0.1, -0.1, -0.04], [0.1, 0.1, 0.04]], atol=1e-9)
    radial = np.linalg.norm(mesh.vertices[:, :2], axis=1)
    assert not np.any((radial < 0.095 - 1e-9) & (mesh.vertices[:, 2] > -0.035 + 1e-9))


@pytest.mark.parametrize(
    "old,new,error,field",
    [
        ("cylinder = [0.04, 0.10]", "open_box = { outer = [0.1, 0.1], wall = 0.01 }", SceneFormatError, "outer"),
        ("cylinder = [0.04, 0.10]", "open_box = { outer = [0.1, 0.1, 0.1] }", SceneFormatError, "'wall'"),
        ("cylinder = [0.04, 0.10]", "open_box = { outer = [0.1, 0.1, 0.1], wall = 0.06 }", SceneFormatError, "wall"),
        (
            "cylinder = [0.04, 0.10]",
            "open_cylinder = { radius = 0.05, height = 0.1, lid = 1 }",
            SceneFormatError,
            "'lid'",
        ),
        ("cylinder = [0.04, 0.10]", "open_cylinder = [0.05, 0.1, 0.01]", SceneFormatError, "open_cylinder"),
        (
            "[pose.q-spare]\nsize = [0.10, 0.10]",
            "[pose.q-spare]\nsize = [0.10, -0.1]",
            SceneFormatError,
            "q-spare.size",
        ),
        (
            '[object.mug]\ngeometry = "mug-shape"',
            '[object.mug]\ngeometry = "mug-shape"\nmodel = 3',
            SceneFormatError,
            "mug.model",
        ),
        ("[geometry.tabletop]", 'frame = "camera"\n[geometry.tabletop]', SceneFormatError, "'frame'"),
        (
            "[geometry.tabletop]",
            "[perceived.pan]\nxyz = [0, 0, 0]\n[geometry.tabletop]",
            UnknownObjectError,
            "perceived.pan",
        ),
        ("xyz = [0.88, 0.30, 0.76]", "xyz = [0.88, 0.60, 0.76]", SceneFormatError, "pose.bin-q1: .* in bin"),
    ],
)
def test_bad_container_and_grounding_fields(tmp_path, old, new, error, field):
    problem, sidecar = _copy(tmp_path, "container")
    text = sidecar.read_text()
    assert old in text
    sidecar.write_text(text.replace(old, new, 1))
    with pytest.raises(error) as err:
        load_goal_scene(problem)
    assert re.search(field, str(err.value))


def test_model_names_frame_and_perceived_poses_load():
    g = load_goal_scene(PROBLEMS_DIR / "ycbv_stack.pddl")
    assert g.frame == "support"
    assert g.model_of("gelatin") == "009_gelatin_box" and g.model_of("table") == "table"
    assert not g.perceived
    seed = load_goal_scene(PROBLEMS_DIR / "seed.pddl")
    assert seed.frame == "world" and seed.model_of("spray1") == "spray1" and not seed.slot_sizes


def _b_on_m(tmp_path, dy: float):
    """box-on-can with b moved from its slot onto m in :init, its centre `dy` [m] sideways of m's."""
    problem, sidecar = _copy(tmp_path, "box-on-can")
    problem.write_text(problem.read_text().replace("(on b table) (pose b q4)", "(on b m)").replace("(clear m)", ""))
    text = sidecar.read_text()
    old = "[object.b]\ngeometry"
    assert old in text and "xyz = [0.6200, 0.0600, 0.7750]" in text
    sidecar.write_text(text.replace("xyz = [0.6200, 0.0600, 0.7750]", f"xyz = [0.6200, {-0.06 + dy}, 0.9]"))
    return problem


def test_on_in_init_needs_the_object_over_its_support(tmp_path):
    (tmp_path / "over").mkdir()
    g = load_goal_scene(_b_on_m(tmp_path / "over", 0.0))
    assert Fact("on", ("b", "m")) in g.init
    (tmp_path / "far").mkdir()
    with pytest.raises(SceneFormatError, match=r"object\.b: .*\(on b m\).*not over m's footprint"):
        load_goal_scene(_b_on_m(tmp_path / "far", 0.8))


@pytest.mark.parametrize("formula", ["(not (pose pot q-spray1))", "(or (pose pot q-spray1) (pose pot q-left))"])
def test_goal_connectives_with_a_sidecar_are_rejected_with_their_line(tmp_path, formula):
    problem, _ = _copy(tmp_path)
    text = problem.read_text()
    assert "(pose pot q-spray1)" in text
    problem.write_text(text.replace("(pose pot q-spray1)", formula, 1))
    line = next(i for i, s in enumerate(problem.read_text().splitlines(), 1) if formula in s)
    with pytest.raises(PDDLSyntaxError, match=rf"line {line}: :goal: expected an atom, got \({formula.split()[0][1:]}"):
        load_goal_scene(problem)


def test_two_movables_overlapping_at_the_start_are_a_format_error(tmp_path):
    problem, sidecar = _copy(tmp_path)
    text = sidecar.read_text()
    for old in ("xyz = [0.70, -0.20, 0.875]", "xyz = [0.70, -0.20, 0.75]"):  # spray2 and its slot, 1 cm from spray1
        assert old in text
        text = text.replace(old, old.replace("-0.20", "0.19"))
    sidecar.write_text(text)
    with pytest.raises(SceneFormatError, match=r"object\.spray\d and object\.spray\d overlap in the initial world"):
        load_goal_scene(problem)
