"""Bad files and outputs in the way, across the subcommands: one line on stderr, its exit code
(README's table), and nothing already written replaced by a command that fails."""

import json
import shutil

import numpy as np
import pytest
from helpers import REPO_ROOT, YCBV_DIR, YCBV_FRAME

from goalscene.cli import main

GT = ["--estimator", "ground-truth", "--quiet"]


def one_line_error(argv: list[str], code: int, capsys) -> str:
    assert main([str(a) for a in argv]) == code
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("goalscene: error: "), err
    return err


@pytest.fixture
def frame(tmp_path):
    """A copy of the YCB-Video frame with its models beside it (frame.json names ../models/...)."""
    shutil.copytree(YCBV_FRAME, tmp_path / "f" / "000001")
    shutil.copytree(YCBV_DIR / "models", tmp_path / "f" / "models")
    return tmp_path / "f" / "000001"


def test_perceive_replaces_no_output_when_it_fails_and_never_its_input(frame, tmp_path, capsys):
    out = tmp_path / "est.json"
    out.write_text("earlier estimate")
    (frame.parent / "models" / "025_mug.obj").unlink()  # the estimate needs no mesh, its picture does
    err = one_line_error(["perceive", frame, "--objects", "025_mug", "--out", out, *GT], 3, capsys)
    assert "025_mug.obj" in err and out.read_text() == "earlier estimate"
    assert not out.with_suffix(".png").exists()
    depth = (frame / "depth.png").read_bytes()
    one_line_error(["perceive", frame, "--objects", "009_gelatin_box", "--out", frame / "depth.json", *GT], 2, capsys)
    one_line_error(["perceive", frame, "--objects", "009_gelatin_box", "--out", tmp_path / "e.png", *GT], 2, capsys)
    assert (frame / "depth.png").read_bytes() == depth and not (frame / "depth.json").exists()
    (tmp_path / "dir").mkdir()
    assert "it is a folder" in one_line_error(
        ["perceive", frame, "--objects", "009_gelatin_box", "--out", tmp_path / "dir", *GT], 3, capsys
    )


def test_unreadable_or_garbled_frame_files_are_one_line(frame, capsys):
    argv = ["perceive", frame, "--objects", "025_mug", "--out", frame.parent / "e.json", *GT]
    meta = (frame / "frame.json").read_text()
    (frame / "frame.json").write_bytes(b"\xff\xfe" + meta.encode())
    assert "not UTF-8" in one_line_error(argv, 3, capsys)
    doc = json.loads(meta)
    doc["depth"] = "depth.npy"
    (frame / "frame.json").write_text(json.dumps(doc))
    np.save(frame / "depth.npy", np.full((480, 640), "a"))
    assert "real numbers" in one_line_error(argv, 5, capsys)
    np.save(frame / "depth.npy", np.ones((480, 640), np.complex64))
    assert "complex64" in one_line_error(argv, 5, capsys)


