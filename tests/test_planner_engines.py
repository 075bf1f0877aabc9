"""Every shipped goal scene solved by every engine; each plan checked by VAL as well as by UP."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import val_validate

from goalscene.domain import TABLETOP_DOMAIN
from goalscene.domain.errors import UnknownChoiceError
from goalscene.domain.types import PlanStatus
from goalscene.problems import DEFAULT_SCENE, PROBLEMS_DIR, shipped_scenes

ENGINES = ("fast-downward", "fast-downward-opt", "fast-downward-anytime", "pyperplan")
OPTIMUM = {"seed": 6, "stack3": 4, "reverse": 6, "container": 6}  # worked out in each problem's header


def test_shipped_scenes_include_the_required_ones():
    assert {"seed", "stack3", "reverse", "container", "rearrange10"} <= set(shipped_scenes())
    assert DEFAULT_SCENE in shipped_scenes()


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("scene", sorted(shipped_scenes()))
def test_every_scene_every_engine_val_checked(scene, engine, tmp_path):
    from goalscene.planner import plan_problem

    result = plan_problem(scene, engine=engine, timeout=3 if engine == "fast-downward-anytime" else 60)
    assert result.status is PlanStatus.SOLVED, result.message
    assert result.engine == engine and result.solve_time <= result.total_time
    run = val_validate(TABLETOP_DOMAIN, PROBLEMS_DIR / f"{scene}.pddl", result.plan.to_text(), tmp_path)
    assert run.returncode == 0 and "Plan valid" in run.stdout, run.stdout
    if engine in ("fast-downward-opt", "fast-downward-anytime") and scene in OPTIMUM:
        assert len(result.plan) == OPTIMUM[scene]  # the anytime search proves these small optima too
    if scene in OPTIMUM:
        assert len(result.plan) >= OPTIMUM[scene]


def test_val_rejects_a_broken_plan(tmp_path):
    """The independent validator is not a rubber stamp: dropping the first step fails it."""
    from goalscene.planner import plan_problem

    plan = plan_problem("reverse").plan
    broken = "".join(f"{a}\n" for a in plan.actions[1:])
    run = val_validate(TABLETOP_DOMAIN, PROBLEMS_DIR / "reverse.pddl", broken, tmp_path)
    assert run.returncode != 0 and "Plan valid" not in run.stdout


def test_unknown_engine_lists_the_valid_ones():
    from goalscene.planner import get_engine

    with pytest.raises(UnknownChoiceError) as err:
        get_engine("lama")
    assert "lama" in str(err.value) and all(e in str(err.value) for e in ENGINES)


@pytest.mark.parametrize("engine", ENGINES)
def test_unsolvable_goal_is_reported(engine, tmp_path):
    """Nothing stands on a spray bottle (no flat top): no engine may find a plan."""
    from goalscene.planner import plan_problem

    text = (PROBLEMS_DIR / "seed.pddl").read_text().replace("(on pot table) (pose pot q-spray1)", "(on spray1 spray2)")
    problem = tmp_path / "unsolvable.pddl"
    problem.write_text(text)
    result = plan_problem(problem, engine=engine, timeout=60)
    assert result.status is PlanStatus.UNSOLVABLE and result.plan is None


def test_timeout_holds_for_pyperplan(tmp_path):
    """up-pyperplan ignores UP's timeout; the child process is killed instead."""
    import numpy as np

    from goalscene.planner import plan_problem
    from goalscene.problems.towers import problem_text, random_scene

    problem = tmp_path / "big.pddl"
    problem.write_text(problem_text(random_scene(40, np.random.default_rng(0))))
    result = plan_problem(problem, engine="pyperplan", timeout=1.0)
    assert result.status is PlanStatus.TIMEOUT and result.plan is None


