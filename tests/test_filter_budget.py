"""The time budget (an anytime estimate) and the progress over every stage: the filter run with a
scorer computed by hand on a fake clock that advances one second per scoring call, so what is cut
where does not depend on this machine's speed."""

import math
from unittest import mock

import numpy as np
import pytest

from goalscene.cli import main
from goalscene.domain.errors import PerceptionBudgetError
from goalscene.domain.rotations import rotation_angle
from goalscene.perception.filter import FilterParams, Hypothesis, ParticleFilter, ParticleFilterEstimator, moves
from goalscene.perception.filter import filter as filter_module
from goalscene.perception.filter.budget import MAX_BUDGET, Deadline, WorkMeter, work_plan
from goalscene.perception.frames import load_meshes, write_frame
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame


class FakeClock:
    """Seconds that pass only when `tick` is called (here: once per scoring call)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def tick(self, seconds: float = 1.0) -> None:
        self.now += seconds


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    f = synthetic_frame(
        np.random.default_rng(6), tmp_path_factory.mktemp("budget"), n_objects=2, intrinsics=PRIMESENSE.scaled(0.5)
    )
    names = list(f.ground_truth)
    return f, names, load_meshes(f, names)


def _timed_scorer(gt: np.ndarray, clock: FakeClock):
    """Minus the squared pose error to `gt` (K, 4, 4); each call takes one second of `clock`."""

    def score(T: np.ndarray) -> np.ndarray:
        clock.tick()
        dt = np.linalg.norm(T[:, :, :3, 3] - gt[None, :, :3, 3], axis=2)
        dr = rotation_angle(T[:, :, :3, :3], gt[None, :, :3, :3])
        return -1e4 * np.sum((dt / 0.01) ** 2 + (dr / 0.2) ** 2, axis=1)

    return score


def _run(scene, budget, iterations=40, **params):
    """A filter run on the fake clock: (result, clock, ground truth, progress calls as (done,
    total, stage, fake seconds), the run's WorkMeter)."""
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    clock = FakeClock()
    calls = []

    def progress(done, total, score, *, stage=""):
        calls.append((done, total, stage, clock.now))

    p = FilterParams(particles=40, iterations=iterations, **params)
    pf = ParticleFilter(meshes, names, f, np.random.default_rng(0), p, scorer=_timed_scorer(gt, clock))
    meters = []

    class Recorded(WorkMeter):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            meters.append(self)

    with mock.patch.object(filter_module, "WorkMeter", Recorded):
        res = pf.run(progress, deadline=Deadline(budget, clock))
    return res, clock, gt, calls, meters[0]


@pytest.fixture(scope="module")
def full(scene):
    return _run(scene, None)


@pytest.fixture(scope="module")
def cut30(scene):
    return _run(scene, 30.0)


def test_without_a_budget_every_stage_runs(full):
    res, _, _, _, meter = full
    assert res.cut == "" and len(res.trace) == 40 + 1  # every iteration, then the refinement
    # the plan the progress is costed on is the work the run did, piece for piece
    plan, _ = work_plan(FilterParams(particles=40, iterations=40), 2, 20)
    jobs = meter.count.pop("multistart")
    assert 2 <= jobs <= plan.pop("multistart")  # a job per kept partial scene: at most the beam's
    assert dict(meter.count) == {k: n for k, n in plan.items() if n} and not +meter.remaining


def test_a_budget_spent_in_the_joint_stage_returns_the_best_scene_so_far(full, cut30):
    res, clock, gt, _, _ = cut30
    assert res.cut in ("joint", "moves") and np.isfinite(res.score)
    assert 20 < len(res.trace) < 40  # the search ran (20 iterations), the joint stage did not end
    assert clock.now <= 30.0 + 40  # stopped at a check after the deadline: one stage's step at most
    assert clock.now < full[1].now
    assert res.T_camera_objects.shape == (2, 4, 4) and np.all(res.T_camera_objects[:, 0, 3] < 10)  # none parked
    assert np.all(np.diff(res.trace) >= 0) and res.score == max(res.trace)


def test_a_budget_spent_before_every_object_is_placed_is_an_error(scene):
    with pytest.raises(PerceptionBudgetError, match=r"budget of 1.5 s .* after placing 1 of 2 objects"):
        _run(scene, 1.5)
    assert PerceptionBudgetError.exit_code == 16


def test_a_budget_the_set_up_spent_is_an_error_before_any_search_work(scene):
    """A deadline already passed when the run starts (the estimator's set-up spent it) can give no
    whole scene of 2 objects: the error comes at once, not after a first object's multi-start."""
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    clock = FakeClock()
    pf = ParticleFilter(
        meshes,
        names,
        f,
        np.random.default_rng(0),
        FilterParams(particles=40, iterations=40),
        scorer=_timed_scorer(gt, clock),
    )
    deadline = Deadline(1.0, clock)
    clock.tick(2.0)  # the set-up's seconds
    with pytest.raises(PerceptionBudgetError, match="after placing 0 of 2 objects"):
        pf.run(deadline=deadline)
    assert clock.now == 2.0  # no scoring call


def test_a_budget_spent_in_the_last_objects_search_still_gives_a_whole_scene(scene):
    # object 1: multi-start, 10 iterations, injection (12 s); object 2's multi-start at 13 s
    res, clock, _, _, _ = _run(scene, 14.5)
    assert res.cut == "search" and np.isfinite(res.score) and len(res.trace) < 20
    assert np.all(res.T_camera_objects[:, 0, 3] < 10)


@pytest.mark.parametrize("which", ["full", "cut30"])
def test_progress_covers_every_stage_and_reaches_its_total_once_at_the_end(request, which):
    _, _, _, calls, _ = request.getfixturevalue(which)
    done = [c[0] for c in calls]
    assert all(0 <= d <= t for d, t, _, _ in calls) and np.all(np.diff(done) >= 0)
    assert [d == t for d, t, _, _ in calls].count(True) == 1 and calls[-1][0] == calls[-1][1]
    stages = {c[2] for c in calls[:-1]}
    if which == "full":
        assert {"search", "joint", "moves", "refine"} <= stages and calls[-1][2] == "done"
    else:
        assert "cut by the budget" in calls[-1][2]


def test_the_time_estimate_is_honest_once_each_kind_of_work_has_run(full):
    """After the first round of global moves, every report's done/total is the elapsed share of
    the whole run's (fake) seconds within 15 %: the bar's extrapolated time left is honest."""
    _, clock, _, calls, _ = full
    stages = [c[2] for c in calls]
    i = stages.index("moves")
    while stages[i] == "moves":  # past the first round of moves
        i += 1
    later = calls[i:]
    assert len(later) > 5
    assert all(abs(d / t - now / clock.now) < 0.15 for d, t, _, now in later), [
        (round(d / t, 2), round(now / clock.now, 2)) for d, t, _, now in later
    ]


def test_the_work_meter_on_a_plan_it_can_count():
    """Ten iterations of 1 s, then a refinement of 5 s: done/total follows the seconds once both
    have run; with a budget the share of the budget spent wins where it is larger."""
    clock = FakeClock()
    calls = []
    m = WorkMeter(
        lambda d, t, s, *, stage="": calls.append((d, t)), {"iteration": 10, "refine": 1}, Deadline(None, clock)
    )
    for _ in range(10):
        clock.tick(1.0)
        m.done("iteration", 0.0, "joint")
    assert calls[-1] == (10, 16)  # the refinement's prior: 6 iterations
    clock.tick(10.0)
    m.done("refine", 0.0, "refine")
    m.finish(0.0, "done")
    assert calls[-1] == (calls[-1][1],) * 2 and len(calls) == 12
    clock2 = FakeClock()
    calls2 = []
    m2 = WorkMeter(lambda d, t, s, *, stage="": calls2.append((d, t)), {"iteration": 100}, Deadline(10.0, clock2))
    clock2.tick(5.0)
    m2.done("iteration", 0.0, "joint")
    assert calls2[-1] == (50, 100)  # half the budget spent, 1 % of the work done


def test_a_piece_predicted_to_end_past_the_deadline_is_not_started():
    clock = FakeClock()
    m = WorkMeter(None, {"iteration": 10, "swaps": 2}, Deadline(20.0, clock))
    assert m.affords("swaps", "moves")  # nothing measured yet: no prediction
    clock.tick(1.0)
    m.done("iteration", 0.0, "joint")
    clock.tick(8.0)
    m.done("swaps", 0.0, "moves")  # 8 s a round of swaps
    assert m.affords("iteration", "joint") and m.affords("swaps", "moves") and m.cut == ""  # 9 + 8 < 20
    clock.tick(4.0)
    assert m.affords("iteration", "joint") and not m.affords("swaps", "moves") and m.cut == "moves"  # 13 + 8 > 20
    assert not m.expired()


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, MAX_BUDGET * 2])
def test_a_nonsensical_budget_is_refused(bad):
    with pytest.raises(ValueError, match="budget"):
        FilterParams(budget=bad)
    with pytest.raises(ValueError, match="budget"):
        Deadline(bad)