def test_garbled_bop_files_are_one_line(tmp_path, capsys):
    from goalscene.perception.bop import write_bop_scene
    from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame

    f = synthetic_frame(np.random.default_rng(4), tmp_path / "m", n_objects=2, intrinsics=PRIMESENSE.scaled(0.25))
    scene = write_bop_scene(tmp_path / "ds", 3, [f], dict.fromkeys(f.ground_truth, 1) | {list(f.ground_truth)[1]: 2})
    argv = ["perceive", f"{scene}:0", "--objects", "obj_000001", "--out", tmp_path / "e.json", *GT]
    cams = json.loads((scene / "scene_camera.json").read_text())
    good = json.dumps(cams)
    for bad, message in (
        ({"zero": cams["0"]}, "image id 'zero' is not an integer"),
        ({"0": {**cams["0"], "cam_K": [0.0] * 9}}, "positive focal lengths"),
        ({"0": {**cams["0"], "cam_K": ["a"] * 9}}, "9 finite numbers"),
        ({"0": {**cams["0"], "cam_K": [[1.0, 2.0], [3.0]]}}, "9 finite numbers"),
    ):
        (scene / "scene_camera.json").write_text(json.dumps(bad))
        assert message in one_line_error(argv, 5, capsys), bad
    (scene / "scene_camera.json").write_text(good)
    info = json.loads((scene / "scene_gt_info.json").read_text())
    for entry, message in (({"px_count_visib": "abc"}, "px_count_visib"), ({"bbox_obj": ["a"] * 4}, "bbox_obj")):
        (scene / "scene_gt_info.json").write_text(json.dumps({"0": [{**info["0"][0], **entry}]}))
        assert message in one_line_error(argv, 5, capsys)
    gt = json.loads((scene / "scene_gt.json").read_text())
    gt["0"][0]["cam_t_m2c"] = [1e300, 0.0, 700.0]
    (scene / "scene_gt.json").write_text(json.dumps(gt))
    assert "'cam_t_m2c' [m]: [1e+297, 0.0, 0.7] goes beyond the 100 m" in one_line_error(argv, 5, capsys)


def test_nonsensical_estimator_options_are_one_line(frame, tmp_path, capsys):
    argv = ["perceive", frame, "--objects", "025_mug", "--out", tmp_path / "e.json", "--quiet"]
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv] + ["--particles", "99999999999999999999"])
    assert exc.value.code == 2 and "must be in 2..20000" in capsys.readouterr().err
    err = one_line_error([*argv, "--particles", "4", "--iterations", "2", "--resolution", "0.0001"], 10, capsys)
    assert "resolution 0.0001 leaves fewer than 8 pixels" in err
    assert "is not on this machine" in one_line_error([*argv, "--device", "cuda:63"], 11, capsys)
    eval_twice = ["eval-pose", frame, "--objects", "025_mug", "025_mug", *GT]
    assert "--objects names 025_mug more than once" in one_line_error(eval_twice, 2, capsys)
    assert not (tmp_path / "e.json").exists()


def test_ground_writes_its_three_files_or_none(tmp_path, capsys):
    out = tmp_path / "g"
    (out / "problem.png").mkdir(parents=True)
    (out / "problem.scene.toml").write_text("earlier sidecar")
    argv = ["ground", YCBV_FRAME, "--goal", "ycbv_stack", "--out", out, *GT]
    assert "problem.png: it is a folder" in one_line_error(argv, 3, capsys)
    assert (out / "problem.scene.toml").read_text() == "earlier sidecar" and not (out / "problem.pddl").exists()
    (out / "problem.png").rmdir()
    assert main([str(a) for a in argv]) == 0
    assert {p.name for p in out.iterdir()} == {"problem.pddl", "problem.scene.toml", "problem.png"}


def test_an_estimate_that_names_an_object_twice_is_a_format_error(tmp_path, capsys):
    assert main(["perceive", str(YCBV_FRAME), "--objects", "025_mug", "--out", str(tmp_path / "e.json"), *GT]) == 0
    doc = json.loads((tmp_path / "e.json").read_text())
    doc["objects"] *= 2
    (tmp_path / "dup.json").write_text(json.dumps(doc))
    capsys.readouterr()
    argv = ["ground", YCBV_FRAME, "--goal", "ycbv_stack", "--out", tmp_path / "g", "--poses", tmp_path / "dup.json"]
    assert "'025_mug' is listed more than once" in one_line_error(argv, 5, capsys)


