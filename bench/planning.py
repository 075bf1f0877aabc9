"""Planning benchmark: plan quality and time per engine, and the overhead of `goalscene plan`.

`quality` (the default): every engine on the shipped scenes and on seeded random towers
(problems.towers.random_scene); each plan's length against the optimum (where fast-downward-opt
proves it within its timeout) and against a lower bound (planner.bounds: two actions for every
object that must move, four for one that must leave its goal support and come back). Timeouts
are recorded, not dropped; the slow engines (fast-downward-opt, pyperplan) run only up to
`--slow-up-to` objects (they time out from 15-20 on), rows beyond say `not run`. Besides the
engines of planner.engines, two variants of the anytime engine run in the same run:
`anytime-lama2011` (the anytime engine before the FF iterations and action elimination, commit
ec08512: LAMA-2011's iterations, merged moves only) and `anytime-pngs` (today's engine with plan
neighbourhood graph search on the best plan while the search runs, half of each look at it).
Writes bench/results/planning.csv.

`overhead`: wall time of `goalscene plan seed` in fresh processes, this tree against an older
revision (`--baseline`, a link tree of `git archive`, before or after issue 15's front end),
alternated in one run, and where the time of each tree's command goes.

    .venv/bin/python -m bench.planning [quality] [--sizes 3 5 8 10 15 20 25 50] [--instances 2]
        [--large-instances 3] [--timeout 10] [--engines ...] [--slow-up-to 20]
    .venv/bin/python -m bench.planning overhead [--baseline REV] [--repeats 5]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]
ENGINES = (
    "fast-downward",
    "fast-downward-anytime",
    "anytime-lama2011",
    "anytime-pngs",
    "fast-downward-opt",
    "pyperplan",
)
SLOW = ("fast-downward-opt", "pyperplan")
# The anytime engine's search before this bench's comparison (commit ec08512): LAMA-2011's iterations.
_LAMA_2011 = (
    "let(hlm1,eval_modify_costs(landmark_sum(lm_factory=lm_reasonable_orders_hps(lm_rhw()),pref=false),cost_type=one),"
    "let(hff1,eval_modify_costs(ff(),cost_type=one),"
    "let(hlm,landmark_sum(lm_reasonable_orders_hps(lm_rhw()),pref=true),let(hff,ff(),"
    "iterated([lazy_greedy([hff1,hlm1],preferred=[hff1,hlm1],cost_type=one,reopen_closed=false),"
    "lazy_greedy([hff,hlm],preferred=[hff,hlm]),"
    + ",".join(f"lazy_wastar([hff,hlm],preferred=[hff,hlm],w={w})" for w in (5, 3, 2, 1))
    + "],repeat_last=true)))))"
)
LARGE = 25  # [objects] from this size on, `--large-instances` instances (the slow part of the run)
BASELINE = "d28b9b3^"  # the tree before issue 15's planner front end


def _instances(sizes, instances: int, large_instances: int, seed: int) -> list[tuple[str, int, str]]:
    """(name, objects, PDDL text): the shipped scenes, then random towers."""
    from goalscene.problems import PROBLEMS_DIR, shipped_scenes
    from goalscene.problems.towers import problem_text, random_scene

    jobs = []
    for name in shipped_scenes():
        text = (PROBLEMS_DIR / f"{name}.pddl").read_text()
        jobs.append((name, _movables(text), text))
    rng = np.random.default_rng(seed)
    for n in sizes:
        for i in range(instances if n < LARGE else large_instances):
            jobs.append((f"towers{n}-{i}", n, problem_text(random_scene(n, rng, f"towers{n}-{i}"))))
    return jobs


def _movables(text: str) -> int:
    from goalscene.planner import PDDLSource, load_task

    return sum(t == "movable" for t in load_task(PDDLSource(text)).problem.objects.values())


def _variants() -> dict:
    """The bench-only variants of the anytime engine (see the module's docstring), by name."""
    from goalscene.planner.engines import FastDownwardAnytime

    class Lama2011(FastDownwardAnytime):
        name = "anytime-lama2011"
        eliminate = False
        search_options = ("--search", _LAMA_2011)

    class WithNeighbourhood(FastDownwardAnytime):
        name = "anytime-pngs"
        neighbourhood = True

    return {e.name: e for e in (Lama2011, WithNeighbourhood)}


def _solve(text: str, name: str, engine: str, timeout: float):
    """`plan_problem` for the engines of planner.engines, `Engine.solve` for the bench's variants."""
    from goalscene.planner import PDDLSource, load_task, plan_problem
    from goalscene.planner.supervise import Deadline

    variants = _variants()
    if engine not in variants:
        return plan_problem(PDDLSource(text, name), engine=engine, timeout=timeout)
    deadline = Deadline.after(timeout)
    start = time.perf_counter()
    result = variants[engine]().solve(load_task(PDDLSource(text, name)), deadline)
    return dataclasses.replace(result, total_time=time.perf_counter() - start)


def quality(
    sizes, instances: int, large_instances: int, timeout: float, seed: int, engines, slow_up_to: int
) -> list[dict]:
    from goalscene.planner import PDDLSource, load_task
    from goalscene.planner.bounds import tabletop_lower_bound

    rows = []
    for name, n, text in _instances(sizes, instances, large_instances, seed):
        task = load_task(PDDLSource(text, name))
        bound = tabletop_lower_bound(task.domain, task.problem) or 0
        results = {e: _solve(text, name, e, timeout) for e in engines if e not in SLOW or n <= slow_up_to}
        opt = results.get("fast-downward-opt")
        optimum = len(opt.plan) if opt is not None and opt.plan is not None else None
        for engine in engines:
            r = results.get(engine)
            length = len(r.plan) if r is not None and r.plan is not None else None
            row = dict(
                instance=name,
                n_objects=n,
                engine=engine,
                status=r.status.value if r is not None else "not run",
                plan_length=length if length is not None else "",
                optimum=optimum if optimum is not None else "",
                lower_bound=bound,
                vs_optimum=round(length / optimum, 3) if length and optimum else "",
                vs_bound=round(length / bound, 3) if length and bound else "",
                total_time=round(r.total_time, 3) if r is not None else "",
            )
            print(",".join(str(v) for v in row.values()), flush=True)
            rows.append(row)
    return rows


def summary(rows: list[dict]) -> None:
    """Per engine: solved, worst ratio to the optimum, and per size from LARGE objects on the
    median (max) ratio to LAMA-first's length and to the lower bound; then, per large instance,
    LAMA-first's length over the bound (below 1 / 0.75 no plan can be 0.75x LAMA-first's)."""
    first = {r["instance"]: r["plan_length"] for r in rows if r["engine"] == "fast-downward" and r["plan_length"]}
    sizes = sorted({r["n_objects"] for r in rows if r["n_objects"] >= LARGE and r["instance"].startswith("towers")})
    for engine in dict.fromkeys(r["engine"] for r in rows):
        mine = [r for r in rows if r["engine"] == engine and r["status"] != "not run"]
        solved = [r for r in mine if r["plan_length"] != ""]
        vs_opt = [r["vs_optimum"] for r in solved if r["vs_optimum"] != ""]
        line = f"{engine}: solved {len(solved)}/{len(mine)}; vs optimum max {max(vs_opt, default=float('nan')):.2f} "
        line += f"({len(vs_opt)} known)"
        for n in sizes:
            big = [r for r in solved if r["n_objects"] == n and r["instance"] in first]
            if big:
                ratios = [r["plan_length"] / first[r["instance"]] for r in big]
                line += f"; {n} objects: vs LAMA-first {statistics.median(ratios):.2f} (max {max(ratios):.2f}),"
                line += f" vs bound {statistics.median(r['vs_bound'] for r in big):.2f},"
                line += f" time max {max(r['total_time'] for r in big):.1f} s ({len(big)})"
        print(line)
    for r in rows:
        if r["engine"] == "fast-downward" and r["n_objects"] >= LARGE and r["plan_length"] and r["lower_bound"]:
            ratio = r["plan_length"] / r["lower_bound"]
            verdict = "0.75x attainable at best" if ratio >= 1 / 0.75 else "0.75x unattainable"
            print(
                f"{r['instance']}: LAMA-first {r['plan_length']} / bound {r['lower_bound']} = {ratio:.2f} ({verdict})"
            )


# --- overhead of `goalscene plan seed` -----------------------------------------------------------


def _link_tree(rev: str, where: Path) -> Path:
    """A `goalscene` namespace of revision `rev` under `where` (as pyproject's package-dir maps it)."""
    src = where / "src"
    src.mkdir()
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    ns = where / "ns" / "goalscene"
    ns.mkdir(parents=True)
    for f in (src / "goalscene").glob("*.py"):
        (ns / f.name).write_bytes(f.read_bytes())
    for stage in ("domain", "problems", "perception", "planner", "grasping", "execution"):
        if (src / stage).is_dir():
            (ns / stage).symlink_to(src / stage)
    return where / "ns"


# Where the baseline's `plan seed` went (its API: UP parse in the caller, UP's engine in a fork).
_BASELINE_PHASES = """
import time
t = time.perf_counter()
from goalscene.cli import build_parser; build_parser()
from unified_planning.io import PDDLReader; import unified_planning.shortcuts
t1 = time.perf_counter(); print(f"  imports + parser (Unified Planning): {t1 - t:.3f} s")
from goalscene.planner.problem import load_problem
from goalscene.problems import resolve_problem
p = load_problem(resolve_problem("seed"))
t2 = time.perf_counter(); print(f"  Unified Planning parses the PDDL: {t2 - t1:.3f} s")
from goalscene.planner.engines import get_engine
r = get_engine("fast-downward").solve(p, timeout=60)
t3 = time.perf_counter(); print(f"  fork, UP writes PDDL, Fast Downward, UP validation: {t3 - t2:.3f} s")
print(f"    of which inside the child: {r.solve_time:.3f} s")
"""


def _time_command(pythonpath: str | None, problem: str = "seed") -> float:
    code = f"import sys; from goalscene.cli import main; sys.exit(main(['plan', {problem!r}]))"
    env = None
    if pythonpath is not None:
        env = dict(os.environ, PYTHONPATH=pythonpath)  # run from "/", so no goalscene/ shadows it
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd="/", check=False)
    wall = time.perf_counter() - start
    if run.returncode != 0 or not run.stdout.startswith("("):
        raise RuntimeError(f"goalscene plan seed failed: {run.stderr.strip()}")
    return wall


