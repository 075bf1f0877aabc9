"""domain.fileio: a folder that cannot be made is a one-line InputFileError (exit 3), whatever the
system's reason; atomic writes leave the old file when the write fails."""

import pytest

from goalscene.domain.errors import InputFileError
from goalscene.domain.fileio import atomic_write, make_folder


def test_a_folder_that_cannot_be_made_is_an_input_file_error(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputFileError, match=r"cannot create the run folder: .*file is a file, not a folder"):
        make_folder(tmp_path / "file" / "run", "cannot create the run folder")
    with pytest.raises(InputFileError, match=r"cannot create the run folder: /proc/no-such/run: "):
        make_folder("/proc/no-such/run", "cannot create the run folder")  # ENOENT from a virtual file system
    assert make_folder(tmp_path / "a" / "b").is_dir()


def test_a_failed_atomic_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")

    def failing(path):
        path.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, failing)
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["out.txt"]