def test_timeout_kills_fast_downward_subprocesses(tmp_path):
    """Fast Downward runs in its own session; a timeout must still leave no planner running."""
    import os

    import numpy as np

    from goalscene.planner import plan_problem
    from goalscene.problems.towers import problem_text, random_scene

    def downward_pids():
        pids = set()
        for proc in os.listdir("/proc"):
            if proc.isdigit():
                try:
                    cmd = Path(f"/proc/{proc}/cmdline").read_bytes().decode(errors="replace")
                    stat = Path(f"/proc/{proc}/stat").read_text()
                except OSError:
                    continue
                if str(tmp_path) in cmd or ("downward" in cmd and ") Z " not in stat):
                    pids.add(int(proc))
        return pids

    before = downward_pids()
    problem = tmp_path / "big.pddl"
    problem.write_text(problem_text(random_scene(14, np.random.default_rng(1))))
    result = plan_problem(problem, engine="fast-downward-opt", timeout=1.5)
    assert result.status is PlanStatus.TIMEOUT
    assert downward_pids() - before == set()


@pytest.mark.parametrize("engine", ENGINES)
def test_planning_writes_nothing_into_the_working_directory(engine, tmp_path, monkeypatch):
    """Fast Downward writes output.sas into its cwd; the engine runs in a scratch folder instead."""
    from goalscene.planner import plan_problem

    monkeypatch.chdir(tmp_path)
    (tmp_path / "output.sas").write_text("the user's own file\n")
    result = plan_problem("stack3", engine=engine, timeout=60)
    assert result.status is PlanStatus.SOLVED
    assert sorted(p.name for p in tmp_path.iterdir()) == ["output.sas"]
    assert (tmp_path / "output.sas").read_text() == "the user's own file\n"


def test_problem_in_memory_plans_without_files(tmp_path, monkeypatch):
    """plan_problem takes PDDL text (a PDDLSource or a str holding `(define`), domain too."""
    from goalscene.planner import PDDLSource, plan_problem

    monkeypatch.chdir(tmp_path)
    text = (PROBLEMS_DIR / "stack3.pddl").read_text()
    for problem in (PDDLSource(text, "grounded"), text):
        result = plan_problem(problem, PDDLSource(TABLETOP_DOMAIN.read_text(), "tabletop"), timeout=60)
        assert result.status is PlanStatus.SOLVED and len(result.plan) == 4
    assert list(tmp_path.iterdir()) == []
    run = val_validate(TABLETOP_DOMAIN, PROBLEMS_DIR / "stack3.pddl", result.plan.to_text(), tmp_path)
    assert "Plan valid" in run.stdout


def test_problem_text_errors_name_the_source():
    from goalscene.domain.errors import UnknownObjectError
    from goalscene.planner import PDDLSource, plan_problem

    text = (PROBLEMS_DIR / "stack3.pddl").read_text().replace("(handempty fetch)", "(handempty ghost)", 1)
    with pytest.raises(UnknownObjectError, match="grounded: line .*ghost"):
        plan_problem(PDDLSource(text, "grounded"))


@pytest.mark.parametrize("timeout", [0.0, -1.0, float("inf"), float("nan"), 1e300])
def test_timeout_out_of_range_is_refused(timeout):
    from goalscene.planner import plan_problem

    with pytest.raises(ValueError, match="time limit"):
        plan_problem("seed", timeout=timeout)


def test_timeout_bounds_parsing_too(tmp_path):
    """A problem that takes long to read (3 MiB of objects) times out within the limit."""
    import time

    from goalscene.planner import load_task, plan_problem

    text = (PROBLEMS_DIR / "seed.pddl").read_text()
    extra = "\n".join(f"    extra{i} - movable" for i in range(150_000))
    big = tmp_path / "wide.pddl"
    big.write_text(text.replace("spray1 spray2 pot - movable", "spray1 spray2 pot - movable\n" + extra))
    assert big.stat().st_size > 3 * 2**20
    result = plan_problem(big, timeout=0.5)
    assert result.status is PlanStatus.TIMEOUT and result.plan is None
    # Against reading the same file without a limit, in the same conditions (a ratio, not a clock).
    start = time.perf_counter()
    load_task(big)
    reading = time.perf_counter() - start
    assert result.total_time < 0.5 * reading, (result.total_time, reading)