@pytest.fixture(scope="module")
def frame_dir(tmp_path_factory, scene):
    f, _, _ = scene
    folder = tmp_path_factory.mktemp("cli") / "frame"
    write_frame(f, folder)
    return folder, f


@pytest.mark.parametrize("value", ["0", "-2", "nan", "inf", "1e9", "soon"])
def test_a_bad_budget_on_the_command_line_is_one_line_exit_2(frame_dir, tmp_path, capsys, value):
    folder, f = frame_dir
    argv = ["perceive", str(folder), "--objects", *f.ground_truth, "--out", str(tmp_path / "x.json"), "--budget", value]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err and "argument --budget" in err.splitlines()[-1]
    assert not (tmp_path / "x.json").exists()


def test_a_budget_too_small_for_any_scene_is_one_line_exit_16(frame_dir, tmp_path, capsys):
    folder, f = frame_dir
    out = tmp_path / "x.json"
    argv = ["perceive", str(folder), "--objects", *f.ground_truth, "--out", str(out), "--budget", "0.001", "--quiet"]
    assert main(argv) == 16
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "budget of 0.001 s" in err and "after placing 0 of 2" in err
    assert not out.exists()


def test_the_estimator_counts_its_set_up_in_the_budget(scene, monkeypatch):
    f, names, _ = scene
    clock = FakeClock()
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    est = ParticleFilterEstimator(
        particles=40, iterations=40, budget=30.0, scorer=_timed_scorer(gt, clock), clock=clock
    )
    e = est.estimate(f, names, np.random.default_rng(0))
    assert est.last_result is not None and est.last_result.cut in ("joint", "moves")
    assert [o.name for o in e.objects] == names and len(e.trace) < 40
    from goalscene.perception import frames

    def slow_load(frame, object_names):  # the set-up (its meshes) takes the whole 30 s on the fake clock
        clock.tick(30.0)
        return load_meshes(frame, object_names)

    monkeypatch.setattr(frames, "load_meshes", slow_load)
    with pytest.raises(PerceptionBudgetError, match="after placing 0 of 2 objects"):
        est.estimate(f, names, np.random.default_rng(0))


