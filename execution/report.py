"""The run folder of a plan-and-execute run, and its PNG report (the seed's Figures 1-3 for our runs).

DIR/
  run.json                 the summary (`RunResult`)
  report.png               observed and estimated depth per step, the chosen grasps, the scene graph before and after
  plans/plan-K.txt         every plan (K = 0 first, then one per replan)
  models/NAME.ply          the object models the estimator read (primitives made in memory)
  step-NN/                 NN = 00 the first observation, then one per action
    estimate.json          the perception result (perception.plugin.estimate_to_dict)
    facts.txt              the grounded facts
    problem.pddl, problem.scene.toml   the grounded problem (planned from when replanning)
    action.json            the action, its grasp (rank, score, terms, T_object_gripper), rejected candidates;
                           "rank" (and run.json's steps' "grasp_rank") is the 0-based index into the object's
                           ranking: 0 is the best, which every text ("grasp #1", "#1: ..." in "rejected" and in
                           a failure's reasons) numbers from 1, as `goalscene grasps` does
    attempt-A/SS-NAME.json each segment's trajectory, ROS 2 trajectory_msgs/JointTrajectory-shaped
"""

from __future__ import annotations

import dataclasses
import enum
import json
import shutil
import textwrap
import warnings
from pathlib import Path

import numpy as np

from goalscene.domain.scenefile import GoalScene
from goalscene.domain.types import Plan, Scene
from goalscene.perception.frames import Frame

REPORT_SCALE = 0.25  # the report's depth images at this share of the camera's resolution


def _jsonable(x):
    if isinstance(x, Plan):
        return [str(a) for a in x.actions]
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, enum.Enum):
        return x.value
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, np.generic):
        return x.item()
    return x


PREVIOUS_RUN = ".previous-run"  # an earlier run's files, set aside until this run's result is written


_RUN_NAMES = ("run.json", "report.png", "plans", "models")  # with step-NN/: a run's entries


def _run_entries(root: Path) -> list[Path]:
    """The files and folders of a run in `root` (the module docstring's), not anything else there."""
    return sorted(p for p in root.iterdir() if p.name in _RUN_NAMES or p.name.startswith("step-"))