def phases() -> dict[str, float]:
    """Where this tree's `goalscene plan seed` spends its time [s], measured in one process."""
    out = {}
    start = time.perf_counter()
    from goalscene.cli import build_parser

    build_parser()
    out["imports + parser"] = time.perf_counter() - start
    from goalscene.domain.scenefile import load_goal_scene
    from goalscene.planner import load_task
    from goalscene.planner.engines import get_engine
    from goalscene.planner.supervise import Deadline
    from goalscene.problems import resolve_problem

    t = time.perf_counter()
    task = load_task("seed")
    out["read + check PDDL"] = time.perf_counter() - t
    t = time.perf_counter()
    load_goal_scene(resolve_problem("seed"))
    out["sidecar check (concurrent with the search)"] = time.perf_counter() - t
    t = time.perf_counter()
    result = get_engine("fast-downward").solve(task, Deadline.after(60))
    out["child: fork, Fast Downward driver, translate, search, validation"] = time.perf_counter() - t
    out["  of which inside the child"] = result.solve_time
    return out


def overhead(baseline: str, repeats: int) -> None:
    from goalscene.problems import PROBLEMS_DIR

    with tempfile.TemporaryDirectory(prefix="goalscene-bench-") as tmp:
        old_path = str(_link_tree(baseline, Path(tmp)))
        bare = Path(tmp) / "bare" / "seed.pddl"  # the same problem without its sidecar
        bare.parent.mkdir()
        bare.write_text((PROBLEMS_DIR / "seed.pddl").read_text())
        _time_command(None), _time_command(old_path)  # warm the file cache
        times: dict[str, list[float]] = {baseline: [], "this tree": [], "this tree, no sidecar": []}
        for _ in range(repeats):
            times["this tree"].append(_time_command(None))
            times[baseline].append(_time_command(old_path))
            times["this tree, no sidecar"].append(_time_command(None, str(bare)))
        print(f"goalscene plan seed, median of {repeats} fresh processes each, alternated:")
        for name, walls in times.items():
            print(f"  {name}: {statistics.median(walls):.3f} s  (all: {', '.join(f'{x:.2f}' for x in walls)})")
        base = statistics.median(times[baseline])
        print(f"  ratio this tree / {baseline}: {statistics.median(times['this tree']) / base:.2f}")
        print(f"{baseline}'s phases, in one process:")
        if (Path(tmp) / "src" / "planner" / "frontend.py").is_file():  # the front end of issue 15: this API
            env = dict(os.environ, PYTHONPATH=os.pathsep.join([old_path, str(REPO)]))  # its goalscene, our bench
            subprocess.run([sys.executable, "-c", _FRONTEND_PHASES], env=env, cwd="/", check=True)
        else:
            env = dict(os.environ, PYTHONPATH=old_path)
            subprocess.run([sys.executable, "-c", _BASELINE_PHASES], env=env, cwd="/", check=True)
    print("this tree's phases, in one process:")
    print_phases()


