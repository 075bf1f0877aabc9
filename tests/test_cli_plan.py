"""`goalscene plan | validate`: output formats and every error case's line and exit code (`demo` runs the
loop: tests/test_loop.py)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO_ROOT

from goalscene.cli import main
from goalscene.domain import TABLETOP_DOMAIN
from goalscene.domain.errors import (
    GoalsceneError,
    InputFileError,
    InvalidPlanError,
    PDDLSyntaxError,
    PlanningTimeoutError,
    UnknownChoiceError,
    UnknownObjectError,
    UnsolvableGoalError,
)
from goalscene.problems import PROBLEMS_DIR

SEED = PROBLEMS_DIR / "seed.pddl"


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _variant(tmp_path, old, new, name="variant.pddl"):
    text = SEED.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def test_plan_prints_a_clean_plan_file(capsys, tmp_path):
    from goalscene.planner import validate_plan

    code, out, err = _run(capsys, "plan", "stack3")
    assert code == 0 and err == ""
    lines = [l for l in out.splitlines() if not l.startswith(";")]
    assert lines and all(l.startswith("(") and l.endswith(")") for l in lines)
    plan_file = tmp_path / "plan.txt"
    plan_file.write_text(out)
    assert validate_plan(None, PROBLEMS_DIR / "stack3.pddl", plan_file).valid


def test_plan_json(capsys):
    code, out, _ = _run(capsys, "plan", str(SEED), "--json", "--engine", "pyperplan")
    data = json.loads(out)
    assert code == 0 and data["status"] == "solved" and data["engine"] == "pyperplan"
    assert data["length"] == len(data["plan"]) == 6
    assert {"name", "args"} == set(data["plan"][0])


def test_validate_accepts_and_rejects(capsys, tmp_path):
    _, out, _ = _run(capsys, "plan", "reverse")
    good = tmp_path / "good.plan"
    good.write_text(out)
    code, out, _ = _run(capsys, "validate", "reverse", good)
    assert code == 0 and "valid" in out
    steps = [l for l in good.read_text().splitlines() if l.startswith("(")]
    bad = tmp_path / "bad.plan"
    bad.write_text("\n".join([steps[0], steps[0], *steps[1:]]) + "\n")  # a second unstack of a
    code, out, err = _run(capsys, "validate", "reverse", bad)
    assert code == InvalidPlanError.exit_code and "step 2" in err
    short = tmp_path / "short.plan"
    short.write_text("\n".join(steps[:-1]) + "\n")
    code, _, err = _run(capsys, "validate", "reverse", short)
    assert code == InvalidPlanError.exit_code and "goal" in err


@pytest.mark.parametrize(
    "plan_text,needle",
    [
        ("(pick fetch a table)\n", "takes 4"),
        ("(fly fetch a)\n", "unknown action 'fly'"),
        ("(unstack fetch a zz)\n", "unknown object 'zz'"),
        ("pick fetch a\n", "line 1"),
        ("; only a comment\n(unstack fetch a b) ; trailing\n(place fetch a table table-q2\n", "line 3"),
    ],
)
def test_validate_bad_plan_files(capsys, tmp_path, plan_text, needle):
    plan = tmp_path / "p.plan"
    plan.write_text(plan_text)
    code, _, err = _run(capsys, "validate", "reverse", plan)
    assert code == InvalidPlanError.exit_code and needle in err and len(err.splitlines()) == 1


def _error_cases(tmp_path):
    big = tmp_path / "big.pddl"
    from goalscene.problems.towers import problem_text, random_scene

    big.write_text(problem_text(random_scene(40, np.random.default_rng(0))))
    broken_domain = tmp_path / "domain.pddl"
    broken_domain.write_text(TABLETOP_DOMAIN.read_text().replace(":precondition", ":precondtion", 1))
    return {
        "missing file": (["plan", tmp_path / "nope.pddl"], InputFileError, "nope.pddl"),
        "problem syntax": (
            ["plan", _variant(tmp_path, "(handempty fetch)))", "(handempty fetch))", "syn.pddl")],
            PDDLSyntaxError,
            "syn.pddl",
        ),
        "problem semantics": (
            ["plan", _variant(tmp_path, "(free q-left)", "(frees q-left)", "sem.pddl")],
            PDDLSyntaxError,
            "sem.pddl",
        ),
        "domain syntax": (["plan", SEED, "--domain", broken_domain], PDDLSyntaxError, "domain.pddl"),
        "unknown goal object": (
            ["plan", _variant(tmp_path, "(pose pot q-spray1)", "(pose pot q-moon)", "moon.pddl")],
            UnknownObjectError,
            "q-moon",
        ),
        "unsolvable": (
            ["plan", _variant(tmp_path, "(on pot table) (pose pot q-spray1)", "(on spray1 spray2)", "unsolvable.pddl")],
            UnsolvableGoalError,
            "cannot be reached",
        ),
        "timeout": (["plan", big, "--engine", "pyperplan", "--timeout", "1"], PlanningTimeoutError, "1 s"),
        "unknown engine": (["plan", SEED, "--engine", "lama"], UnknownChoiceError, "fast-downward-opt"),
        "unknown scene": (["plan", "no-such-scene"], InputFileError, "seed"),
        "missing plan": (["validate", "seed", tmp_path / "nope.plan"], InputFileError, "nope.plan"),
    }


CASES = [
    "missing file",
    "problem syntax",
    "problem semantics",
    "domain syntax",
    "unknown goal object",
    "unsolvable",
    "timeout",
    "unknown engine",
    "unknown scene",
    "missing plan",
]


@pytest.mark.parametrize("case", CASES)
def test_cli_error_is_one_line_with_its_exit_code(capsys, tmp_path, case):
    argv, error, needle = _error_cases(tmp_path)[case]
    code, out, err = _run(capsys, *argv)
    assert code == error.exit_code
    assert err.startswith("goalscene: error: ") and len(err.splitlines()) == 1 and needle in err
    assert "Traceback" not in err and out == ""


def _all_errors(root=GoalsceneError) -> list[type]:
    found = []
    for sub in root.__subclasses__():
        found += [sub, *_all_errors(sub)]
    return found


def test_every_error_kind_has_its_own_exit_code():
    """Every subclass of the root, however deep, has a code of its own, none of 0 and 1 (success,
    the root's); 2 is argparse's usage code, which only UsageError (arguments that parse but
    contradict each other) shares; and the README's table lists each."""
    errors = _all_errors()
    codes = [e.exit_code for e in errors]
    assert len(errors) >= 13 and len(set(codes)) == len(codes), dict(zip([e.__name__ for e in errors], codes))
    assert not {0, 1} & set(codes) and GoalsceneError.exit_code == 1
    assert [e.__name__ for e in errors if e.exit_code == 2] == ["UsageError"]
    readme = (REPO_ROOT / "README.md").read_text()
    for code in codes:
        assert f"\n| {code} | " in readme, f"exit code {code} is not in the README's table"


def test_console_script_subprocess(tmp_path):
    script = Path(sys.executable).parent / "goalscene"
    ok = subprocess.run([str(script), "plan", "seed"], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and ok.stdout.startswith("(") and ok.stderr == ""
    bad = _variant(tmp_path, "(pose pot q-spray1)", "(pose pot q-moon)")
    run = subprocess.run([str(script), "plan", str(bad)], capture_output=True, text=True, timeout=120)
    assert run.returncode == UnknownObjectError.exit_code
    assert run.stderr.count("\n") == 1 and "q-moon" in run.stderr and "Traceback" not in run.stderr


@pytest.mark.parametrize("value", ["-1", "0", "soon", "inf", "nan", "1e9", "1e300", "-inf"])
def test_bad_timeout_is_a_usage_error(capsys, value):
    with pytest.raises(SystemExit) as exit_info:
        main(["plan", "seed", "--timeout", value])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--timeout" in err and "Traceback" not in err


# --- issue 15: the front end under bad input ----------------------------------------------------


def _scene_copy(tmp_path: Path, name: str = "seed") -> Path:
    """A shipped goal scene copied into tmp_path (problem, sidecar and meshes); its problem path."""
    import shutil

    shutil.copy(PROBLEMS_DIR / f"{name}.pddl", tmp_path / f"{name}.pddl")
    shutil.copy(PROBLEMS_DIR / f"{name}.scene.toml", tmp_path / f"{name}.scene.toml")
    shutil.copytree(PROBLEMS_DIR / "meshes", tmp_path / "meshes", dirs_exist_ok=True)
    return tmp_path / f"{name}.pddl"


SIDECAR_FAULTS = {
    "nan": ("xyz = [0.70, 0.20, 0.875]", "xyz = [nan, 0.20, 0.875]"),
    "string for a number": ("xyz = [0.70, 0.20, 0.875]", 'xyz = ["0.70", 0.20, 0.875]'),
    "missing object": ('[object.pot]\ngeometry = "watering-pot"\nxyz = [0.85, 0.0, 0.845308]\n', ""),
    "missing mesh": ('mesh = "meshes/watering_pot.stl"', 'mesh = "meshes/no_such_pot.stl"'),
    "invalid toml": ("[object.pot]", "[object.pot"),
    "pose off its slot": ("xyz = [0.70, 0.20, 0.875]", "xyz = [0.60, 0.20, 0.875]"),
}


@pytest.mark.parametrize("command", ["plan", "validate"])
@pytest.mark.parametrize("fault", sorted(SIDECAR_FAULTS))
def test_sidecar_faults_fail_as_in_the_library(capsys, tmp_path, fault, command):
    """plan and validate cross-check the sidecar: the library's error line and exit code."""
    from goalscene.domain.scenefile import load_goal_scene

    problem = _scene_copy(tmp_path)
    sidecar = tmp_path / "seed.scene.toml"
    old, new = SIDECAR_FAULTS[fault]
    assert old in sidecar.read_text()
    sidecar.write_text(sidecar.read_text().replace(old, new, 1))
    with pytest.raises(GoalsceneError) as expected:
        load_goal_scene(problem)
    plan_file = tmp_path / "seed.plan"
    plan_file.write_text("(pick fetch spray2 table q-spray2)\n")
    argv = ["plan", problem] if command == "plan" else ["validate", problem, plan_file]
    code, out, err = _run(capsys, *argv)
    assert code == expected.value.exit_code != 0
    assert err == f"goalscene: error: {expected.value}\n" and out == ""


def test_a_good_sidecar_is_checked_and_plans(capsys, tmp_path):
    code, out, err = _run(capsys, "plan", _scene_copy(tmp_path))
    assert code == 0 and err == "" and sum(line.startswith("(") for line in out.splitlines()) == 6


def test_bare_pddl_plans_with_a_note(capsys, tmp_path):
    problem = tmp_path / "mine.pddl"
    problem.write_text(SEED.read_text())
    code, out, err = _run(capsys, "plan", problem)
    assert code == 0 and sum(line.startswith("(") for line in out.splitlines()) == 6
    assert err.count("\n") == 1 and "no sidecar mine.scene.toml" in err and "no geometry was checked" in err


def test_problem_for_another_domain_is_refused(capsys, tmp_path):
    problem = _variant(tmp_path, "(:domain tabletop)", "(:domain blocksworld)")
    code, out, err = _run(capsys, "plan", problem)
    assert code == UnknownObjectError.exit_code and out == "" and len(err.splitlines()) == 1
    assert "'blocksworld'" in err and "'tabletop'" in err and "line 5" in err


def test_oversized_problem_is_refused_before_parsing(capsys, tmp_path):
    from goalscene.planner.planning import MAX_PDDL_BYTES

    big = tmp_path / "huge.pddl"
    text = SEED.read_text()
    big.write_text(text + ";" * (MAX_PDDL_BYTES - len(text.encode()) + 1))
    code, out, err = _run(capsys, "plan", big)
    assert code == InputFileError.exit_code and "MiB limit" in err and "huge.pddl" in err


MESSAGE_CASES = {
    "non-ascii name": (
        ("spray1 spray2 pot - movable", "spray1 spray2 pot äpfel - movable"),
        PDDLSyntaxError,
        ["PDDL names start with a letter", "'äpfel' on line 9"],
    ),
    "name starting with a digit": (("(free q-left)", "(free 1q-left)"), PDDLSyntaxError, ["'1q-left' on line 21"]),
    "unknown type": (("pot - movable", "pot - gadget"), UnknownObjectError, ["unknown type 'gadget'", "line 9"]),
    "undeclared object in init": (
        ("(free q-left)", "(free ghost)"),
        UnknownObjectError,
        ["undeclared object 'ghost'", ":init", "line 21"],
    ),
    "undeclared object in goal": (
        ("(pose pot q-spray1)", "(pose pot ghost)"),
        UnknownObjectError,
        ["undeclared object 'ghost'", ":goal"],
    ),
    "unknown predicate": (("(free q-left)", "(frees q-left)"), PDDLSyntaxError, ["unknown predicate 'frees'"]),
    "wrong arity": (("(free q-left)", "(free q-left table)"), PDDLSyntaxError, ["free takes 1 arguments"]),
}


@pytest.mark.parametrize("case", sorted(MESSAGE_CASES))
def test_errors_say_what_is_wrong(capsys, tmp_path, case):
    (old, new), error, needles = MESSAGE_CASES[case]
    code, out, err = _run(capsys, "plan", _variant(tmp_path, old, new))
    assert code == error.exit_code and out == "" and len(err.splitlines()) == 1, err
    assert all(n in err for n in needles), err


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "seed", "--engin", "pyperplan"],
        ["plan", "seed", "--time", "5"],
        ["validate", "seed", "p.plan", "--dom", "d.pddl"],
        ["demo", "--eng", "pyperplan"],
    ],
)
def test_no_abbreviated_options(capsys, argv):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2 and "unrecognized arguments" in capsys.readouterr().err


