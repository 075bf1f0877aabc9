"""The filter's settings, its whole-scene hypothesis value, and the parking convention."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Scorer = Callable[[np.ndarray], np.ndarray]
"""Maps scenes (P, K, 4, 4) T_camera_object [m] to log-likelihoods (P,)."""

# An object is parked out of view (not placed yet, or taken out to be searched again) by moving it
# PARK metres along the camera's x axis: it then renders nothing, and no constraint applies to it.
PARK = 50.0


def parked(T: np.ndarray) -> np.ndarray:
    """(P, K) bool: which objects of scenes T (P, K, 4, 4) are parked out of view."""
    return np.asarray(T)[:, :, 0, 3] > 0.5 * PARK


@dataclass(frozen=True, eq=False)
class Hypothesis:
    """A whole-scene hypothesis: every object's pose, `poses` (K, 4, 4) T_camera_object [m] (a
    read-only copy), and its `score`, the constrained log-likelihood (-inf: infeasible or none yet)."""

    poses: np.ndarray
    score: float

    def __post_init__(self) -> None:
        poses = np.array(self.poses, dtype=np.float64)
        poses.setflags(write=False)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "score", float(self.score))

    def improved(self, poses: np.ndarray, score: float) -> Hypothesis:
        """(poses, score) as a new hypothesis if it scores higher than this one, else this one."""
        return Hypothesis(poses, score) if score > self.score else self


@dataclass(frozen=True)
class FilterParams:
    """Settings of the filter; the same defaults serve every frame.

    resolution: the likelihood image's scale of the frame's (0.125 = 80x60 for 640x480), or None:
    the integer block size that brings the focal length nearest `focal` [px] (the same angular
    resolution for every camera: 1/8 for YCB-Video's 1066 px, 1/4 for a PrimeSense's 570 px);
    sigma_*: diffusion at the first and last iteration, translation [m] and rotation [rad];
    ess_*: the effective sample size kept by the annealed lambda_r, as a fraction of particles;
    data_fraction: initial positions seeded from the depth (the rest uniform over the view);
    resting_fraction: initial orientations resting on a box face (the rest uniform on SO(3));
    reseed: the chance, decaying to 0 at half time, that a diffused object is drawn afresh;
    foreground_height: points higher than this above the plane [m] are the objects' (foreground);
    cluster_radius: foreground cells this near [m] are connected (one cluster);
    min_object_height: a cluster of points above the plane lower than this [m] is not an object;
    min_visible: the least share of an object's camera-facing surface not hidden behind the
    observed depth (0, the default: no such bound, since real objects do hide wholly behind
    distractors or in a sensor's shadow, and a bound rejects their true poses: at 0.1, four of
    v2's 83; bench/NOTES.md, session 11; the expected objects must still be in view);
    min_observed: the least share of an object's camera-facing surface in the image that the
    observation bears out, a reading there at most 5 cm behind it (no object is put where the
    sensor returned nothing, e.g. beyond its range, or where it saw past the object: there it would
    explain no pixel and cost little). The true objects of the synthetic and real test frames have
    0.45-0.91 of it borne out (no reading behind any of them), the far-off poses the filter used
    to leave objects at 0.0-0.02 (`constraints.observed_fraction`; 0: off);
    penetration: tolerated penetration [m] into another object (a conservative depth: never deeper
    than the meshes' exact one) and the least tolerated sinking into the table (which grows to the
    plane fit's residual: `constraints.table_tolerance`);
    constraints: apply the physical constraints at all;
    interior_probes: the test between objects reads the interior probes too (a lower bound on the
    separating translation that catches look-alikes overlapping deeply; `constraints`); off (the
    default, as before them) the surface probes alone: on, the 20 synthetic scenes of seed 0 had
    72/80 objects < 1 cm (off: 80/80) on an H200 at 100 x 60, the others 12-73 mm off (bench/NOTES.md);
    refine_top: how many of the best distinct hypotheses ICP refines (0: none);
    turns: the final refinement then turns each object about the support's normal by each of
    `turns` - 1 yaws a full turn apart, fits each alone, and keeps the best where the scene scores
    better (`turns.turn_polish`: a mug's handle, a block's near-alike sides; 0 or 1: off);
    flips: the turns also turn each object upside down at each yaw (a mug standing on its rim);
    search_fraction: the share of the iterations spent on the per-object search;
    oversample: proposals drawn per particle when an object's search starts;
    assign: test the best one-to-one assignment of the objects to the places the estimate and the
    unexplained clusters hold (`moves.assignment`: undoes a cycle of misplaced objects, which no
    pair swap can), with three objects or more; off (the default): on, the 20 v2 scenes at the
    CPU's defaults fell from 77.1 % to 74.7 % of objects < 1 cm (6-8 objects 62 -> 48 %;
    bench/NOTES.md), not yet measured on a GPU;
    swaps: test exchanging each pair of objects' places once the joint stage has started;
    exchange: test re-seeding each object at each cluster of points the estimate leaves unexplained
    (the assignment exchange, with the pair swaps);
    replace: test searching each object (last also each pair of neighbours) afresh with the others
    in place (the leave-one-out and leave-two-out moves);
    refit_below: search the objects whose shown pixels the readings bear out (within 1 cm) less
    than this share again, all of them at once, the others in place (`moves.refit`: undoes a
    cycle of objects at each other's places; 0: off);
    beam: distinct partial scenes the per-object search keeps (each with particles / beam of the
    particles), so that a first object put in the wrong place need not doom the rest;
    restarts: the search and the joint filter run this many times from scratch (the same set-up,
    the generator's stream going on), and the best-scoring scene of all is refined: a search that
    missed the truth's basin (the truth scoring above the estimate) gets another draw;
    icp_iterations, icp_max_distance: the refinement's iterations and correspondence distance [m];
    score_batch: the most scenes one likelihood call scores (the moves batch thousands; a larger
    batch is split; at least `particles`);
    budget: the time budget of an estimate [s] (None: none), at most `budget.MAX_BUDGET`: the
    stages stop at their next check once it is spent and the best whole-scene hypothesis so far is
    the estimate (`perception.filter.budget`; the estimator counts its set-up in it);
    start_yaws: turns about the plane normal of each box face down in the multi-start's canonical
    poses (`Proposals.canonical`; its ICP fits are most of a CPU's seconds);
    start_places, start_radius: the multi-start fits an object at up to `start_places` places of
    the points left to explain, `start_radius` of its radius apart, each centred on the points
    within that distance (`foreground.start_points`): in a crowded scene a place a whole radius
    wide takes in its neighbours' points and centres the fits between objects (8 places a radius
    apart left v2's occluded boxes 3-4 cm off at best; 16 half a radius apart: 31 against 24 of
    the 39 objects of its seven failing scenes < 1 cm, bench/NOTES.md);
    start_shift: the refit's multi-starts (`moves.refit`) also fit each canonical pose shifted
    both ways along each of its two level axes by this fraction of the object's half extent there
    (`Proposals.shifted`: a box seen only at one end lies mostly hidden, its centre far from
    behind the points it shows; five times the fits; 0: off);
    move_fits: candidates of a global move's step ICP-fitted before the best is chosen;
    occlusion: the likelihood's cost of a reading in front of a hypothesis's surface, per term
    (`LikelihoodParams.occlusion`; None: its default).

    The class defaults are a GPU's full budget; `for_device` gives the estimator's defaults, which
    follow the device.
    """

    particles: int = 625
    iterations: int = 400
    resolution: float | None = None
    focal: float = 140.0
    sigma_t0: float = 0.02
    sigma_t1: float = 0.0015
    sigma_r0: float = 0.5
    sigma_r1: float = 0.02
    ess_start: float = 0.5
    ess_end: float = 0.1
    data_fraction: float = 0.85
    resting_fraction: float = 0.5
    reseed: float = 0.1
    foreground_height: float = 0.008
    cluster_radius: float = 0.012
    min_object_height: float = 0.025
    min_visible: float = 0.0
    min_observed: float = 0.2
    penetration: float = 0.01
    constraints: bool = True
    interior_probes: bool = False
    refine_top: int = 4
    turns: int = 12
    flips: bool = True
    search_fraction: float = 0.5
    oversample: int = 4
    assign: bool = False
    swaps: bool = True
    exchange: bool = True
    replace: bool = True
    refit_below: float = 0.9
    beam: int = 5
    restarts: int = 1
    icp_iterations: int = 30
    icp_max_distance: float = 0.02
    score_batch: int = 2048
    budget: float | None = None
    start_yaws: int = 2
    start_places: int = 16
    start_radius: float = 0.5
    start_shift: float = 0.7
    move_fits: int = 3
    occlusion: float | None = None

    def __post_init__(self) -> None:
        if self.particles < 2 or self.iterations < 1:
            raise ValueError(f"need at least 2 particles and 1 iteration, got {self.particles}, {self.iterations}")
        if self.resolution is not None and not 0 < self.resolution <= 1:
            raise ValueError(f"resolution must be in (0, 1], got {self.resolution}")
        if self.start_places < 1 or not self.start_radius > 0:
            raise ValueError(
                f"start_places must be >= 1 and start_radius > 0, got {self.start_places}, {self.start_radius}"
            )
        if not 0 <= self.start_shift <= 1:
            raise ValueError(f"start_shift must be in [0, 1], got {self.start_shift}")
        if self.start_yaws < 1 or self.move_fits < 1 or self.restarts < 1:
            raise ValueError(
                f"start_yaws, move_fits and restarts must be >= 1, got {self.start_yaws}, {self.move_fits}, "
                f"{self.restarts}"
            )
        if not 0 <= self.turns <= 360:
            raise ValueError(f"turns must be in [0, 360], got {self.turns}")
        if not 0 <= self.refit_below <= 1:
            raise ValueError(f"refit_below must be in [0, 1], got {self.refit_below}")
        if self.occlusion is not None and not 0 <= self.occlusion <= 1:
            raise ValueError(f"occlusion must be in [0, 1], got {self.occlusion}")
        from goalscene.perception.filter.budget import check_budget

        check_budget(self.budget)

    @classmethod
    def for_device(cls, device: str, **options) -> FilterParams:
        """The defaults for `device` ("cpu" or "cuda[:N]": `DEVICE_DEFAULTS`), then `options`
        (FilterParams fields; None values ignored)."""
        kind = "cuda" if str(device).startswith("cuda") else "cpu"
        return cls(**{**DEVICE_DEFAULTS[kind], **{k: v for k, v in options.items() if v is not None}})


# The estimator's defaults per device kind (FilterParams.for_device); bench/NOTES.md, issue 16 §3.
# cuda: 100 particles x 60 iterations, the GPU's best measured budget (the synthetic scenes: 83/83
# objects < 1 cm at a 0.71 s median on an H200, against 72/83 at the class's 625 x 400).
# cpu: a first estimate of 4 objects within ~60 s on a shared 2-core machine: fewer particles and
# iterations, one yaw per face in the multi-start's fits, two fits per move step, 20 iterations of
# the refining ICP (the beam stays 5: with 3 as well, a 5-object synthetic scene lost 2 objects).
DEVICE_DEFAULTS: dict[str, dict[str, object]] = {
    "cuda": {"particles": 100, "iterations": 60},
    "cpu": {"particles": 40, "iterations": 30, "start_yaws": 1, "move_fits": 2, "icp_iterations": 20},
}
