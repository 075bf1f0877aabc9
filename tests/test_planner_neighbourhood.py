"""planner.sas, planner.neighbourhood and planner.anytime: the translated task agrees with the
simulator, action elimination and plan neighbourhood graph search keep plans valid (VAL) and
never lengthen them, shorten a seeded LAMA-first plan, and prove small optima."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import val_validate

from goalscene.domain import TABLETOP_DOMAIN
from goalscene.domain.types import Action, Plan
from goalscene.problems import PROBLEMS_DIR


def _translate(text: str, where: Path):
    """Fast Downward's translation of `text` (tabletop domain) as planner.sas reads it."""
    from goalscene.planner.engines import fast_downward_driver
    from goalscene.planner.sas import read_sas

    (where / "domain.pddl").write_text(TABLETOP_DOMAIN.read_text())
    (where / "problem.pddl").write_text(text)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    cmd = [sys.executable, str(fast_downward_driver()), "--translate", "domain.pddl", "problem.pddl"]
    subprocess.run(cmd, cwd=where, env=env, capture_output=True, check=True)
    sas = read_sas(where / "output.sas")
    assert sas is not None
    return sas


def _task(text: str):
    from goalscene.planner import PDDLSource, load_task

    return load_task(PDDLSource(text))


def _indices(sas, plan: Plan) -> list[int]:
    names = {op.name: i for i, op in enumerate(sas.operators)}
    return [names[" ".join((a.name, *a.args))] for a in plan.actions]


def _plan(sas, steps: list[int]) -> Plan:
    return Plan(
        tuple(Action(sas.operators[i].name.split()[0], tuple(sas.operators[i].name.split()[1:])) for i in steps)
    )


def _val_ok(text: str, plan: Plan, tmp_path: Path) -> bool:
    problem = tmp_path / "val-problem.pddl"
    problem.write_text(text)
    run = val_validate(TABLETOP_DOMAIN, problem, plan.to_text(), tmp_path)
    return run.returncode == 0 and "Plan valid" in run.stdout


def _towers(n: int, seed: int) -> str:
    from goalscene.problems.towers import problem_text, random_scene

    return problem_text(random_scene(n, np.random.default_rng(seed)))


def test_successors_match_every_operator_checked_and_the_simulator(tmp_path):
    """Random walks in the translated task: the indexed successor generator finds exactly the
    operators a brute-force check finds applicable, and the simulator accepts every walk, with
    the same verdict on the goal."""
    from goalscene.planner.sas import Successors
    from goalscene.planner.simulate import simulate

    text = _towers(6, 5)
    sas, task = _translate(text, tmp_path), _task(text)
    successors = Successors(sas)
    rng = np.random.default_rng(0)
    for _ in range(20):
        state, walk = sas.init, []
        for _ in range(12):
            found = sorted(i for i, _ in successors(state))
            brute = [i for i, op in enumerate(sas.operators) if all(state[v] == x for v, x in op.pre)]
            assert found == brute and found
            walk.append(int(rng.choice(found)))
            state = sas.operators[walk[-1]].apply(state)
        verdict = simulate(task.domain, task.problem, _plan(sas, walk))
        assert verdict.valid == sas.is_goal(state)
        assert verdict.valid or verdict.failed_step is None  # never an inapplicable step


def test_action_elimination_drops_a_pointless_round_trip(tmp_path):
    """seed's optimal plan with the pot picked and put back where it stood inserted first."""
    from goalscene.planner import plan_problem
    from goalscene.planner.neighbourhood import eliminate_actions

    text = (PROBLEMS_DIR / "seed.pddl").read_text()
    sas = _translate(text, tmp_path)
    best = plan_problem("seed", engine="fast-downward-opt", timeout=60).plan
    detour = (Action("pick", ("fetch", "pot", "table", "q-pot")), Action("place", ("fetch", "pot", "table", "q-pot")))
    padded = Plan(detour + best.actions)
    assert _val_ok(text, padded, tmp_path)
    assert _plan(sas, eliminate_actions(sas, _indices(sas, padded))) == best


def test_an_invalid_plan_is_left_to_its_caller(tmp_path):
    from goalscene.planner.neighbourhood import eliminate_actions

    sas = _translate((PROBLEMS_DIR / "seed.pddl").read_text(), tmp_path)
    plan = _indices(sas, Plan((Action("place", ("fetch", "pot", "table", "q-left")),)))
    assert eliminate_actions(sas, plan) == plan


