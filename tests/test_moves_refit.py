"""The misfits searched again together (`moves.refit`): how much of each object's shown surface
the readings bear out (`moves.fit_shares`), and a cycle of objects at each other's places put back
by placing all of them at once, on a synthetic frame scored by the Warp CPU likelihood."""

import numpy as np
import pytest
from helpers import pose_cost

from goalscene.perception.filter import FilterParams, Hypothesis, ParticleFilter, moves
from goalscene.perception.filter.params import PARK
from goalscene.perception.frames import load_meshes
from goalscene.perception.synthetic import PRIMESENSE, synthetic_frame


def _scene(tmp_path_factory, seed: int):
    """Three objects of a seeded synthetic frame, the filter scoring with its default likelihood."""
    f = synthetic_frame(
        np.random.default_rng(seed), tmp_path_factory.mktemp("refit"), n_objects=3, intrinsics=PRIMESENSE.scaled(0.5)
    )
    names = list(f.ground_truth)
    gt = np.stack([f.ground_truth[n].matrix for n in names])
    params = FilterParams(particles=40, iterations=1)
    return gt, ParticleFilter(load_meshes(f, names), names, f, np.random.default_rng(0), params)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A cylinder, a box and a cylinder (frame seed 0), where no pair swap undoes the cycle below."""
    return _scene(tmp_path_factory, 0)


@pytest.fixture(scope="module")
def boxes(tmp_path_factory):
    """A box, a cylinder and a box (frame seed 2)."""
    return _scene(tmp_path_factory, 2)


@pytest.fixture(scope="module")
def occupied(tmp_path_factory):
    """Two boxes and a cylinder (frame seed 3), the cylinder at the first box's pose borne out
    (it explains that box's shown surface as well as the box does)."""
    return _scene(tmp_path_factory, 3)


def test_the_truth_is_borne_out_and_a_moved_or_parked_object_is_not(scene):
    gt, pf = scene
    shown, share = moves.fit_shares(pf, gt)
    assert np.all(shown > 20) and np.all(share > 0.9)
    off = gt.copy()
    off[0, :3, 3] += 0.04 * pf.plane.normal  # 4 cm up, floating
    off[1, 0, 3] += PARK
    shown2, share2 = moves.fit_shares(pf, off)
    assert share2[0] < 0.5 and shown2[1] == 0 and share2[1] == 0.0
    assert share2[2] > 0.9  # the third one, in place, still shows and is borne out


def test_a_cycle_of_misplaced_objects_is_put_back(scene, monkeypatch):
    gt, pf = scene
    jobs = []
    search = pf.multistarts
    monkeypatch.setattr(pf, "multistarts", lambda js: jobs.extend(js) or search(js))
    cycle = gt.copy()
    for k in range(3):  # object k where object k + 1 is, orientations kept
        cycle[k, :3, 3] = gt[(k + 1) % 3, :3, 3]
    assert min(np.linalg.norm(cycle[k, :3, 3] - gt[k, :3, 3]) for k in range(3)) > 0.05
    before = float(pf.score(cycle[None])[0])
    _, share = moves.fit_shares(pf, cycle)
    assert np.all(share < pf.params.refit_below)
    swapped = moves.swaps(pf, Hypothesis(cycle, before))  # no exchange of two leads out of it
    assert max(np.linalg.norm(swapped.poses[k, :3, 3] - gt[k, :3, 3]) for k in range(3)) > 0.05
    best = moves.refit(pf, Hypothesis(cycle, before))
    assert best.score > before
    assert jobs and all(job.shifted for job in jobs)  # the refit's multi-starts fit the shifted poses too
    for k in range(3):
        assert np.linalg.norm(best.poses[k, :3, 3] - gt[k, :3, 3]) < 0.01


def test_a_right_scene_is_left_as_it_is(scene):
    gt, pf = scene
    right = Hypothesis(gt, float(pf.score(gt[None])[0]))
    assert moves.refit(pf, right) is right


def test_refit_below_is_checked():
    with pytest.raises(ValueError, match="refit_below"):
        FilterParams(refit_below=1.5)


def test_a_pair_swap_also_poses_each_object_over_the_cells_the_other_explained(boxes):
    gt, pf = boxes
    swapped = gt.copy()
    swapped[0, :3, 3], swapped[1, :3, 3] = gt[1, :3, 3], gt[0, :3, 3]
    own = moves._explained_cells(pf, gt)  # each object's cells, which the other now sits on
    cells = {0: own[1], 1: own[0]}
    move = moves._pair_swap(pf, swapped, 0, 1, cells)
    step = move.steps[0](swapped)
    k = step.k
    # the orientations about the partner's position, then the canonical poses over its cells
    n_canonical = len(pf.proposals.canonical(k, cells[1 - k]))
    assert len(step.candidates) == pf.params.particles + n_canonical
    placed = step.candidates[-n_canonical:, k, :3, 3]
    centre = cells[1 - k].mean(axis=0)
    assert np.all(np.linalg.norm(placed - centre, axis=1) < pf.priors[k].radius + 0.01)
    best = moves.swaps(pf, Hypothesis(swapped, float(pf.score(swapped[None])[0])))
    for j in (0, 1):
        assert np.linalg.norm(best.poses[j, :3, 3] - gt[j, :3, 3]) < 0.01


def test_without_the_default_renderer_there_is_nothing_to_refit_with(scene):
    gt, pf = scene
    hand = ParticleFilter(
        load_meshes(pf.frame, pf.names),
        pf.names,
        pf.frame,
        np.random.default_rng(0),
        FilterParams(particles=4, iterations=1),
        scorer=pose_cost(gt),
    )
    assert moves.fit_shares(hand, gt) is None
    wrong = gt.copy()
    wrong[0, :3, 3] += 0.05
    h = Hypothesis(wrong, float(hand.score(wrong[None])[0]))
    assert moves.refit(hand, h) is h


def test_the_pair_swaps_run_again_only_where_the_refit_moved_the_misfits(scene, monkeypatch):
    """`refit` hands the scene its rounds leave to `swaps` once where it scores better than the
    one it was given; where nothing moved, or with `swaps` off, the swaps do not run."""
    gt, pf = scene
    start = Hypothesis(gt, -100.0)
    better = Hypothesis(gt, -50.0)
    calls = []
    monkeypatch.setattr(moves, "swaps", lambda pf_, best: calls.append(best) or best)
    monkeypatch.setattr(moves, "_refit_rounds", lambda pf_, best, rounds: better)
    assert moves.refit(pf, start) is better and calls == [better]
    monkeypatch.setattr(moves, "_refit_rounds", lambda pf_, best, rounds: best)
    assert moves.refit(pf, start) is start and calls == [better]
    monkeypatch.setattr(moves, "_refit_rounds", lambda pf_, best, rounds: better)
    monkeypatch.setattr(pf, "params", FilterParams(particles=40, iterations=1, swaps=False))
    assert moves.refit(pf, start) is better and calls == [better]


def test_the_refit_multi_starts_fit_shifted_poses_too(scene, monkeypatch):
    """A `Job` marked `shifted` fits each canonical pose five times (`Proposals.shifted`), the
    multi-start of the search once; start_shift 0 turns the shifted ones off."""
    from goalscene.perception.filter.filter import Job

    gt, pf = scene
    empty = pf.parked_scene()
    plain, shifted = (len(pf.multistarts([Job(0, empty, 0, [], shifted=s)])[0].scores) for s in (False, True))
    assert shifted == 5 * plain > 0
    monkeypatch.setattr(pf, "params", FilterParams(particles=40, iterations=1, start_shift=0.0))
    assert len(pf.multistarts([Job(0, empty, 0, [], shifted=True)])[0].scores) == plain


def test_an_object_borne_out_at_a_misfits_place_is_found_as_its_occupant(occupied):
    """A cycle whose third object explains the place it took well (the cylinder at the first
    box's place, share >= refit_below) is no misfit: the misfits searched with it held cannot take
    that place back. `_occupants` finds it (the first box, searched alone, fits best where the
    cylinder sits); the true scene has none. End to end, the refit puts the cycle back (which of
    its rounds does it depends on the draws; the rounds' logic is tested below)."""
    gt, pf = occupied
    cycle = gt.copy()
    cycle[2] = gt[0]
    cycle[0, :3, 3], cycle[1, :3, 3] = gt[1, :3, 3], gt[2, :3, 3]
    h = Hypothesis(cycle, float(pf.score(cycle[None])[0]))
    _, share = moves.fit_shares(pf, cycle)
    misfits = [k for k in range(3) if share[k] < pf.params.refit_below]
    assert misfits == [0, 1]
    assert moves._occupants(pf, h, misfits) == [2]
    assert moves._occupants(pf, Hypothesis(gt, 0.0), misfits) == []
    best = moves.refit(pf, h)
    assert max(np.linalg.norm(best.poses[k, :3, 3] - gt[k, :3, 3]) for k in range(3)) < 0.015


def _rounds(pf, gt, monkeypatch, shares, gains, occupants=(2,)):
    """The groups `_refit_rounds` hands `_refit_group`, given the misfits' `shares` per round and
    whether each call gains (`fit_shares`, `_refit_group` and `_occupants` replaced)."""
    groups = []
    shares, gains = iter(shares), iter(gains)
    monkeypatch.setattr(moves, "fit_shares", lambda pf_, T: (np.ones(3, int), np.array(next(shares))))
    monkeypatch.setattr(moves, "_occupants", lambda pf_, best, misfits: list(occupants))

    def group(pf_, best, g):
        groups.append(g)
        return Hypothesis(best.poses, best.score + next(gains))

    monkeypatch.setattr(moves, "_refit_group", group)
    moves._refit_rounds(pf, Hypothesis(gt, -10.0), rounds=3)
    return groups


def test_misfits_that_gain_nothing_are_searched_again_once_with_their_occupants(scene, monkeypatch):
    gt, pf = scene
    assert _rounds(pf, gt, monkeypatch, [[0.1, 0.2, 1.0]], [0.0, 0.0]) == [[0, 1], [0, 1, 2]]
    # a gain of the wider group goes on to the next round; only once wider
    got = _rounds(pf, gt, monkeypatch, [[0.1, 0.2, 1.0]] * 3, [0.0, 1.0, 0.0, 0.0])
    assert got == [[0, 1], [0, 1, 2], [0, 1]]
    assert _rounds(pf, gt, monkeypatch, [[0.1, 0.2, 1.0]], [0.0], occupants=()) == [[0, 1]]


def test_a_single_misfit_is_searched_again_first_and_after_a_gain(scene, monkeypatch):
    """One misfit is a group of its own, in the first round (then widened with its occupants when
    it gains nothing) and after a gain; no misfit, no group."""
    gt, pf = scene
    got = _rounds(pf, gt, monkeypatch, [[0.1, 0.2, 1.0], [0.1, 1.0, 1.0], [1.0, 1.0, 1.0]], [1.0, 1.0])
    assert got == [[0, 1], [0]]
    assert _rounds(pf, gt, monkeypatch, [[0.1, 1.0, 1.0]], [0.0, 0.0]) == [[0], [0, 2]]
    assert _rounds(pf, gt, monkeypatch, [[1.0, 1.0, 1.0]], []) == []


def test_a_refit_group_also_scores_each_member_kept_where_it_is(scene, monkeypatch):
    """The combinations of `_refit_group` give each member its present pose too (beside its
    searched places), less the present scene itself: one member can move while the other stays."""
    gt, pf = scene
    off = gt.copy()
    off[1, :3, 3] += 0.05
    scored = []
    score = pf.score
    monkeypatch.setattr(pf, "score", lambda T, parts=None: scored.append((np.array(T), parts)) or score(T, parts))
    moves._refit_group(pf, Hypothesis(off, float(score(off[None])[0])), [0, 1])
    combos = next(T for T, parts in scored if parts is None)  # the combinations, scored whole in one batch
    kept0 = np.all(np.isclose(combos[:, 0], off[0]), axis=(1, 2))
    kept1 = np.all(np.isclose(combos[:, 1], off[1]), axis=(1, 2))
    assert np.any(kept0 & ~kept1) and np.any(kept1 & ~kept0)
    assert not np.any(kept0 & kept1)
