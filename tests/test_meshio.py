"""domain.meshio: STL / OBJ vertices without trimesh, checked against trimesh; the sidecar check stays trimesh-free."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from helpers import REPO_ROOT, YCBV_MODELS

from goalscene.cli import main
from goalscene.domain.errors import GoalsceneError
from goalscene.domain.meshio import read_vertices
from goalscene.domain.shapes import geometry_bounds, geometry_mesh
from goalscene.domain.types import Geometry, ShapeKind
from goalscene.problems import PROBLEMS_DIR

SHIPPED = sorted((PROBLEMS_DIR / "meshes").glob("*.stl")) + sorted(YCBV_MODELS.glob("*.obj"))


def _trimesh_bounds(path: Path) -> np.ndarray:
    return trimesh.load(str(path), force="mesh", process=False).bounds


def _bounds(vertices: np.ndarray) -> np.ndarray:
    return np.array([vertices.min(axis=0), vertices.max(axis=0)])


@pytest.mark.parametrize(
    "kind,size",
    [
        ("box", (0.1, 0.2, 0.3)),
        ("open_box", (0.3, 0.2, 0.12, 0.01)),
        ("cylinder", (0.05, 0.1)),
        ("open_cylinder", (0.1, 0.08, 0.005)),
        ("sphere", (0.05,)),
    ],
)
def test_primitive_bounds_from_their_sizes_are_their_meshes_bounds(kind, size):
    geometry = Geometry(kind, size)
    assert np.allclose(geometry_bounds(geometry), geometry_mesh(geometry).bounds, rtol=0, atol=1e-9)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_meshes_have_trimesh_bounds(path):
    vertices = read_vertices(path)
    assert vertices is not None and vertices.dtype == np.float64
    assert np.allclose(_bounds(vertices), _trimesh_bounds(path), rtol=0, atol=1e-9)
    geometry = Geometry(ShapeKind.MESH, (), path)
    assert np.allclose(geometry_bounds(geometry), geometry_mesh(geometry).bounds, rtol=0, atol=1e-9)


def _random_mesh(rng: np.random.Generator) -> trimesh.Trimesh:
    """A seeded soup of 40 triangles with coordinates far from round numbers [m]."""
    vertices = rng.uniform(-0.3, 0.3, size=(60, 3))
    faces = rng.integers(0, 60, size=(40, 3))
    return trimesh.Trimesh(vertices, faces, process=False)


def test_binary_and_ascii_stl_round_trip(tmp_path):
    mesh = _random_mesh(np.random.default_rng(7))
    binary, ascii_ = tmp_path / "m.stl", tmp_path / "a" / "m.stl"
    ascii_.parent.mkdir()
    binary.write_bytes(trimesh.exchange.stl.export_stl(mesh))
    ascii_.write_text(trimesh.exchange.stl.export_stl_ascii(mesh))
    for path in (binary, ascii_):
        vertices = read_vertices(path)
        assert vertices is not None and len(vertices) == 3 * len(mesh.faces)
        assert np.allclose(_bounds(vertices), _trimesh_bounds(path), rtol=0, atol=1e-9)
    assert not np.allclose(read_vertices(binary), read_vertices(ascii_), rtol=0, atol=0)  # float32 vs text


def test_obj_uses_only_referenced_vertices_and_quads(tmp_path):
    rng = np.random.default_rng(3)
    xyz = rng.uniform(-0.2, 0.2, size=(9, 3))
    xyz[8] = [5.0, 5.0, 5.0]  # unreferenced: outside every face's bounds
    lines = ["# test", "o part", *(f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in xyz), "vt 0.5 0.5", "vn 0 0 1"]
    lines += ["g a", "s off", "f 1/1/1 2/1/1 3/1/1", "f 4//1 5//1 6//1 7//1", "f 8 1 2"]
    path = tmp_path / "m.obj"
    path.write_text("\n".join(lines) + "\n")
    vertices = read_vertices(path)
    assert vertices is not None and len(vertices) == 8
    assert np.allclose(_bounds(vertices), _trimesh_bounds(path), rtol=0, atol=1e-9)
    assert _bounds(vertices).max() < 1.0


def _stl_binary(count_in_header: int, facets: int) -> bytes:
    return b"\0" * 80 + np.uint32(count_in_header).tobytes() + b"\0" * (50 * facets)


BAD_FILES = {
    "empty.stl": b"",
    "garbage.stl": b"this is not a mesh\n",
    "truncated.stl": _stl_binary(12, 11)[:-7],
    "no triangles.stl": _stl_binary(0, 0),
    "odd vertices.stl": b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0\nendloop\nendfacet\nendsolid x\n",
    "nan.stl": b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex nan 0 0\nvertex 0 1 0\n"
    b"endloop\nendfacet\nendsolid x\n",
    "no faces.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\n",
    "index out of range.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
    "word for a number.obj": b"v 0 zero 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "binary.obj": bytes(range(256)),
    "other format.ply": b"ply\nformat ascii 1.0\nend_header\n",
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_fail_as_trimesh_does(tmp_path, name):
    """What the reader does not understand goes to trimesh: the same exception, type and message."""
    path = tmp_path / name.replace(" ", "_")
    path.write_bytes(BAD_FILES[name])
    assert read_vertices(path) is None
    geometry = Geometry(ShapeKind.MESH, (), path)
    try:
        expected: object = np.asarray(geometry_mesh(geometry).bounds)  # trimesh may read some of them
    except GoalsceneError as exc:
        expected = exc
    if isinstance(expected, GoalsceneError):
        with pytest.raises(type(expected)) as got:
            geometry_bounds(geometry)
        assert str(got.value) == str(expected)
    else:
        assert np.array_equal(geometry_bounds(geometry), expected, equal_nan=True)


def test_missing_mesh_file():
    missing = Geometry(ShapeKind.MESH, (), REPO_ROOT / "no" / "such.stl")
    with pytest.raises(GoalsceneError) as expected:
        geometry_mesh(missing)
    with pytest.raises(type(expected.value), match="mesh not found"):
        geometry_bounds(missing)


@pytest.mark.parametrize("command", ["plan", "validate"])
def test_corrupt_mesh_in_a_scene_fails_as_before(capsys, tmp_path, command):
    """A sidecar naming a truncated STL: the trimesh error line and exit code, from the CLI too."""
    for suffix in (".pddl", ".scene.toml"):
        shutil.copy(PROBLEMS_DIR / f"seed{suffix}", tmp_path / f"seed{suffix}")
    shutil.copytree(PROBLEMS_DIR / "meshes", tmp_path / "meshes")
    pot = tmp_path / "meshes" / "watering_pot.stl"
    pot.write_bytes(pot.read_bytes()[:-10])
    with pytest.raises(GoalsceneError) as expected:
        geometry_mesh(Geometry(ShapeKind.MESH, (), pot))
    plan = tmp_path / "seed.plan"
    plan.write_text("(pick fetch spray2 table q-spray2)\n")
    argv = ["plan", tmp_path / "seed.pddl"] if command == "plan" else ["validate", tmp_path / "seed.pddl", plan]
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == expected.value.exit_code != 0
    assert err == f"goalscene: error: {expected.value}\n" and out == ""


_NO_TRIMESH = """
import sys
from goalscene.domain.scenefile import load_goal_scene
from goalscene.problems import resolve_problem
scene = load_goal_scene(resolve_problem("seed"))
assert scene.T_world_at("pot", "q-left") is not None
print(sorted(m for m in ("trimesh", "scipy") if m in sys.modules))
"""


def test_sidecar_check_imports_neither_trimesh_nor_scipy():
    """`load_goal_scene` on seed (three STL meshes) in a fresh interpreter, then `goalscene plan seed`."""
    run = subprocess.run([sys.executable, "-c", _NO_TRIMESH], capture_output=True, text=True, cwd="/", check=True)
    assert run.stdout.strip() == "[]"
    code = "import sys; from goalscene.cli import main; sys.exit(main(['plan', 'seed']))"
    run = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", code], capture_output=True, text=True, cwd="/", check=False
    )
    assert run.returncode == 0 and "(place fetch pot table q-spray1)" in run.stdout
    imported = {line.split("|")[-1].strip() for line in run.stderr.splitlines() if line.startswith("import time:")}
    assert "goalscene.domain.meshio" in imported  # the sidecar check ran in this process tree
    assert not {m for m in imported if m.split(".")[0] in ("trimesh", "scipy")}