class RunFolder:
    """Writes a run's files under `root` as the loop goes (see the module docstring). A folder
    holds one run: an earlier run's files there are set aside in `root/.previous-run` and removed
    once this run's result is written (`write_result`), or put back if it stops before that
    (`abandon`), so a run cut short by an error loses nothing of the one before."""

    def __init__(self, root: str | Path) -> None:
        from goalscene.perception.frames import make_folder

        self.root = make_folder(root, "cannot create the run folder")
        stash = self.root / PREVIOUS_RUN
        if stash.is_dir():  # a run killed before its result: the stash holds the last finished one
            self._remove_run()
        else:
            earlier = _run_entries(self.root)
            if earlier:
                stash.mkdir()
                for p in earlier:
                    p.rename(stash / p.name)
        self._models: dict[str, Path] = {}
        self.views: list[dict] = []  # per observation: step, observed and estimated depth, facts
        self.grasps: list[dict] = []  # per pick: step, object, grasp point and approach (world)

    def step_dir(self, step: int) -> Path:
        d = self.root / f"step-{step:02d}"
        d.mkdir(parents=True, exist_ok=True)
        return d

    def model_paths(self, goal_scene: GoalScene) -> dict[str, Path]:
        """name -> mesh file of every movable, written once (primitives triangulated)."""
        from goalscene.domain.shapes import geometry_mesh
        from goalscene.domain.types import ObjectRole

        if not self._models:
            d = self.root / "models"
            d.mkdir(exist_ok=True)
            for o in goal_scene.initial.objects:
                if o.role is ObjectRole.MOVABLE:
                    path = d / f"{o.name}.ply"
                    geometry_mesh(o.geometry).export(path)
                    self._models[o.name] = path
        return dict(self._models)

    def write_observation(self, step: int, frame: Frame, grounded) -> None:
        from goalscene.perception.plugin import estimate_to_dict

        d = self.step_dir(step)
        if grounded.estimate is not None:
            (d / "estimate.json").write_text(json.dumps(estimate_to_dict(grounded.estimate), indent=1))
        (d / "facts.txt").write_text("".join(f"{f}\n" for f in sorted(grounded.facts, key=str)))
        k = max(1, int(round(1 / REPORT_SCALE)))
        self.views.append(
            {
                "step": step,
                "observed": np.array(frame.depth[::k, ::k]),
                "estimated": _render_belief(grounded.belief, frame, REPORT_SCALE),
                "facts": sorted(str(f) for f in grounded.facts if f.predicate in ("on", "in", "has", "pose")),
            }
        )

    def write_truth(self, step: int, world: Scene) -> None:
        """The backend's true world at this step (a simulator's), for evaluating the estimates."""
        doc = {o.name: o.T_world_object.to_list() for o in world.objects}
        (self.step_dir(step) / "truth.json").write_text(json.dumps(doc, indent=1))

    def write_refinement(self, step: int, ref, attempt: int) -> None:
        d = self.step_dir(step)
        a = d / f"attempt-{attempt}"
        a.mkdir(exist_ok=True)
        segments = []
        for k, seg in enumerate(ref.segments):
            entry = {"name": seg.name, "gripper": seg.gripper}
            if seg.gripper == "open":  # how wide [m]: a grasp's pre-shape or a release
                entry["opening"] = seg.fingers
            if seg.trajectory is not None:
                path = a / f"{k:02d}-{seg.name}.json"
                path.write_text(json.dumps(seg.trajectory.to_ros(), indent=1))
                entry["trajectory"] = str(path.relative_to(self.root))
                entry["duration"] = seg.trajectory.duration
            segments.append(entry)
        grasp = None
        if ref.grasp is not None:
            g = ref.grasp
            grasp = {
                "rank": ref.grasp_rank,
                "score": g.score,
                "terms": list(g.terms),
                "width": g.width,
                "T_object_gripper": g.T_object_gripper.to_list(),
            }
        doc = {
            "action": str(ref.action),
            "attempt": attempt,
            "grasp": grasp,
            "rejected": list(ref.rejected),
            "planning_time": ref.planning_time,
            "T_world_placed": ref.T_world_placed.to_list() if ref.T_world_placed is not None else None,
            "segments": segments,
        }
        (d / "action.json").write_text(json.dumps(doc, indent=1))

    def note_grasp(self, step: int, obj: str, T_world_gripper) -> None:
        self.grasps.append(
            {
                "step": step,
                "object": obj,
                "point": T_world_gripper.translation,
                "approach": T_world_gripper.rotation[:, 0],
            }
        )

    def write_plan(self, index: int, plan: Plan) -> None:
        d = self.root / "plans"
        d.mkdir(exist_ok=True)
        (d / f"plan-{index}.txt").write_text(plan.to_text())

    def write_result(self, result) -> None:
        """run.json and report.png (where anything was observed), then the earlier run's files go."""
        (self.root / "run.json").write_text(json.dumps(_jsonable(result), indent=1))
        if self.views:
            write_report_png(self.root / "report.png", result, self.views, self.grasps)
        shutil.rmtree(self.root / PREVIOUS_RUN, ignore_errors=True)

    def abandon(self) -> None:
        """This run's files removed and the earlier run's put back (a run stopped before its result)."""
        stash = self.root / PREVIOUS_RUN
        if not stash.is_dir():
            return
        self._remove_run()
        for p in stash.iterdir():
            p.rename(self.root / p.name)
        stash.rmdir()

    def _remove_run(self) -> None:
        for p in _run_entries(self.root):
            if p.is_dir():
                shutil.rmtree(p)
            else:
                p.unlink()


