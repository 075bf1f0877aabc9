"""The scene particle filter: each particle is a whole scene, every object's 6-DoF pose.

As in the seed (Sui et al.), particles start spread over the camera's view above the support
plane, are weighted by the rendered-depth likelihood and resampled (low-variance) each iteration
while their diffusion anneals. Beyond the seed:

- depth-seeded initialisation: most position hypotheses come from the points above the plane (and
  the centroids of their connected clusters, the DBSCAN-like step), pushed back along the viewing
  ray by a fraction of the object's radius; half the orientations rest the object on a face of its
  bounding box, on the table or (half of those) with its top at the seed point's height (stacks);
- a per-object search first (`search_fraction` of the iterations), a beam search: objects in
  turn, largest first, the ones already placed held, the others parked out of view; the `beam`
  best distinct partial scenes are kept, each with its own population; each kept scene proposes
  the next object by a multi-start (ICP-fitted canonical poses, every box face down, at distinct
  places of the points the placed objects leave unexplained, beside the rough draws), because
  rough draws score alike wherever they land and only fitted poses tell a mug's place from a
  box's; then the joint filter, which diffuses one object of every particle per iteration (so the
  change of the whole-scene score is that object's doing) and tests exchanging objects' places;
- global moves after the joint stage's first and last chunks, each kept only where the
  whole-scene score improves: pair swaps of places (each object posed about the other's
  position and over the points the other explained); an assignment exchange (each pair of
  objects re-seeded over the point cluster the other explains, each object over each cluster no
  object explains); and a leave-one-out re-search of every object by the multi-start with the others in
  place (and, last, of every pair of neighbours in both orders: a flat box lifted onto what is
  stacked on it cannot come down while its partner sits where it was); then the misfits (objects
  whose shown pixels the readings bear out least) taken out together, each searched by the
  multi-start with the others in place, and every combination of their best places scored as a
  whole scene (a cycle of objects at each other's places), with the objects that hold a misfit's
  own best place (borne out there) taken out too where the misfits alone gain nothing; the moves
  of a kind are searched together (each step of all of them one scoring and one ICP call) and
  tested in order, and after a kept one that shifted an object by more than 1 cm the rest are
  searched again;
- adaptive annealing of lambda_r: each iteration's scale is the one that leaves a scheduled
  effective sample size (from half the particles down to a tenth), so the filter is independent of
  the likelihood's absolute scale (resolution, pixel counts);
- physical constraints: a hypothesis whose object sinks into the table, or into another object,
  beyond a tolerance, or whose object is out of view or not borne out by the observed surface
  (put where the sensor returned nothing or saw past it: `min_observed`), gets zero weight (exact
  convex-hull heights; voxel signed-distance grids; probe points); hiding wholly behind the
  observed surface is allowed by default (`min_visible` 0: a real object can be);
- objects not placed yet, or taken out to be searched again, are parked out of view (`PARK`):
  they render nothing and no constraint applies to them;
- local refinement of the best hypotheses by multi-object point-to-plane ICP, batched over scenes
  (`perception.icp.SceneICP`: Warp kernels on a GPU, SciPy KD-trees on the CPU, so it runs where
  open3d is absent), each observed point pulling on the object nearest to it; the refined
  hypotheses go back into the particle set after each stage;
- at the end, each object turned in place about the support's normal (12 yaws) and upside down
  at each of them, each turn fitted alone, one kept where the scene scores better (`turns`: a
  handle, a near-square side or a mug on its rim that the search left the wrong way round);
- opt-in: restarts of the search and joint filter from scratch, the best-scoring run refined
  (`restarts`), and an assignment move that solves which object belongs at which place for all
  at once (`assign`; both measured in bench/NOTES.md).

The scoring is pluggable: any callable mapping poses (P, K, 4, 4) to log-likelihoods (P,);
`RenderScorer` wraps `perception.likelihood.SceneLikelihood` (Warp, CPU or CUDA) at a reduced
resolution (about 140 px focal length by default).

The modules, in the order the filter uses them:

- `params`: `FilterParams`, the `Hypothesis` value (poses, score), parking (`PARK`, `parked`);
- `shapes`: `ShapePrior`, what the filter needs of a model (samples, hull, box faces, SDF grid);
- `foreground`: the points above the plane, their clusters, start places, unexplained regions;
- `proposals`: `Proposals`, fresh poses of one object (initial, about a place, re-seeded, canonical);
- `scoring`: `RenderScorer`, the default scorer, and the depth downsampling it scores against;
- `constraints`: `ConstraintKernel` (Warp) and `violation_reference` (NumPy), `constrain`;
- `annealing`: lambda_r's annealing, the iterations (`anneal`), the beam's choice (`beam_select`);
- `moves`: the global moves (pair swaps, assignment exchange, leave-one/two-out, assignment);
- `turns`: the final refinement's turns of each object in place (`turn_polish`);
- `filter`: `ParticleFilter`, the stages (search, joint, refine), `FilterResult`;
- `estimator`: `ParticleFilterEstimator`, the perception plugin.
"""

from goalscene.perception.filter.estimator import ParticleFilterEstimator
from goalscene.perception.filter.filter import FilterResult, ParticleFilter
from goalscene.perception.filter.params import PARK, FilterParams, Hypothesis, parked

__all__ = ["PARK", "FilterParams", "FilterResult", "Hypothesis", "ParticleFilter", "ParticleFilterEstimator", "parked"]