def test_anytime_improves_on_lama_first():
    """On a 15-block rearrangement the anytime search returns a shorter plan than LAMA-first."""
    import numpy as np

    from goalscene.planner import PDDLSource, plan_problem
    from goalscene.problems.towers import problem_text, random_scene

    text = problem_text(random_scene(15, np.random.default_rng(1)))
    first = plan_problem(PDDLSource(text), engine="fast-downward", timeout=60)
    best = plan_problem(PDDLSource(text), engine="fast-downward-anytime", timeout=3)
    assert first.status is best.status is PlanStatus.SOLVED
    assert len(best.plan) < len(first.plan), (len(best.plan), len(first.plan))


@pytest.mark.parametrize("engine", ["fast-downward", "fast-downward-anytime"])
def test_goal_beyond_strips_is_validated_by_unified_planning(engine, tmp_path):
    """A disjunctive goal is more than the simulator judges: the plan is validated by UP instead."""
    from goalscene.planner import PDDLSource, load_task, plan_problem
    from goalscene.planner.simulate import simulable

    text = (PROBLEMS_DIR / "seed.pddl").read_text()
    text = text.replace("(on pot table) (pose pot q-spray1)", "(or (pose pot q-left) (pose pot q-right))")
    text = text.replace("(on spray1 table) (pose spray1 q-left)", "").replace(
        "(on spray2 table) (pose spray2 q-right)", ""
    )
    assert not simulable(load_task(PDDLSource(text)).domain, load_task(PDDLSource(text)).problem)
    result = plan_problem(PDDLSource(text), engine=engine, timeout=60)
    assert result.status is PlanStatus.SOLVED and len(result.plan) == 2, result.message
    problem = tmp_path / "or.pddl"
    problem.write_text(text)
    run = val_validate(TABLETOP_DOMAIN, problem, result.plan.to_text(), tmp_path)
    assert "Plan valid" in run.stdout, run.stdout


def test_tabletop_lower_bound_never_exceeds_the_optimum():
    """planner.bounds (where the anytime search stops early) against fast-downward-opt's optima."""
    import numpy as np

    from goalscene.planner import PDDLSource, load_task, plan_problem
    from goalscene.planner.bounds import tabletop_lower_bound
    from goalscene.problems.towers import problem_text, random_scene

    rng = np.random.default_rng(3)
    texts = [(PROBLEMS_DIR / f"{name}.pddl").read_text() for name in ("seed", "container", "reverse", "stack3")]
    texts += [problem_text(random_scene(n, rng)) for n in (3, 4, 5, 6, 7, 8)]
    tight = 0
    for text in texts:
        task = load_task(PDDLSource(text))
        bound = tabletop_lower_bound(task.domain, task.problem)
        optimum = len(plan_problem(PDDLSource(text), engine="fast-downward-opt", timeout=60).plan)
        assert bound is not None and 0 < bound <= optimum
        tight += bound == optimum
    assert tight >= len(texts) // 2  # a bound worth stopping at, not a trivial one


def test_lower_bound_counts_an_object_that_leaves_its_goal_support_and_comes_back():
    """b rests on a, as the goal wants, but a must go onto c: b moves away and back (two moves),
    a once: 6 actions, the optimum (two actions a move would say 4)."""
    from goalscene.planner import PDDLSource, load_task, plan_problem
    from goalscene.planner.bounds import tabletop_lower_bound
    from goalscene.problems.towers import TABLE, TowerScene, problem_text

    scene = TowerScene(
        "back-again", (TABLE,), {"table-q1": ["a", "b"], "table-q2": ["c"]}, [("table", ["c", "a", "b"])]
    )
    text = problem_text(scene)
    task = load_task(PDDLSource(text))
    optimum = len(plan_problem(PDDLSource(text), engine="fast-downward-opt", timeout=60).plan)
    assert tabletop_lower_bound(task.domain, task.problem) == optimum == 6
