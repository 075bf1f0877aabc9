"""The meshes of a frame's objects, read once per process (the look-again loop reads the same
models every frame) and brought into metres by the frame's model scales."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from goalscene.domain.errors import InputFileError, SceneFormatError

if TYPE_CHECKING:
    from goalscene.perception.frames import Frame

_MESHES: dict[tuple, Any] = {}  # (resolved path, mtime_ns, size) -> trimesh mesh as read


def _read_mesh(path: Path):
    """The mesh at `path`, parsed once per process and file version (a changed file is read
    again); a copy each call, so a caller may scale or move it."""
    import trimesh

    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _MESHES:
        try:
            mesh = trimesh.load(path, force="mesh", process=False)
        except Exception as exc:
            raise SceneFormatError(f"{path}: not a readable mesh ({exc})") from None
        if len(getattr(mesh, "faces", ())) == 0:
            raise SceneFormatError(f"{path}: not a readable mesh (no triangles)")
        if len(_MESHES) >= 64:  # a long-running process with many models keeps the latest 64
            _MESHES.pop(next(iter(_MESHES)))
        _MESHES[key] = mesh
    return _MESHES[key].copy()


def load_meshes(frame: Frame, names) -> dict:
    """trimesh meshes [m] for `names` from the frame's model paths (UnknownObjectError if absent);
    each file is parsed once per process (the look-again loop reads the same models every frame)."""
    from goalscene.domain.errors import UnknownObjectError, choices_message

    out = {}
    for n in names:
        if n not in frame.model_paths:
            valid = list(frame.model_paths) or ["(no object with a mesh in this frame)"]
            raise UnknownObjectError(choices_message("object", n, valid))
        path = Path(frame.model_paths[n])
        if not path.is_file():
            raise InputFileError(f"mesh {path} of object {n!r} is missing")
        mesh = _read_mesh(path)
        s = frame.mesh_scale(n)
        if s != 1.0:
            mesh.apply_scale(s)
        out[n] = mesh
    return out
