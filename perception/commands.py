"""The perception subcommands: `goalscene perceive` and `goalscene eval-pose`.

Thin wrappers: `perceive` runs a plugin (`perception.plugin.load_estimator`) on one frame and
writes its SceneEstimate as JSON, with a PNG of the observed depth, the estimate's rendered depth
and their residual beside it; `eval-pose` runs it on recorded frames and/or seeded synthetic scenes
and prints (and writes as CSV) ADD and ADD-S per object, or on a BOP split (`--split`), writing the
BOP challenge CSV. Heavy modules load inside the functions.

This module declares the two subcommands' arguments (`register`); their work is in
`cmd_perceive` and `cmd_eval`, the options they share with every subcommand that runs an
estimator in `cmd_options`. Other stages import those from here: `add_estimator_options(parser)`
and `estimator_from_args(args)` (and `run_estimator` for the progress bar) stay stable.
"""

from __future__ import annotations

from pathlib import Path

from goalscene.perception.cmd_eval import cmd_eval_pose, evaluate, format_table, synthetic_frames, write_csv
from goalscene.perception.cmd_options import (
    FOCAL_PX,
    MAX_SYNTHETIC,
    add_estimator_options,
    check_device,
    configure_warp,
    data_notes,
    estimator_from_args,
    int_in,
    non_negative_int,
    run_estimator,
)
from goalscene.perception.cmd_perceive import PERCEIVE_EPILOG, ResidualPanels, cmd_perceive, residual_panels

__all__ = [
    "FOCAL_PX",
    "ResidualPanels",
    "add_estimator_options",
    "check_device",
    "configure_warp",
    "data_notes",
    "estimator_from_args",
    "evaluate",
    "format_table",
    "non_negative_int",
    "register",
    "residual_panels",
    "run_estimator",
    "synthetic_frames",
    "write_csv",
]

EXAMPLE_YCB_MODELS = "data/ycbv/models"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "perceive", help="estimate the poses of the named objects in a depth frame", epilog=PERCEIVE_EPILOG
    )
    p.add_argument("frame", help="a frame folder (frame.json + depth), or BOP_SCENE_DIR:IMAGE_ID")
    p.add_argument("--objects", nargs="+", required=True, metavar="NAME", help="the objects expected in the frame")
    p.add_argument("--out", required=True, type=Path, help="where to write the estimate (JSON)")
    add_estimator_options(p)
    p.set_defaults(func=cmd_perceive)

    e = subparsers.add_parser(
        "eval-pose", help="ADD / ADD-S of the estimator on frames, synthetic scenes or a BOP split"
    )
    e.add_argument(
        "frames",
        nargs="*",
        help="frame folders or BOP_SCENE_DIR:IMAGE_ID with ground truth; with --split, one BOP dataset folder",
    )
    e.add_argument(
        "--split",
        default=None,
        metavar="NAME",
        help="evaluate every target image of this split of the BOP dataset given (e.g. test)",
    )
    e.add_argument(
        "--targets",
        type=Path,
        default=None,
        metavar="FILE",
        help="with --split: the BOP targets file (default: DATASET/test_targets_bop19.json where present, "
        "else every ground-truth object)",
    )
    e.add_argument("--objects", nargs="+", metavar="NAME", help="objects to estimate (default: all with ground truth)")
    e.add_argument(
        "--synthetic",
        type=int_in(0, MAX_SYNTHETIC),
        default=0,
        metavar="N",
        help=f"also N seeded synthetic scenes, 0..{MAX_SYNTHETIC}",
    )
    e.add_argument(
        "--ycb-models",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"meshes to use in synthetic scenes besides boxes and cylinders (e.g. {EXAMPLE_YCB_MODELS})",
    )
    e.add_argument("--workdir", type=Path, default=None, help="where synthetic scenes' meshes go (default: a temp dir)")
    e.add_argument(
        "--csv",
        type=Path,
        default=None,
        help="write the per-object table here; with --split, the BOP challenge CSV "
        "(scene_id,im_id,obj_id,score,R,t,time; t in mm)",
    )
    add_estimator_options(e)
    e.set_defaults(func=cmd_eval_pose)