def print_phases() -> None:
    """Print `phases()` of the goalscene this interpreter imports."""
    for name, seconds in phases().items():
        print(f"  {name}: {seconds:.3f} s")


# The same, for a baseline from after the front end (planner.frontend) was rebuilt.
_FRONTEND_PHASES = "from bench.planning import print_phases; print_phases()"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", nargs="?", choices=("quality", "overhead"), default="quality")
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 5, 8, 10, 15, 20, 25, 50])
    parser.add_argument("--instances", type=int, default=2, help=f"random instances per size below {LARGE}")
    parser.add_argument("--large-instances", type=int, default=3, help=f"random instances per size from {LARGE}")
    parser.add_argument("--timeout", type=float, default=10.0, help="[s] per engine and instance")
    parser.add_argument("--engines", nargs="+", default=list(ENGINES))
    parser.add_argument("--slow-up-to", type=int, default=20, help=f"[objects] largest size {', '.join(SLOW)} run on")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--baseline", default=BASELINE, help="git revision to compare the overhead with")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    if args.mode == "overhead":
        overhead(args.baseline, args.repeats)
        return 0
    print("instance,n_objects,engine,status,plan_length,optimum,lower_bound,vs_optimum,vs_bound,total_time")
    rows = quality(
        args.sizes, args.instances, args.large_instances, args.timeout, args.seed, args.engines, args.slow_up_to
    )
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "planning.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary(rows)
    print(f"wrote {args.out / 'planning.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