def _scene_copy(tmp_path, name="stack2"):
    for suffix in (".pddl", ".scene.toml"):
        shutil.copy(REPO_ROOT / "problems" / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    return tmp_path / f"{name}.pddl"


def test_bad_domains_and_problems_are_caught_before_the_planner(tmp_path, capsys):
    problem = _scene_copy(tmp_path)
    text = problem.read_text()
    domain = (REPO_ROOT / "domain" / "tabletop.pddl").read_text()
    objects = text[text.index("(:objects") : text.index(")", text.index("(:objects"))]
    problem.write_text(text.replace(objects, objects + " a - movable"))
    (tmp_path / "plan.txt").write_text("")
    for command in ("plan", "validate"):
        argv = [command, problem] + ([tmp_path / "plan.txt"] if command == "validate" else [])
        assert "object 'a' is declared twice" in one_line_error(argv, 4, capsys)
    problem.write_text(text)
    action = domain[domain.index("(:action") : domain.index("(:action", domain.index("(:action") + 1)]
    for bad, message in (
        (domain.replace("(:requirements :strips", "(:requirements :teleport :strips"), "unknown requirement :teleport"),
        (domain.replace(action, action + action), "is defined twice"),
        (domain.replace("(:types", "(:types object - movable"), "object is the root type"),
        (domain.replace("movable surface container -", "thing - movable movable surface container -"), "cycle"),
    ):
        (tmp_path / "d.pddl").write_text(bad)
        assert message in one_line_error(["plan", problem, "--domain", tmp_path / "d.pddl"], 4, capsys)
    assert "not a regular file" in one_line_error(["validate", problem, "/dev/zero"], 3, capsys)
    assert "not a regular file" in one_line_error(["plan", problem, "--domain", "/dev/zero"], 3, capsys)


def test_a_sidecar_size_beyond_any_scene_is_a_format_error(tmp_path, capsys):
    problem = _scene_copy(tmp_path)
    sidecar = problem.with_suffix(".scene.toml")
    sidecar.write_text(sidecar.read_text().replace("box = [0.0500, 0.0500, 0.0500]", "box = [1e300, 0.05, 0.05]"))
    assert "beyond the 100 m" in one_line_error(["grasps", problem, "--no-cache"], 5, capsys)


def test_an_unexpected_exception_is_one_line_with_its_own_exit_code(monkeypatch, capsys):
    from goalscene.planner import commands

    def broken(args):
        raise ValueError("something no check foresaw")

    monkeypatch.setattr(commands, "cmd_plan", broken)
    assert "internal error, ValueError: something no check foresaw" in one_line_error(["plan", "seed"], 70, capsys)
    monkeypatch.setenv("GOALSCENE_TRACEBACK", "1")
    with pytest.raises(ValueError):
        main(["plan", "seed"])


def test_a_run_folder_keeps_the_earlier_run_until_the_new_one_has_its_result(tmp_path, capsys):
    from goalscene.execution.report import PREVIOUS_RUN, RunFolder

    root = tmp_path / "run"
    (root / "step-00").mkdir(parents=True)
    (root / "run.json").write_text("earlier run")
    (root / "notes.txt").write_text("the user's")  # not a run's file: never moved
    folder = RunFolder(root)
    assert sorted(p.name for p in root.iterdir()) == [PREVIOUS_RUN, "notes.txt"]
    folder.step_dir(0)
    (root / "plans").mkdir()
    folder.abandon()  # stopped before its result: the earlier run is back, this one's files gone
    assert sorted(p.name for p in root.iterdir()) == ["notes.txt", "run.json", "step-00"]
    assert (root / "run.json").read_text() == "earlier run"
    folder = RunFolder(root)
    folder.write_result({"status": "done"})
    assert sorted(p.name for p in root.iterdir()) == ["notes.txt", "run.json"]
    assert "done" in (root / "run.json").read_text()
    missing = tmp_path / "never"
    assert "nosuch" in one_line_error(["run", "nosuch", "--out", missing, *GT], 3, capsys)
    assert not missing.exists()


@pytest.mark.parametrize(
    "old,new,code,words",
    [
        ("(:domain tabletop)", "(:domain table-top)", 6, "line 5: the problem is for domain 'table-top'"),
        ("(on a b)", "(onn a b)", 4, "line 34: :goal: (onn a b): unknown predicate 'onn'"),
        ("(on a b)", "(in a b)", 4, "line 34: :goal: (in a b): 'b' is a movable"),
        ("(on a b)", "(on a z)", 6, "line 34: :goal: (on a z): undeclared object 'z'"),
        ("(:goal (and\n    (on a b)", "(:goal (and\n", 4, "line 33: :goal: (and) states no fact"),
        ("(:objects\n", "(:objects\n    table - movable\n", 4, "line 9: object 'table' is declared twice"),
    ],
)
def test_run_names_a_bad_goal_scene_in_its_own_file_before_the_robot_starts(tmp_path, capsys, old, new, code, words):
    """`run` checks the problem against its domain as `plan` does: a wrong :domain, predicate or
    argument type, an unknown object or an empty goal, at the user's line (not later, in a step's
    grounded problem, or not at all), and no run folder is made."""
    problem = _scene_copy(tmp_path)
    text = problem.read_text()
    assert old in text
    problem.write_text(text.replace(old, new))
    out = tmp_path / "out"
    err = one_line_error(["run", problem, "--out", out, *GT], code, capsys)
    assert err.startswith(f"goalscene: error: {problem}: {words}"), err
    assert not out.exists()


@pytest.mark.parametrize("engine", ["fast-downward", "pyperplan"])
def test_what_an_engine_cannot_read_is_a_pddl_error_not_a_planner_failure(engine, tmp_path, capsys):
    problem = _scene_copy(tmp_path)
    domain = (REPO_ROOT / "domain" / "tabletop.pddl").read_text()
    numeric = domain.replace("(:predicates", "(:functions (weight ?o - movable))\n  (:predicates", 1)
    (tmp_path / "d.pddl").write_text(numeric.replace(":typing)", ":typing :numeric-fluents)", 1))
    err = one_line_error(["plan", problem, "--domain", tmp_path / "d.pddl", "--engine", engine], 4, capsys)
    assert f"{engine} rejected the domain or problem" in err


def test_no_command_writes_over_a_file_it_reads(frame, tmp_path, capsys):
    est = tmp_path / "est.json"
    assert main(["perceive", str(frame), "--objects", "025_mug", "--out", str(est), *GT]) == 0
    capsys.readouterr()
    before = {p: p.read_bytes() for p in (est, frame / "frame.json")}
    models = frame.parent / "models"
    one_line_error(["grasps", est, "--models", models, "--png", est, "--no-cache"], 2, capsys)
    one_line_error(["grasps", est, "--models", models, "--png", models / "025_mug.obj", "--no-cache"], 2, capsys)
    one_line_error(["eval-pose", frame, "--csv", frame / "frame.json", *GT], 2, capsys)
    problem = _scene_copy(tmp_path)
    one_line_error(["grasps", problem, "--png", problem.with_suffix(".scene.toml"), "--no-cache"], 2, capsys)
    ground = ["ground", YCBV_FRAME, "--goal", "ycbv_stack", "--out", tmp_path / "g", *GT]
    assert main([str(a) for a in ground]) == 0
    capsys.readouterr()
    grounded = tmp_path / "g" / "problem.pddl"
    text = grounded.read_text()
    regrounded = ["ground", YCBV_FRAME, "--goal", grounded, "--out", tmp_path / "g", *GT]
    assert "would replace one of the command's inputs" in one_line_error(regrounded, 2, capsys)
    assert grounded.read_text() == text and all(p.read_bytes() == b for p, b in before.items())


def test_json_nested_too_deep_or_with_huge_numbers_is_a_format_error(frame, tmp_path, capsys):
    meta = json.loads((frame / "frame.json").read_text())
    argv = ["perceive", frame, "--objects", "025_mug", "--out", tmp_path / "e.json", *GT]
    (frame / "frame.json").write_text("[" * 100000 + "]" * 100000)
    assert "nested too deep" in one_line_error(argv, 5, capsys)
    (frame / "frame.json").write_text(json.dumps(meta).replace('"width": 640', '"width": ' + "9" * 5000))
    assert "not readable JSON" in one_line_error(argv, 5, capsys)
    (frame / "frame.json").write_text(json.dumps({**meta, "intrinsics": {**meta["intrinsics"], "fx": 1e12}}))
    assert "beyond 100000 px" in one_line_error(argv, 5, capsys)
    (frame / "frame.json").write_text(json.dumps({**meta, "intrinsics": {**meta["intrinsics"], "cx": -1e9}}))
    assert "far outside" in one_line_error(argv, 5, capsys)
    problem = _scene_copy(tmp_path)
    sidecar = problem.with_suffix(".scene.toml")
    sidecar.write_text(sidecar.read_text() + "\n[deep]\nx = " + "[" * 5000 + "]" * 5000 + "\n")
    assert one_line_error(["plan", problem], 5, capsys)


def test_an_estimate_object_without_a_string_name_is_a_format_error(tmp_path, capsys):
    assert main(["perceive", str(YCBV_FRAME), "--objects", "025_mug", "--out", str(tmp_path / "e.json"), *GT]) == 0
    doc = json.loads((tmp_path / "e.json").read_text())
    doc["objects"][0]["name"] = 7
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    capsys.readouterr()
    argv = ["ground", YCBV_FRAME, "--goal", "ycbv_stack", "--out", tmp_path / "g", "--poses", tmp_path / "bad.json"]
    assert "'name' must be a non-empty string, got 7" in one_line_error(argv, 5, capsys)


def test_a_depth_png_must_be_16_bit_grayscale(frame, tmp_path, capsys):
    from PIL import Image

    argv = ["perceive", frame, "--objects", "025_mug", "--out", tmp_path / "e.json", *GT]
    depth = np.array(Image.open(frame / "depth.png"))
    Image.fromarray((depth // 256).astype(np.uint8)).save(frame / "depth.png")
    assert "must be 16-bit grayscale, got 8-bit" in one_line_error(argv, 5, capsys)
    Image.fromarray((depth // 256).astype(np.uint8)).convert("RGB").save(frame / "depth.png", format="JPEG")
    assert "not a PNG file" in one_line_error(argv, 5, capsys)


def test_a_bop_split_with_nothing_to_evaluate_is_an_error_and_keeps_the_csv(tmp_path, capsys):
    (tmp_path / "ds" / "test" / "000001").mkdir(parents=True)
    (tmp_path / "ds" / "test" / "000001" / "scene_camera.json").write_text("{}")
    csv = tmp_path / "r.csv"
    csv.write_text("earlier")
    argv = ["eval-pose", tmp_path / "ds", "--split", "test", "--csv", csv, *GT]
    assert "no image with targets or ground truth" in one_line_error(argv, 5, capsys)
    assert csv.read_text() == "earlier"
    with pytest.raises(SystemExit):
        main(["eval-pose", "--synthetic", "100000000", *GT])
    assert "0..1000" in capsys.readouterr().err


def test_an_unforeseen_error_with_json_still_prints_the_error_object(monkeypatch, capsys):
    from goalscene.planner import commands

    monkeypatch.setattr(commands, "cmd_plan", lambda args: [][1])
    assert main(["plan", "seed", "--json"]) == 70
    out = capsys.readouterr().out
    assert json.loads(out)["exit_code"] == 70 and "IndexError" in json.loads(out)["error"]


def test_a_bad_plan_line_is_quoted_short(tmp_path, capsys):
    problem = _scene_copy(tmp_path)
    (tmp_path / "plan.txt").write_text("x" * 2_000_000 + "\n")
    err = one_line_error(["validate", problem, tmp_path / "plan.txt"], 9, capsys)
    assert "(2000000 characters)" in err and len(err) < 400
