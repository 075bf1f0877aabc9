"""Files read and written safely: text read with a size limit and a one-line error for what is in
the way, folders created with a one-line error for what blocks them, and atomic writes (a
temporary file beside the target, renamed over it), so a failed write loses nothing; several
files of one result are written all or none (`atomic_write_all`)."""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from goalscene.domain.errors import InputFileError, SceneFormatError

MAX_TEXT_BYTES = 64 * 1024 * 1024  # a text input (PDDL, TOML, JSON, a plan) larger than this is refused

Writer = Callable[[Path], object]
"""Writes a file's contents to the path it is given (a temporary file beside the target)."""


def read_text(path: str | os.PathLike, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file `path` (a leading byte-order mark dropped), at most `limit` bytes; InputFileError (exit 3)
    saying why not: missing, a folder or a device (/dev/zero is never read), too large, not UTF-8,
    or what the system says."""
    path = Path(path)
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise InputFileError(f"{path}: {kind}, not a file to read")
        with path.open("rb") as f:
            data = f.read(limit + 1)
    except FileNotFoundError:
        raise InputFileError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise InputFileError(f"{path}: larger than the {limit // 2**20} MiB limit for a text file")
    try:
        return data.decode("utf-8-sig")  # a byte-order mark (some Windows editors write one) is not text
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def parse_json(text: str, source: str | os.PathLike):
    """The JSON document `text` (read from `source`); SceneFormatError (exit 5) for what is not
    JSON, nests too deep or holds a number Python will not read (over 4300 digits)."""
    import json

    return _parse(json.loads, json.JSONDecodeError, "JSON", text, source)


def parse_toml(text: str, source: str | os.PathLike) -> dict:
    """The TOML document `text` (read from `source`); SceneFormatError (exit 5) as `parse_json`."""
    import tomllib

    return _parse(tomllib.loads, tomllib.TOMLDecodeError, "TOML", text, source)


def _parse(loads: Callable[[str], object], decode_error: type[Exception], kind: str, text: str, source) -> Any:
    try:
        return loads(text)
    except decode_error as exc:
        raise SceneFormatError(f"{source}: not valid {kind}: {str(exc)[:200]}") from None
    except RecursionError:
        raise SceneFormatError(f"{source}: {kind} nested too deep to read") from None
    except ValueError as exc:  # an integer of more digits than int() takes
        raise SceneFormatError(f"{source}: not readable {kind} ({str(exc)[:80]})") from None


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


def check_writable(path: str | os.PathLike) -> Path:
    """`path` as a file to write, or InputFileError (exit 3): no file name, or a folder there.
    Nothing is created; call it before the work whose result goes there."""
    path = Path(path)
    if not path.name or path.name in (".", ".."):
        raise InputFileError(f"cannot write {str(path)!r}: not a file name")
    if path.is_dir():
        raise InputFileError(f"cannot write {path}: it is a folder")
    return path


def check_not_inputs(outputs, inputs, what: str = "--out") -> None:
    """A UsageError (exit 2) if any of `outputs` is (the same file as) one of `inputs`: a command
    never writes over a file it reads, whatever the paths' spelling or links."""
    from goalscene.domain.errors import UsageError

    read = {Path(p).resolve() for p in inputs}
    for out in outputs:
        if Path(out).resolve() in read:
            raise UsageError(f"{what}: writing {out} would replace one of the command's inputs")


def atomic_write(path: str | os.PathLike, write: Writer) -> None:
    """Call `write(tmp)` on a temporary file beside `path`, then rename it over `path`: a failed
    write leaves whatever was at `path` untouched (InputFileError for what the system refuses)."""
    atomic_write_all([(path, write)])


def atomic_write_all(files: Sequence[tuple[str | os.PathLike, Writer]]) -> None:
    """Write every (path, write) of one result, all or none: each to a temporary file beside its
    path first, then each renamed over its path, the files already there put back if a rename
    fails. A failure before the renames (a folder in the way, no permission, `write` raising)
    leaves every path as it was."""
    targets = [check_writable(p) for p, _ in files]
    if len(set(targets)) != len(targets):
        raise ValueError(f"one file given twice among {[str(t) for t in targets]}")
    temps: list[Path] = []
    try:
        for path, (_, write) in zip(targets, files):
            make_folder(path.parent, f"cannot write {path}")
            try:
                fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix or ".tmp")
            except OSError as exc:
                raise InputFileError(f"cannot write {path}: {exc.strerror or exc}") from None
            os.close(fd)
            temps.append(Path(name))
            write(temps[-1])
            os.chmod(temps[-1], _file_mode(path))  # mkstemp's 0600 would make every output private
        _rename_all(temps, targets)
    finally:
        for tmp in temps:
            tmp.unlink(missing_ok=True)


def _file_mode(path: Path) -> int:
    """The permissions a replaced file keeps; a new file gets what open() would give it (0666 less the umask)."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def _rename_all(temps: list[Path], targets: list[Path]) -> None:
    """Each temp renamed over its target; on a failure, the targets already replaced get their
    former files back (kept aside as `.old` temps until all renames are done)."""
    done: list[tuple[Path, Path | None]] = []  # (target, its former file set aside, or None: none)
    try:
        for tmp, path in zip(temps, targets):
            old = None
            if path.exists() and len(targets) > 1:
                old = path.with_name(f".{path.name}.{os.getpid()}.old")
                os.replace(path, old)
            done.append((path, old))
            os.replace(tmp, path)
    except OSError as exc:
        failed = path
        for replaced, old in reversed(done):
            if old is not None:
                os.replace(old, replaced)
            else:
                replaced.unlink(missing_ok=True)
        raise InputFileError(f"cannot write {failed}: {exc.strerror or exc}") from None
    for _, old in done:
        if old is not None:
            old.unlink(missing_ok=True)
