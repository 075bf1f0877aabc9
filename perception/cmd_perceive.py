"""`goalscene perceive`: one frame's estimate as JSON, and a PNG of the observed and estimated
heights above the table and their depth residual beside it."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from goalscene.perception.cmd_options import (
    budget_cut,
    check_device,
    check_unique_objects,
    data_notes,
    estimator_from_args,
    run_estimator,
)

PERCEIVE_EPILOG = (
    "No uncertainty is printed: the particle filter's final set is tempered to a fixed effective sample "
    "size and holds a handful of distinct poses (often one), so the spread over it (spread_translation, "
    "spread_rotation in the JSON) is set by the annealing schedule, not measured; its rotation spread also "
    "counts an object's symmetric poses. Treat those two fields as diagnostics, not error bars."
)


def render_estimate(frame, estimate, meshes: dict, scale: float = 0.5):
    """(observed, rendered depth (h, w) [m] at `scale` of the frame, their intrinsics, the support
    plane): the estimate's objects on the (unbounded) support plane, by the Warp renderer on the CPU."""
    import numpy as np

    from goalscene.perception.filter.scoring import downsample_depth, scaled_intrinsics
    from goalscene.perception.models import ModelLibrary
    from goalscene.perception.renderer import SceneRenderer
    from goalscene.perception.support import fit_support_plane

    obs, f = downsample_depth(frame.depth, scale)
    step = int(round(1 / f))
    k = scaled_intrinsics(frame.intrinsics, step, obs.shape[0], obs.shape[1])
    names = [o.name for o in estimate.objects]
    plane = fit_support_plane(frame.depth, frame.intrinsics, np.random.default_rng(0))
    r = SceneRenderer(
        ModelLibrary.from_trimesh({n: meshes[n] for n in names}),
        names,
        k,
        1,
        device="cpu",
        T_camera_support=plane.T_camera_support.matrix,
    )
    T = np.stack([o.T_camera_object.matrix for o in estimate.objects])[None]
    return obs, r.render(T)[0][0], k, plane


@dataclass(frozen=True, eq=False)
class ResidualPanels:
    """What the perceive picture shows, (h, w) [m], NaN where there is nothing to show:
    observed and estimated height above the support plane, and estimated - observed depth. The
    estimate's support is bounded by the table's observed extent: where the rendered plane lies
    beyond it (the camera sees the floor behind the table), the estimate shows nothing."""

    observed_height: np.ndarray
    estimated_height: np.ndarray
    residual: np.ndarray


def residual_panels(observed, rendered, intrinsics, plane, table_band: float = 0.01) -> ResidualPanels:
    """The panels of `observed` and `rendered` depth (h, w) [m] seen through `intrinsics`, heights
    over `plane` (a `support.SupportPlane`); the table's extent is the convex hull, in the plane,
    of the observed points within `table_band` [m] of it."""
    from scipy.spatial import Delaunay, QhullError

    from goalscene.perception.camera import pixel_rays

    rays = pixel_rays(intrinsics).astype(np.float64)
    obs = np.where(observed > 0, observed, np.nan).astype(np.float64)
    ren = np.where(rendered > 0, rendered, np.nan).astype(np.float64)
    h_obs = (rays * obs[..., None]) @ plane.normal + plane.offset
    h_est = (rays * ren[..., None]) @ plane.normal + plane.offset
    R, o = plane.T_camera_support.rotation, plane.T_camera_support.translation
    table = np.isfinite(h_obs) & (np.abs(h_obs) < table_band)
    on_plane = np.isfinite(h_est) & (np.abs(h_est) < 1e-3)
    if table.sum() >= 3:
        pts = (rays[table] * obs[table][:, None] - o) @ R[:, :2]
        stride = max(1, len(pts) // 5000)
        try:
            hull = Delaunay(pts[::stride])
            q = (rays[on_plane] * ren[on_plane][:, None] - o) @ R[:, :2]
            beyond = np.zeros_like(on_plane)
            beyond[on_plane] = hull.find_simplex(q) < 0
            h_est = np.where(beyond, np.nan, h_est)
            ren = np.where(beyond, np.nan, ren)
        except QhullError:  # a degenerate (collinear) table: leave the plane unbounded
            pass
    return ResidualPanels(h_obs, h_est, ren - obs)


def _png_bytes(panels: ResidualPanels) -> bytes:
    """The perceive picture of `panels` as PNG bytes (made before anything is written)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = panels.observed_height
    above = h[np.isfinite(h) & (h > 0.005)]
    top = max(0.03, float(np.percentile(above, 99))) if above.size else 0.1
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for a, img, title in (
        (ax[0], panels.observed_height, "observed height above the table [m]"),
        (ax[1], panels.estimated_height, "estimated height above the table [m]"),
    ):
        im = a.imshow(np.where(img > -0.02, img, np.nan), vmin=-0.01, vmax=top, cmap=cmap)
        a.set_title(title)
        fig.colorbar(im, ax=a, fraction=0.046)
    im = ax[2].imshow(panels.residual, vmin=-0.02, vmax=0.02, cmap="coolwarm")
    ax[2].set_title("estimated - observed depth [m]")
    fig.colorbar(im, ax=ax[2], fraction=0.046)
    for a in ax:
        a.axis("off")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return buf.getvalue()


def output_paths(out: Path) -> tuple[Path, Path]:
    """(the estimate's JSON, its picture beside it): `out` and `out` with the suffix .png; an
    InputFileError (exit 3) for an `out` that is a folder or no file name, a UsageError (exit 2) for one
    that is itself a .png."""
    from goalscene.domain.errors import UsageError
    from goalscene.domain.fileio import check_writable

    out = check_writable(out)
    if out.suffix.lower() == ".png":
        raise UsageError(f"--out {out}: the estimate is JSON and its picture goes beside it as .png; name it .json")
    return out, out.with_suffix(".png")


def cmd_perceive(args) -> int:
    import json

    from goalscene.domain.fileio import atomic_write_all
    from goalscene.perception.frames import check_outputs, load_frame, load_meshes
    from goalscene.perception.plugin import estimate_to_dict

    check_device(args.device)
    check_unique_objects(args.objects)
    out, png = output_paths(args.out)
    with data_notes():
        frame = load_frame(args.frame)
    check_outputs(frame, out, png)
    est = estimator_from_args(args)
    estimate = run_estimator(est, frame, args.objects, args.seed, args.quiet)
    record = estimate_to_dict(estimate)
    cut = budget_cut(est)
    if args.budget is not None:  # the estimate says whether the budget cut it, and where
        record["budget"] = {"seconds": args.budget, "cut": cut}
    files = [(out, lambda p: p.write_text(json.dumps(record, indent=2)))]
    try:  # the picture is made before anything is written: a mesh that fails to load loses nothing
        observed, rendered, k, plane = render_estimate(frame, estimate, load_meshes(frame, args.objects))
        picture = _png_bytes(residual_panels(observed, rendered, k, plane))
        files.append((png, lambda p: p.write_bytes(picture)))
    except ImportError as exc:  # no renderer here: the estimate itself is written
        print(f"goalscene: note: no depth comparison image ({exc})", file=sys.stderr)
    atomic_write_all(files)
    print(f"{out}: {len(estimate.objects)} objects, score {estimate.score:.1f}")
    if cut:
        print(f"  cut by the {args.budget:g} s budget in the {cut} stage: the best whole-scene hypothesis by then")
    for o in estimate.objects:
        t = o.T_camera_object.translation
        print(f"  {o.name:24s} camera xyz [m] {t[0]: .4f} {t[1]: .4f} {t[2]: .4f}")
    return 0
