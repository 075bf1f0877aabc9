"""The scene graph drawn over the observed depth: each object's outline, its facts, close calls in red."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from goalscene.domain.types import ObjectRole, Pose, SceneObject
from goalscene.perception.grounding.bodies import Body
from goalscene.perception.grounding.problem import GroundedProblem


def object_facts(problem: GroundedProblem) -> dict[str, list[str]]:
    """Object -> the grounded facts that name it first (its place, pose symbol, clear, held)."""
    out: dict[str, list[str]] = {}
    for f in problem.init:
        if f.predicate in ("on", "in", "pose", "clear"):
            out.setdefault(f.args[0], []).append(str(f))
        elif f.predicate == "has":
            out.setdefault(f.args[1], []).append(str(f))
    return out


def write_scene_graph_png(
    path: str | Path, problem: GroundedProblem, depth: np.ndarray, intrinsics, T_world_camera: Pose
) -> None:
    """`scene_graph_png` written to `path` (atomically)."""
    from goalscene.domain.fileio import atomic_write

    picture = scene_graph_png(problem, depth, intrinsics, T_world_camera)
    atomic_write(Path(path), lambda p: p.write_bytes(picture))


def scene_graph_png(problem: GroundedProblem, depth: np.ndarray, intrinsics, T_world_camera: Pose) -> bytes:
    """A PNG of `depth` (H, W) [m] with every perceived object's projected outline and its facts
    as a label; an object named by an ambiguous or impossible warning is drawn in red."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    flagged = {n for w in problem.warnings for n in w.objects}
    facts = object_facts(problem)
    T_camera_world = T_world_camera.inverse()
    valid = depth > 0
    lo, hi = np.percentile(depth[valid], [1, 99]) if valid.any() else (0.0, 1.0)
    fig, ax = plt.subplots(figsize=(depth.shape[1] / 80, depth.shape[0] / 80 + 0.6))
    ax.imshow(np.where(valid, depth, np.nan), vmin=lo, vmax=hi, cmap="gray")
    for obj in problem.world.objects:
        if obj.role is ObjectRole.SURFACE or obj.name not in problem.perceived:
            continue
        body = Body.make(SceneObject(obj.name, obj.role, obj.geometry, problem.perceived[obj.name]))
        uv = _project(T_camera_world.apply(body.points), intrinsics)
        if len(uv) < 3:
            continue
        from scipy.spatial import ConvexHull

        outline = uv[ConvexHull(uv).vertices]
        outline = np.vstack([outline, outline[:1]])
        colour = "red" if obj.name in flagged else "lime"
        ax.fill(outline[:, 0], outline[:, 1], fill=False, edgecolor=colour, linewidth=1.5)
        label = "\n".join([obj.name, *facts.get(obj.name, [])])
        ax.text(
            float(outline[:, 0].min()),
            float(outline[:, 1].min()),
            label,
            color=colour,
            fontsize=7,
            va="bottom",
            family="monospace",
            bbox={"facecolor": "black", "alpha": 0.5, "pad": 1, "edgecolor": "none"},
        )
    notes = [str(w) for w in problem.warnings]
    ax.set_title("; ".join(notes)[:160] or "scene graph (no warnings)", fontsize=8, color="red" if notes else "black")
    ax.set_xlim(0, depth.shape[1])
    ax.set_ylim(depth.shape[0], 0)
    ax.axis("off")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return buf.getvalue()


def _project(points_camera: np.ndarray, k) -> np.ndarray:
    """Pixel coordinates (N, 2) of camera-frame points (N, 3) in front of the camera."""
    p = points_camera[points_camera[:, 2] > 1e-3]
    return np.stack([k.fx * p[:, 0] / p[:, 2] + k.cx, k.fy * p[:, 1] / p[:, 2] + k.cy], axis=1)
