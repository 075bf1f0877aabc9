"""Checked reading of the JSON files of recorded frames (goalscene frame folders, BOP scenes).

Required fields (`get_field`, `get_number`, a SceneFormatError naming the missing or bad field),
rigid transforms (`get_pose`) and JSON files (`load_json`: InputFileError when unreadable,
SceneFormatError when not JSON).

Rotations: a stored rotation within `ROTATION_TOLERANCE` of orthonormal (the largest entry of
``R R^T - I``; BOP files round theirs, LM-O's are up to 2e-3 off) is projected onto SO(3) by SVD,
and a `RotationProjectedWarning` says so once per file where one was more than `ROTATION_NOTE` off
(less is float rounding); beyond the tolerance the field is a `SceneFormatError`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from goalscene.domain.errors import SceneFormatError, quoted
from goalscene.domain.fileio import parse_json, read_text
from goalscene.domain.sidecar_fields import MAX_SIZE
from goalscene.domain.types import Pose

ROTATION_TOLERANCE = 1e-2  # largest |(R R^T - I)_ij| projected onto SO(3); beyond it, an error
ROTATION_NOTE = 1e-4  # projections beyond this error are noted (below it: float rounding, silent)


class DataNote(UserWarning):
    """Something about the input worth one line to the user, not an error (`cmd_options.data_notes`)."""


class RotationProjectedWarning(DataNote):
    """Stored rotations were slightly off orthonormal (rounded) and were projected onto SO(3)."""


class ImageSizeWarning(DataNote):
    """A depth image whose size none of its dataset's camera files gives."""


def get_field(obj: dict, key: str, where: str):
    """`obj[key]`; a SceneFormatError naming `key` if `obj` is not a dict or lacks it."""
    if not isinstance(obj, dict) or key not in obj:
        raise SceneFormatError(f"{where}: missing field '{key}'")
    return obj[key]


def get_number(obj: dict, key: str, where: str, positive: bool = True) -> float:
    v = get_field(obj, key, where)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or (positive and v <= 0):
        raise SceneFormatError(f"{where}: field '{key}' must be a {'positive ' if positive else ''}number, got {v!r}")
    return float(v)


def rotation_error(R: np.ndarray) -> float:
    """The largest entry of |R R^T - I| of a (3, 3) matrix: 0 for a rotation."""
    R = np.asarray(R, dtype=np.float64)
    return float(np.max(np.abs(R @ R.T - np.eye(3))))


def project_to_so3(R: np.ndarray) -> np.ndarray:
    """The rotation nearest (3, 3) `R` in the Frobenius norm: U V^T of its SVD, det +1."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=np.float64))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def checked_rotation(R: np.ndarray, where: str, key: str) -> tuple[np.ndarray, float]:
    """(R projected onto SO(3), how far off it was) for a stored rotation within
    `ROTATION_TOLERANCE`; a SceneFormatError naming `key` beyond it or for a reflection."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise SceneFormatError(f"{where}: field '{key}' must hold a finite 3x3 rotation")
    err = rotation_error(R)
    if err > ROTATION_TOLERANCE or np.linalg.det(R) <= 0:
        raise SceneFormatError(
            f"{where}: field '{key}' is not a rotation (R R^T is {err:.1e} from the identity, "
            f"det {np.linalg.det(R):.3f}; tolerance {ROTATION_TOLERANCE:g})"
        )
    return (project_to_so3(R) if err > 0 else R), err


def note_projected(where: str, count: int, worst: float) -> None:
    """One RotationProjectedWarning for `count` rotations of `where` projected onto SO(3), the
    worst `worst` off (none where that is float rounding, below `ROTATION_NOTE`)."""
    if count and worst > ROTATION_NOTE:
        warnings.warn(
            f"{where}: {count} rotation(s) up to {worst:.1e} from orthonormal projected onto SO(3) "
            f"(tolerance {ROTATION_TOLERANCE:g})",
            RotationProjectedWarning,
            stacklevel=3,
        )


def get_pose(value, where: str, key: str, projected: list[float] | None = None) -> Pose:
    """A rigid transform from a 4x4 list; a slightly non-orthonormal rotation is projected (its
    error appended to `projected`, or noted at once when that is None)."""
    try:
        m = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        m = np.zeros(0)
    why = _not_rigid(m, value)
    if why:
        raise SceneFormatError(f"{where}: field '{key}' must be a 4x4 rigid transform ({why})")
    R, err = checked_rotation(m[:3, :3], where, key)
    if err > 1e-9:
        m[:3, :3] = R
        if projected is None:
            note_projected(where, 1, err)
        else:
            projected.append(err)
    return Pose(m)


def _not_rigid(m: np.ndarray, value) -> str:
    """Why the array `m` (read from `value`) cannot be a pose: "" where it can."""
    if m.shape != (4, 4):
        return f"got {quoted(value)}"
    if not np.all(np.isfinite(m)):
        return "it holds NaN or infinity"
    if not np.allclose(m[3], [0, 0, 0, 1]):
        return "its last row is not 0 0 0 1"
    if np.abs(m[:3, 3]).max() > MAX_SIZE:
        return f"its translation goes beyond the {MAX_SIZE:g} m a scene may span"
    return ""


def load_json(path: Path):
    """The JSON document in `path`: InputFileError if it cannot be read as UTF-8 text (exit 3),
    SceneFormatError if it is not JSON (exit 5)."""
    return parse_json(read_text(path), path)


MAX_FOCAL = 1e5  # [px] beyond any depth camera's focal length (570-1070 px for the usual ones)


def check_intrinsics(k, where: str):
    """`k` (a CameraIntrinsics) unless its numbers are beyond any camera's: a focal length over
    MAX_FOCAL px, a principal point more than an image's size outside it (SceneFormatError)."""
    if not (k.fx <= MAX_FOCAL and k.fy <= MAX_FOCAL):
        raise SceneFormatError(f"{where}: focal lengths {k.fx:g}, {k.fy:g} px are beyond {MAX_FOCAL:g} px")
    if not (-k.width <= k.cx <= 2 * k.width and -k.height <= k.cy <= 2 * k.height):
        raise SceneFormatError(
            f"{where}: principal point ({k.cx:g}, {k.cy:g}) px is far outside the {k.width}x{k.height} image"
        )
    return k