def test_every_subcommand_refuses_abbreviations():
    from goalscene.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert {"plan", "validate", "demo"} <= set(sub.choices)
    assert [name for name, parser in sub.choices.items() if parser.allow_abbrev] == []


@pytest.mark.parametrize("flag", ["--version", "-V"])
def test_version(capsys, flag):
    from goalscene import __version__

    with pytest.raises(SystemExit) as exit_info:
        main([flag])
    assert exit_info.value.code == 0 and capsys.readouterr().out == f"goalscene {__version__}\n"


def test_json_errors_on_stdout(capsys, tmp_path):
    big = tmp_path / "big.pddl"
    from goalscene.problems.towers import problem_text, random_scene

    big.write_text(problem_text(random_scene(40, np.random.default_rng(0))))
    cases = [
        (["plan", tmp_path / "nope.pddl", "--json"], InputFileError, "error"),
        (["plan", _variant(tmp_path, "(free q-left)", "(free ghost)"), "--json"], UnknownObjectError, "error"),
        (["plan", big, "--engine", "pyperplan", "--timeout", "1", "--json"], PlanningTimeoutError, "timeout"),
        (["validate", "seed", tmp_path / "nope.plan", "--json"], InputFileError, "error"),
    ]
    for argv, error, status in cases:
        code, out, err = _run(capsys, *argv)
        data = json.loads(out)
        assert code == error.exit_code == data["exit_code"] and data["status"] == status
        assert err == f"goalscene: error: {data['error']}\n"


def test_json_usage_error_on_stdout(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["plan", "seed", "--json", "--timeout", "inf"])
    out, err = capsys.readouterr()
    data = json.loads(out)
    assert exit_info.value.code == 2 == data["exit_code"] and data["status"] == "error"
    assert "--timeout" in data["error"] and "--timeout" in err


def test_engine_names_and_limits_agree_with_the_library():
    from goalscene.planner import commands, engines, planning

    assert set(commands.ENGINE_NAMES) == set(engines.ENGINES)
    assert commands.MAX_TIMEOUT == planning.MAX_TIMEOUT