def test_perceive_says_the_budget_cut_it_in_the_json_and_on_stdout(frame_dir, tmp_path, capsys, monkeypatch):
    import json

    from goalscene.perception import cmd_perceive

    folder, f = frame_dir
    names = list(f.ground_truth)
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    clock = FakeClock()

    def fake_estimator(args):  # the command's estimator, on the fake clock, with the command's budget
        options = {"particles": 40, "iterations": 40, "budget": args.budget}
        return ParticleFilterEstimator(scorer=_timed_scorer(gt, clock), clock=clock, **options)

    monkeypatch.setattr(cmd_perceive, "estimator_from_args", fake_estimator)
    out = tmp_path / "e.json"
    assert main(["perceive", str(folder), "--objects", *names, "--out", str(out), "--budget", "14.5", "--quiet"]) == 0
    assert json.loads(out.read_text())["budget"] == {"seconds": 14.5, "cut": "search"}
    assert "cut by the 14.5 s budget in the search stage" in capsys.readouterr().out


def test_eval_pose_counts_the_frames_the_budget_cut():
    from goalscene.perception.cmd_eval import format_table

    row = {"frame": "a", "object": "x", "add": 0.001, "add_s": 0.001, "ok": True, "seconds": 1.0, "cut": ""}
    rows = [row, {**row, "object": "y"}, {**row, "frame": "b", "cut": "moves"}]
    assert "cut by the time budget: 1 of 2 frames" in format_table(rows)
    assert "cut by" not in format_table(rows[:2])


def test_a_global_move_running_when_the_deadline_passes_stops_at_its_next_device_call(scene):
    f, names, meshes = scene
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    clock = FakeClock()
    p = FilterParams(particles=40, iterations=4)
    pf = ParticleFilter(meshes, names, f, np.random.default_rng(0), p, scorer=_timed_scorer(gt, clock))
    wrong = gt.copy()
    wrong[[0, 1], :3, 3] = gt[[1, 0], :3, 3]  # the objects' places swapped: the moves have work to do
    best = Hypothesis(wrong, float(pf.score(wrong[None])[0]))
    T = np.repeat(wrong[None], 40, axis=0)
    lw = np.full(40, best.score)
    meter = WorkMeter(None, {"swaps": 1, "exchange": 1, "replace": 1, "replace-pairs": 1}, Deadline(3.0, clock))
    out = moves.global_moves(pf, T, lw, best, last=True, meter=meter)  # nothing measured yet: every kind starts
    assert meter.cut == "moves" and clock.now <= 1 + 3.0 + 1  # one scoring call past the deadline at most
    assert out.score >= best.score and pf.moves_meter is None
    clock.now = 0.0
    unbudgeted = moves.global_moves(pf, T.copy(), lw.copy(), best, last=True)
    assert clock.now > 10 and unbudgeted.score > best.score  # without one, the moves run (and help)