def _render_belief(belief: Scene, frame: Frame, scale: float) -> np.ndarray:
    """Clean depth of the believed world from the frame's camera (MuJoCo ray casting)."""
    import mujoco

    from goalscene.execution.sim.camera import RayCamera
    from goalscene.execution.sim.world import build_model

    model, index = build_model(belief)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert frame.T_world_camera is not None
    depth, _ = RayCamera(frame.intrinsics.scaled(scale), None).clean(
        model, data, index, frame.T_world_camera, robot=False
    )
    return depth


def write_report_png(path: Path, result, views: list[dict], grasps: list[dict]) -> None:
    """The report: a row per observation (observed depth, estimated depth, its on/in facts), the
    grasps in a top view, the scene graph before and after."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = len(views) + 1
    fig, axes = plt.subplots(rows, 3, figsize=(11, 2.6 * rows), squeeze=False)
    valid = np.concatenate([v["observed"][v["observed"] > 0] for v in views] or [np.ones(1)])
    lo, hi = np.percentile(valid, [1, 99]) if valid.size else (0.5, 1.5)
    step_action = {s.index: s.action for s in result.steps}
    for r, v in enumerate(views):
        title = "start" if v["step"] == 0 else f"after {step_action.get(v['step'], v['step'])}"
        for c, key in enumerate(("observed", "estimated")):
            ax = axes[r, c]
            img = np.where(v[key] > 0, v[key], np.nan)
            ax.imshow(img, cmap="viridis", vmin=lo, vmax=hi)
            ax.set_title(f"{key} depth, {title}", fontsize=7)
            ax.axis("off")
        ax = axes[r, 2]
        ax.axis("off")
        ax.text(0.0, 1.0, "\n".join(v["facts"]) or "(no on/in facts)", va="top", fontsize=7, family="monospace")
    ax = axes[-1, 0]
    for g in grasps:  # each grasp point, with an arrow 6 cm long along its approach's top-view part
        p, a = g["point"], g["approach"]
        ax.plot(p[1], p[0], "o", color="C3")
        tail = (p[1] - 0.06 * a[1], p[0] - 0.06 * a[0])
        ax.annotate("", xy=(p[1], p[0]), xytext=tail, arrowprops={"arrowstyle": "->", "color": "C3"})
        ax.annotate(f"{g['step']}: {g['object']}", (p[1], p[0]), fontsize=7)
    if grasps:  # at least 30 cm across, so that one grasp is not drawn at the scale of its arrow
        ys, xs = np.array([g["point"][1] for g in grasps]), np.array([g["point"][0] for g in grasps])
        half = max(0.15, 0.55 * max(np.ptp(ys), np.ptp(xs)))
        ax.set_xlim((ys.max() + ys.min()) / 2 + half, (ys.max() + ys.min()) / 2 - half)  # y grows to the left
        ax.set_ylim((xs.max() + xs.min()) / 2 - half, (xs.max() + xs.min()) / 2 + half)
    else:
        ax.text(0.5, 0.5, "(no grasp)", ha="center", va="center", fontsize=7, transform=ax.transAxes)
        ax.invert_xaxis()
    ax.set_title("chosen grasps (top view, y left-right, x up)", fontsize=7)
    ax.set_aspect("equal")
    for c, (label, v) in enumerate((("scene graph before", views[0]), ("scene graph after", views[-1])), start=1):
        ax = axes[-1, c]
        ax.axis("off")
        ax.set_title(label, fontsize=7)
        ax.text(0.0, 1.0, "\n".join(v["facts"]), va="top", fontsize=7, family="monospace")
    status = f"{result.scene}: {result.status.value} ({result.reason}); {len(result.steps)} actions, {result.replans} replans"
    lines = textwrap.wrap(status, 150) or [""]
    fig.suptitle("\n".join(lines), fontsize=9)
    with warnings.catch_warnings():  # a crowded figure (dozens of facts a row) keeps its plain layout, silently
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - (0.2 + 0.12 * len(lines)) / (2.6 * rows)))  # room for the title
    fig.savefig(path, dpi=80)
    plt.close(fig)