@pytest.mark.parametrize("n,seed", [(8, 0), (10, 1), (12, 2)])
def test_neighbourhood_search_keeps_plans_valid_and_never_longer(n, seed, tmp_path):
    from goalscene.planner import PDDLSource, plan_problem
    from goalscene.planner.neighbourhood import Successors, eliminate_actions, pngs

    text = _towers(n, seed)
    sas = _translate(text, tmp_path)
    first = plan_problem(PDDLSource(text), engine="fast-downward", timeout=60).plan
    steps = _indices(sas, first)
    shorter = eliminate_actions(sas, steps)
    assert len(shorter) <= len(steps) and _val_ok(text, _plan(sas, shorter), tmp_path)
    better = pngs(sas, Successors(sas), shorter, 3000)
    assert len(better) <= len(shorter) and _val_ok(text, _plan(sas, better), tmp_path)


def test_neighbourhood_search_shortens_a_seeded_lama_first_plan(tmp_path):
    """towers8, seed 0: LAMA-first's plan has detours that merging moves does not remove (28
    actions, 24 merged); the neighbourhood of 20,000 states holds a 20-action plan."""
    from goalscene.planner import PDDLSource, plan_problem
    from goalscene.planner.improve import merge_moves
    from goalscene.planner.neighbourhood import Successors, pngs

    text = _towers(8, 0)
    sas, task = _translate(text, tmp_path), _task(text)
    first = plan_problem(PDDLSource(text), engine="fast-downward", timeout=60).plan
    merged = merge_moves(task.domain, task.problem, first)
    better = _plan(sas, pngs(sas, Successors(sas), _indices(sas, merged), 20_000))
    assert len(better) < len(merged) < len(first), (len(better), len(merged), len(first))
    assert _val_ok(text, better, tmp_path)


def test_improver_in_slices_matches_one_search_and_proves_a_small_optimum(tmp_path):
    """reverse's whole state space fits the neighbourhood: the improver ends with a proven
    optimum, equal to fast-downward-opt's length, whether it works in many slices or one; a
    plan no shorter than its best is not taken."""
    from goalscene.planner import plan_problem
    from goalscene.planner.neighbourhood import Improver

    text = (PROBLEMS_DIR / "reverse.pddl").read_text()
    sas = _translate(text, tmp_path)
    best = plan_problem("reverse", engine="fast-downward-opt", timeout=60).plan
    round_trip = (Action("unstack", ("fetch", "a", "b")), Action("stack", ("fetch", "a", "b", "block")))
    detour, optimum = _indices(sas, Plan(round_trip + best.actions)), len(best)
    answers = []
    for slice_s in (1e-4, 10.0):
        improver = Improver(sas)
        assert improver.offer(detour) and not improver.offer(detour)
        while not improver.done:
            improver.work(slice_s)
        answers.append(improver.best)
        assert improver.optimal and len(improver.best) == optimum
    assert answers[0] == answers[1]


def test_anytime_plans_eliminate_the_steps_of_each_plan_file(tmp_path):
    """stack3's plan with c, which the goal leaves where it is, picked and put back first: one
    move, which merging moves keeps; action elimination drops it, VAL-valid."""
    from goalscene.planner import plan_problem
    from goalscene.planner.anytime import AnytimePlans

    text = (PROBLEMS_DIR / "stack3.pddl").read_text()
    _translate(text, tmp_path)
    best = plan_problem("stack3", engine="fast-downward-opt", timeout=60).plan
    round_trip = (
        Action("pick", ("fetch", "c", "table", "table-q3")),
        Action("place", ("fetch", "c", "table", "table-q3")),
    )
    padded = Plan(round_trip + best.actions)
    (tmp_path / "sas_plan.1").write_text(padded.to_text() + f"; cost = {len(padded)} (unit cost)\n")
    (tmp_path / "sas_plan.2").write_text(padded.to_text())  # still being written: no cost line
    merged_only = AnytimePlans(_task(text), tmp_path, eliminate=False)
    merged_only.update()
    found = AnytimePlans(_task(text), tmp_path)
    found.update()
    assert _val_ok(text, padded, tmp_path)
    assert [len(p) for p in merged_only.plans()] == [len(padded)]
    assert min(len(p) for p in found.plans()) == len(best) == 4
    assert all(_val_ok(text, p, tmp_path) for p in found.plans())


def test_the_engine_with_neighbourhood_search_proves_a_small_optimum(tmp_path):
    """The anytime engine with plan neighbourhood graph search on: reverse's state space is
    searched whole, so it stops early with the optimum, VAL-valid."""
    from goalscene.planner import load_task
    from goalscene.planner.engines import FastDownwardAnytime
    from goalscene.planner.supervise import Deadline

    class WithNeighbourhood(FastDownwardAnytime):
        neighbourhood = True

    text = (PROBLEMS_DIR / "reverse.pddl").read_text()
    result = WithNeighbourhood().solve(load_task("reverse"), Deadline.after(20))
    assert result.plan is not None and len(result.plan) == 6, result.message
    assert _val_ok(text, result.plan, tmp_path)
