"""The filter's default scorer: the rendered-depth likelihood (`perception.likelihood.SceneLikelihood`,
Warp on the CPU or CUDA) at a reduced resolution, and the depth downsampling it scores against."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from goalscene.domain.types import CameraIntrinsics
from goalscene.perception.frames import Frame
from goalscene.perception.static_scene import StaticScene
from goalscene.perception.support import SupportPlane

MIN_BLOCKS = 8  # the fewest likelihood pixels across a frame a resolution may leave


def check_resolution(shape: tuple[int, ...], factor: float) -> None:
    """ObservationError (exit 10) if the likelihood image at `factor` of a depth image of `shape`
    (h, w) would be fewer than MIN_BLOCKS pixels across (a `--resolution` too small for the frame)."""
    step = max(1, int(round(1.0 / factor)))
    if min(shape[0], shape[1]) // step < MIN_BLOCKS:
        from goalscene.domain.errors import ObservationError

        raise ObservationError(
            f"resolution {factor:g} leaves fewer than {MIN_BLOCKS} pixels across the {shape[1]}x{shape[0]} "
            f"depth image (blocks of {step} px): use a larger one"
        )


def downsample_depth(depth: np.ndarray, factor: float) -> tuple[np.ndarray, float]:
    """Depth at about `factor` of the resolution, by the median of the valid readings of each block
    (0 where a block has none), and the exact factor used (1 / integer block size)."""
    step = max(1, int(round(1.0 / factor)))
    h, w = depth.shape[0] // step * step, depth.shape[1] // step * step
    tiles = np.asarray(depth[:h, :w], dtype=np.float32).reshape(h // step, step, w // step, step).transpose(0, 2, 1, 3)
    blocks = tiles.reshape(h // step, w // step, -1)
    b = np.where(blocks > 0, blocks, np.nan)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(b, axis=2)
    return np.nan_to_num(med, nan=0.0).astype(np.float32), 1.0 / step


def scaled_intrinsics(k: CameraIntrinsics, step: int, height: int, width: int) -> CameraIntrinsics:
    """The intrinsics of `step` x `step` pixel blocks (pixel centres consistent)."""
    return CameraIntrinsics(
        k.fx / step, k.fy / step, (k.cx + 0.5) / step - 0.5, (k.cy + 0.5) / step - 0.5, width, height
    )


class RenderScorer:
    """Log-likelihoods from the Warp renderer (`SceneLikelihood`) at a reduced resolution; with a
    `static` scene (camera frame), every hypothesis is drawn over its static image; `occlusion`:
    the likelihood's (`LikelihoodParams.occlusion`; None: its default)."""

    def __init__(
        self,
        models,
        names: Sequence[str],
        frame: Frame,
        plane: SupportPlane,
        max_particles: int,
        resolution: float,
        device: str = "cpu",
        *,
        static: StaticScene | None = None,
        occlusion: float | None = None,
    ) -> None:
        from goalscene.perception.likelihood import LikelihoodParams, SceneLikelihood

        check_resolution(frame.depth.shape, resolution)
        depth, f = downsample_depth(frame.depth, resolution)
        step = int(round(1 / f))
        self.intrinsics = scaled_intrinsics(frame.intrinsics, step, depth.shape[0], depth.shape[1])
        self.depth = depth
        # raster is ~4.7x faster than roi on an H100 at 160x120; roi wins on the CPU's small images
        strategy = "raster" if str(device).startswith("cuda") else "roi"
        self.likelihood = SceneLikelihood(
            models,
            list(names),
            self.intrinsics,
            max_particles,
            device=device,
            T_camera_support=plane.T_camera_support.matrix,
            static=static,
            strategy=strategy,
            params=LikelihoodParams() if occlusion is None else LikelihoodParams(occlusion=occlusion),
        )
        self.likelihood.set_observation(depth, self._normals(depth))
        self.max_particles = max_particles

    def _normals(self, depth: np.ndarray) -> np.ndarray | None:
        from goalscene.perception.observation import estimate_normals, image_normals

        try:
            return estimate_normals(depth, self.intrinsics, radius=0.015)
        except ImportError:  # open3d absent (the GPU machine): normals from neighbouring pixels
            return image_normals(depth, self.intrinsics)

    def __call__(self, T: np.ndarray) -> np.ndarray:
        out = np.empty(len(T))
        for s in range(0, len(T), self.max_particles):
            out[s : s + self.max_particles] = self.likelihood.evaluate(T[s : s + self.max_particles]).log_weight
        return out

    def render(self, T: np.ndarray) -> np.ndarray:
        return self.likelihood.render(T)[0]
