"""The observation likelihood of whole-scene hypotheses (seed eqs 3-6), on CUDA or the CPU.

p(z | x) = exp(-lambda_r * (lambda_1 * d1 + lambda_2 * d2)), with d1 the depth and d2 the normal
discrepancy summed over the observed pixels (0 or NaN depth is no reading and is left out; pixels
rendered where nothing was observed therefore do not count). Two forms (`LikelihoodParams.mode`):

- "seed", the pure form: d1 = sum (D - D')^2 [m^2], d2 = sum acos(N . N') [rad], where a pixel
  that renders nothing has D' = 0 and N' = 0 (so it costs D^2 and pi/2).
- "robust" (default): each pixel's terms truncated and normalised, min(((D - D')/tau_d)^2, 1) and
  min(acos(N . N')/tau_n, 1), and (1, 1) for an observed pixel that renders nothing. d1 and d2 are
  then counts of "pixel-equivalents" and lambda_1, lambda_2 weigh like with like; a pixel the
  model cannot explain (clutter, a sensor artefact) costs at most 1 however wrong it is. A reading
  more than tau_d in front of the rendered surface costs `occlusion` (< 1) in each term: something
  the scene does not model stands in front there (an unmodelled object, clutter on the table).
  Seeing past a rendered surface (a reading behind it) still costs 1. The asymmetry keeps a
  modelled object off a distractor: with both at 1, an object fitted to most of a distractor's
  pixels scored better than the same object at its own, heavily occluded place (v2's distractor
  scenes; bench/NOTES.md, session 10), as every distractor pixel it explained saved a full 1 and
  every pixel of it that the distractor hid cost a full 1.

Strategy "roi" (default) casts only the pixels inside each particle's region of interest (the
union of its objects' projected bounding spheres) and fuses render and score, so no image is
written: everything outside renders the static scene alone (the support plane, or the frame's
static image of the known static parts and the bounded support: `perception.renderer`), whose
terms are summed once per observation. Strategy "naive" casts every pixel against every object (the reference it is
benchmarked against). On CUDA the iteration is captured in a CUDA graph per particle count.

Strategy "raster" (fastest on a GPU, ~9x roi at 640x480 on an H100) projects every triangle of
every particle (one thread each) into a (P, H*W) uint64 z-buffer allocated once (64-bit atomic min
of depth | face), then scores the covered pixels like "roi". A closed, consistently wound model
(trimesh: watertight, winding consistent) rasterizes its front faces only; triangles write only
pixels inside their object's box that hold an observed depth, and the scoring pass resets each
covered pixel it reads, so the z-buffer is never cleared as a whole; an uncovered pixel scores 0
(the static scene, already in the background total) at the cost of one read; the nearest face's
exact depth comes from a precomputed (normal, offset) plane per face. Triangles reaching behind
1 mm of the camera are dropped. The triangles it reads, with each face's plane and each object's
culling side, are prepared by `perception.raster_triangles`.

`pixel_stride` s > 1 scores only the pixels whose u and v are multiples of s (a coarse grid of the
full-resolution observation, s^2 times fewer rays; the sums then run over that grid only, about
1/s^2 of the full ones): the coarse levels of a coarse-to-fine filter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

from goalscene.domain.errors import UnknownChoiceError, choices_message
from goalscene.domain.types import CameraIntrinsics
from goalscene.perception.cpu_launch import cpu_pool, cpu_spans, usable_cores
from goalscene.perception.graphs import padded_size
from goalscene.perception.kernels import likelihood as kernels
from goalscene.perception.kernels import shared as shared_kernels
from goalscene.perception.models import ModelLibrary
from goalscene.perception.observation import clean_depth
from goalscene.perception.raster_triangles import raster_triangles
from goalscene.perception.renderer import SceneRenderer
from goalscene.perception.static_scene import StaticScene

MODES = ("seed", "robust")
STRATEGIES = ("roi", "raster", "naive")


@dataclass(frozen=True)
class LikelihoodParams:
    """Weights of the likelihood and its robust truncation.

    lambda_r: the scale in p = exp(-lambda_r * d); lambda_1, lambda_2: the depth and normal weights,
    lambda_1 + lambda_2 == 1; mode: "seed" or "robust" (see the module docstring); tau_depth [m]:
    the depth error at which a pixel's depth term saturates (robust); tau_normal [rad]: the normal
    angle at which its normal term saturates (robust); occlusion: each term of a pixel whose
    reading lies more than tau_depth in front of the rendered surface (robust; in [0, 1], 1: as
    costly as one behind it, the symmetric truncation before session 10).
    """

    lambda_r: float = 1.0
    lambda_1: float = 0.5
    lambda_2: float = 0.5
    mode: str = "robust"
    tau_depth: float = 0.02
    tau_normal: float = math.pi / 4
    occlusion: float = 0.25

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise UnknownChoiceError(choices_message("likelihood mode", self.mode, MODES))
        if not (self.lambda_1 >= 0 and self.lambda_2 >= 0 and abs(self.lambda_1 + self.lambda_2 - 1.0) < 1e-9):
            raise ValueError(f"lambda_1 and lambda_2 must be >= 0 and sum to 1, got {self.lambda_1} + {self.lambda_2}")
        if not self.lambda_r > 0:
            raise ValueError(f"lambda_r must be positive, got {self.lambda_r}")
        if not (self.tau_depth > 0 and self.tau_normal > 0):
            raise ValueError(f"tau_depth and tau_normal must be positive, got {self.tau_depth}, {self.tau_normal}")
        if not 0 <= self.occlusion <= 1:
            raise ValueError(f"occlusion must be in [0, 1], got {self.occlusion}")

    def log_weight(self, d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
        return -self.lambda_r * (self.lambda_1 * np.asarray(d1) + self.lambda_2 * np.asarray(d2))


@dataclass(frozen=True, eq=False)
class LikelihoodResult:
    """Per particle (P,) float64: the depth and normal discrepancies and the log-likelihood."""

    d1: np.ndarray
    d2: np.ndarray
    log_weight: np.ndarray


class SceneLikelihood:
    """Scores P whole-scene hypotheses against one depth observation. Allocates once, then launches.

    models / object_names: the K objects of every particle, in this order; intrinsics: the camera
    the observation comes from; max_particles: the most particles one evaluate() takes; device:
    "cpu" or "cuda[:N]" (UnknownChoiceError otherwise); T_camera_support (4, 4): the support plane,
    z = 0 of that frame, static known geometry, infinite unless support_half_extents (x, y) [m] make
    it a finite table top (see `perception.renderer`); static: the frame's known static parts and
    the support's observed extent (`perception.static_scene.StaticScene`), rendered once into the
    static image every hypothesis is drawn over (None: the support alone, cast per ray); strategy:
    "roi", "raster" or "naive";
    threads_per_particle: ROI walkers per particle (default 512 on CUDA, 1 on the CPU); use_graph:
    capture each iteration in a CUDA graph (CUDA only); pixel_stride: score every s-th pixel;
    pad_batches: launch padded batch sizes (`perception.graphs.padded_size`, default: with graphs),
    so that a few graphs serve every particle count; cpu_threads: on the CPU, the "roi" scoring
    pass split over this many threads (`perception.cpu_launch`; default: every usable core).
    """

    def __init__(
        self,
        models: ModelLibrary,
        object_names: Sequence[str],
        intrinsics: CameraIntrinsics,
        max_particles: int,
        *,
        device: str = "cpu",
        params: LikelihoodParams = LikelihoodParams(),
        T_camera_support: np.ndarray | None = None,
        support_half_extents: tuple[float, float] | None = None,
        static: StaticScene | None = None,
        strategy: str = "roi",
        threads_per_particle: int | None = None,
        use_graph: bool = True,
        pixel_stride: int = 1,
        pad_batches: bool | None = None,
        cpu_threads: int | None = None,
    ) -> None:
        if strategy not in STRATEGIES:
            raise UnknownChoiceError(choices_message("likelihood strategy", strategy, STRATEGIES))
        if pixel_stride < 1:
            raise ValueError(f"pixel_stride must be at least 1, got {pixel_stride}")
        self.params = params
        self.strategy = strategy
        self.pixel_stride = int(pixel_stride)
        self.renderer = SceneRenderer(
            models,
            object_names,
            intrinsics,
            max_particles,
            device=device,
            T_camera_support=T_camera_support,
            support_half_extents=support_half_extents,
            static=static,
        )
        r = self.renderer
        dev = r.device
        self.device = dev
        for module in (kernels, shared_kernels):  # built here, not inside a CUDA graph capture
            wp.load_module(module, device=dev)
        self.intrinsics = intrinsics
        self.object_names = r.object_names
        self.max_particles = r.max_particles
        self.threads = int(threads_per_particle or (512 if dev.is_cuda else 1))
        self.cpu_threads = usable_cores() if cpu_threads is None else max(1, int(cpu_threads))
        self.use_graph = bool(use_graph and dev.is_cuda)
        self.pad_batches = self.use_graph if pad_batches is None else bool(pad_batches)
        H, W = intrinsics.height, intrinsics.width
        self._obs_depth = wp.zeros((H, W), dtype=float, device=dev)
        self._obs_normals = wp.zeros((H, W), dtype=wp.vec3, device=dev)
        self._background = wp.zeros((H, W), dtype=wp.vec2, device=dev)
        self._background_total = np.zeros(2)
        self._acc = wp.zeros((self.max_particles, 2), dtype=wp.float64, device=dev)
        self._acc_host = (
            wp.zeros((self.max_particles, 2), dtype=wp.float64, device="cpu", pinned=True) if dev.is_cuda else self._acc
        )
        self._acc_host_np = self._acc_host.numpy()
        self._graphs: dict[int, wp.Graph] = {}
        if strategy == "raster":
            self._build_raster(models, dev)
        self._has_observation = False
        self._mode = kernels.MODE_SEED if params.mode == "seed" else kernels.MODE_ROBUST

    def _build_raster(self, models: ModelLibrary, dev) -> None:
        """The K objects' triangles concatenated (slot of each), and the (P, H*W) z-buffer."""
        tri = raster_triangles(models, self.object_names)
        self._points: wp.array = wp.array(tri.points, dtype=wp.vec3, device=dev)
        self._tris: wp.array = wp.array(tri.triangles, dtype=wp.vec3i, device=dev)
        self._tri_slot: wp.array = wp.array(tri.slot, dtype=int, device=dev)
        kin = self.intrinsics
        self._zbuf = wp.zeros((self.max_particles, kin.height * kin.width), dtype=wp.uint64, device=dev)
        self._cull: wp.array = wp.array(tri.cull, dtype=int, device=dev)
        self._face_planes: wp.array = wp.array(tri.face_planes, dtype=wp.vec4, device=dev)
        # the scoring pass keeps the buffer empty between iterations itself: start it empty
        wp.launch(
            shared_kernels.fill_uint64,
            dim=self._zbuf.shape,
            inputs=[wp.uint64(2**64 - 1)],
            outputs=[self._zbuf],
            device=dev,
        )

    @property
    def _score_consts(self) -> list:
        p = self.params
        return [int(self._mode), 1.0 / p.tau_depth, 1.0 / p.tau_normal, float(p.occlusion), self.pixel_stride]

    def set_observation(self, depth: np.ndarray, normals: np.ndarray | None = None) -> None:
        """Depth (H, W) [m] (0/NaN = no reading) and normals (H, W, 3) in the camera frame.

        Without `normals` they are estimated by `perception.observation.estimate_normals` (open3d).
        """
        k = self.intrinsics
        d = clean_depth(depth, k)
        if normals is None:
            from goalscene.perception.observation import estimate_normals

            normals = estimate_normals(d, k)
        n = np.asarray(normals, dtype=np.float32)
        if n.shape != (k.height, k.width, 3):
            from goalscene.domain.errors import ObservationError

            raise ObservationError(f"normals must be ({k.height}, {k.width}, 3), got {n.shape}")
        n = np.where(np.isfinite(n), n, 0.0).astype(np.float32)
        self._obs_depth.assign(d)
        self._obs_normals.assign(n)
        r = self.renderer
        wp.launch(
            kernels.background_terms,
            dim=(k.height, k.width),
            inputs=[
                self._obs_depth,
                self._obs_normals,
                *r.static_args,
                *r.camera_args,
                *self._score_consts,
            ],
            outputs=[self._background],
            device=self.device,
        )
        self._background_total = self._background.numpy().astype(np.float64).sum(axis=(0, 1))
        self._has_observation = True

    def _launch(self, P: int) -> None:
        """One scoring pass of the first P particles into `_acc`: the pixel boxes, then the
        strategy's launches (also what a CUDA graph captures)."""
        self._acc.zero_()
        self.renderer.launch_prepare(P)
        if self.strategy == "roi":
            self._launch_roi(P)
        elif self.strategy == "raster":
            self._launch_raster(P)
        else:
            self._launch_naive(P)

    def _launch_roi(self, P: int) -> None:
        """`kernels.score_roi` over particles 0..P-1; on the CPU in `cpu_spans(P)` slices, one
        launch per core at once (Warp's CPU kernels run on one thread and release the GIL; each
        particle's sum is accumulated in the same order either way, so the scores are the same)."""
        r = self.renderer
        spans = [(0, P)] if self.device.is_cuda else cpu_spans(P, self.cpu_threads)
        whole = len(spans) == 1  # one launch of the whole arrays (what a CUDA graph captures)

        def launch(lo: int, hi: int) -> None:
            def part(a: wp.array) -> wp.array:
                return a if whole else a[lo:hi]

            wp.launch(
                kernels.score_roi,
                dim=(hi - lo, self.threads),
                inputs=[
                    r.mesh_ids,
                    part(r.R_object_camera),
                    part(r.origin_object),
                    part(r.boxes),
                    part(r.roi),
                    *r.static_args,
                    *r.camera_args,
                    self._obs_depth,
                    self._obs_normals,
                    self._background,
                    *self._score_consts,
                    self.threads,
                ],
                outputs=[part(self._acc)],
                device=self.device,
            )

        if whole:
            launch(0, P)
        else:
            for f in [cpu_pool(self.cpu_threads).submit(launch, lo, hi) for lo, hi in spans]:
                f.result()

    def _launch_raster(self, P: int) -> None:
        r = self.renderer
        W, st = int(self.intrinsics.width), self.pixel_stride
        wp.launch(
            kernels.raster_front_faces,
            dim=(P, self._tris.shape[0]),
            inputs=[
                r.T_camera_objects,
                self._points,
                self._tris,
                self._tri_slot,
                self._cull,
                r.boxes,
                self._obs_depth,
                *r.camera_args,
                W,
                st,
            ],
            outputs=[self._zbuf],
            device=self.device,
        )
        wp.launch(
            kernels.score_zbuffer,
            dim=(P, self.threads),
            inputs=[
                r.T_camera_objects,
                self._face_planes,
                self._tri_slot,
                r.roi,
                *r.static_args,
                *r.camera_args,
                W,
                self._obs_depth,
                self._obs_normals,
                self._background,
                *self._score_consts,
                self.threads,
                self._zbuf,
            ],
            outputs=[self._acc],
            device=self.device,
        )

    def _launch_naive(self, P: int) -> None:
        r, k = self.renderer, self.intrinsics
        wp.launch(
            kernels.score_naive,
            dim=(P, -(-k.height // self.pixel_stride), -(-k.width // self.pixel_stride)),
            inputs=[
                r.mesh_ids,
                r.R_object_camera,
                r.origin_object,
                r.boxes,
                *r.static_args,
                *r.camera_args,
                self._obs_depth,
                self._obs_normals,
                *self._score_consts,
            ],
            outputs=[self._acc],
            device=self.device,
        )

    def evaluate(self, T_camera_objects: np.ndarray) -> LikelihoodResult:
        """Score particles T_camera_objects (P, K, 4, 4) [m], objects in `object_names` order."""
        if not self._has_observation:
            from goalscene.domain.errors import ObservationError

            raise ObservationError("set_observation() must be called before evaluate()")
        n = len(T_camera_objects)
        launched = padded_size(n, self.max_particles) if self.pad_batches and n >= 1 else n
        self.renderer.upload(T_camera_objects, pad_to=launched)
        if self.use_graph:
            graph = self._graphs.get(launched)
            if graph is None:
                with wp.ScopedCapture(device=self.device) as capture:
                    self._launch(launched)
                graph = self._graphs[launched] = capture.graph
            wp.capture_launch(graph)
        else:
            self._launch(launched)
        if self.device.is_cuda:
            wp.copy(self._acc_host, self._acc, count=2 * n)
            wp.synchronize_device(self.device)
        acc = self._acc_host_np[:n].astype(np.float64)
        if self.strategy != "naive":
            acc = acc + self._background_total
        d1, d2 = acc[:, 0].copy(), acc[:, 1].copy()
        return LikelihoodResult(d1=d1, d2=d2, log_weight=self.params.log_weight(d1, d2))

    @property
    def cull_sides(self) -> tuple[int, ...]:
        """Per object, the raster strategy's back-face culling (`cull_side`: +1 outward faces, -1
        inward, 0 never); () for the other strategies."""
        return tuple(int(c) for c in self._cull.numpy()) if self.strategy == "raster" else ()

    def zbuffer_is_clear(self) -> bool:
        """Whether the raster strategy's z-buffer holds no face (as it must between evaluations: the
        scoring pass resets every pixel it reads); True for the other strategies."""
        return self.strategy != "raster" or bool(np.all(self._zbuf.numpy() == np.iinfo(np.uint64).max))

    def render(self, T_camera_objects: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Depth (P, H, W) float32 [m] (0 = no hit) and unit normals (P, H, W, 3), camera frame."""
        return self.renderer.render(T_camera_objects)
