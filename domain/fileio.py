"""Files written safely: folders created with a one-line error for what blocks them, and atomic
writes (a temporary file beside the target, renamed over it), so a failed write loses nothing."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from goalscene.domain.errors import InputFileError


def make_folder(folder: str | os.PathLike, what: str = "cannot create a folder") -> Path:
    """`folder` and its parents created (an existing folder is fine); a regular file or another
    obstacle in the way is an InputFileError (exit 3) naming what is in the way, as is any other
    reason the system gives (no permission, a read-only file system), not a traceback."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocker = next((p for p in (folder, *folder.parents) if p.exists() and not p.is_dir()), folder)
        raise InputFileError(f"{what}: {blocker} is a file, not a folder") from None
    except OSError as exc:  # no permission, a read-only or virtual file system (/proc), no space
        raise InputFileError(f"{what}: {folder}: {exc.strerror}") from None
    return folder


def atomic_write(path: str | os.PathLike, write) -> None:
    """Call `write(tmp)` on a temporary file beside `path`, then rename it over `path`: a failed
    write leaves whatever was at `path` untouched."""
    path = Path(path)
    make_folder(path.parent, f"cannot write {path}")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix or ".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
