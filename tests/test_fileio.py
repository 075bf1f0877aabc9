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


def test_read_text_refuses_what_is_not_a_small_utf8_file(tmp_path):
    from goalscene.domain.fileio import read_text

    (tmp_path / "ok.txt").write_text("héllo")
    assert read_text(tmp_path / "ok.txt") == "héllo"
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe{}")
    (tmp_path / "big.txt").write_text("x" * 11)
    cases = [
        (tmp_path / "bin.json", r"bin.json: not UTF-8 text \(byte 0\)"),
        (tmp_path, "a folder, not a file to read"),
        ("/dev/zero", "/dev/zero: not a regular file"),  # never read: it has no end
        (tmp_path / "none.txt", "none.txt: no such file"),
    ]
    for path, message in cases:
        with pytest.raises(InputFileError, match=message):
            read_text(path)
    with pytest.raises(InputFileError, match="larger than"):
        read_text(tmp_path / "big.txt", limit=10)
    assert read_text(tmp_path / "big.txt", limit=11) == "x" * 11


def test_an_output_that_is_a_folder_or_no_name_is_refused_before_writing(tmp_path):
    from goalscene.domain.fileio import check_writable

    (tmp_path / "d").mkdir()
    for bad, message in ((tmp_path / "d", "it is a folder"), ("", "not a file name"), (tmp_path / "..", "not a file")):
        with pytest.raises(InputFileError, match=message):
            check_writable(bad)
        with pytest.raises(InputFileError, match=message):
            atomic_write(bad, lambda p: p.write_text("x"))
    assert check_writable(tmp_path / "new.json") == tmp_path / "new.json"


def test_atomic_write_all_writes_every_file_or_none(tmp_path):
    from goalscene.domain.fileio import atomic_write_all

    a, b = tmp_path / "a.json", tmp_path / "a.png"
    a.write_text("old a")
    b.mkdir()  # a folder where the second file goes: nothing may be written
    with pytest.raises(InputFileError, match="a.png: it is a folder"):
        atomic_write_all([(a, lambda p: p.write_text("new a")), (b, lambda p: p.write_text("new b"))])
    assert a.read_text() == "old a" and sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "a.png"]
    b.rmdir()

    def failing(p):
        raise RuntimeError("renderer failed")

    with pytest.raises(RuntimeError):  # the second file's writer fails: the first is not replaced either
        atomic_write_all([(a, lambda p: p.write_text("new a")), (b, failing)])
    assert a.read_text() == "old a" and sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    atomic_write_all([(a, lambda p: p.write_text("new a")), (b, lambda p: p.write_text("new b"))])
    assert (a.read_text(), b.read_text()) == ("new a", "new b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "a.png"]  # no temporary left


def test_atomic_write_all_puts_the_old_files_back_when_a_rename_fails(tmp_path, monkeypatch):
    import os

    from goalscene.domain import fileio

    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    b.write_text("old b")
    real = os.replace

    def replace(src, dst):
        if str(dst) == str(b) and ".old" not in str(src):
            raise OSError(28, "No space left on device")
        real(src, dst)

    monkeypatch.setattr(fileio.os, "replace", replace)
    with pytest.raises(InputFileError, match="b.txt: No space left on device"):
        fileio.atomic_write_all([(a, lambda p: p.write_text("new a")), (b, lambda p: p.write_text("new b"))])
    assert (a.read_text(), b.read_text()) == ("old a", "old b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_atomic_writes_give_new_files_the_usual_mode_and_keep_an_old_files(tmp_path):
    import os
    import stat

    mask = os.umask(0o022)
    try:
        atomic_write(tmp_path / "new.txt", lambda p: p.write_text("x"))
        assert stat.S_IMODE((tmp_path / "new.txt").stat().st_mode) == 0o644  # not mkstemp's 0600
        (tmp_path / "old.txt").write_text("x")
        (tmp_path / "old.txt").chmod(0o640)
        atomic_write(tmp_path / "old.txt", lambda p: p.write_text("y"))
        assert stat.S_IMODE((tmp_path / "old.txt").stat().st_mode) == 0o640
    finally:
        os.umask(mask)


def test_a_goal_scene_saved_with_a_byte_order_mark_and_crlf_reads_as_without(tmp_path):
    """Some Windows editors start UTF-8 files with a byte-order mark and end lines with CRLF: the
    PDDL and the sidecar read the same (the mark was 'not a PDDL name' on line 1, or bad TOML)."""
    from goalscene.domain.fileio import read_text
    from goalscene.domain.scenefile import load_goal_scene
    from goalscene.problems import PROBLEMS_DIR

    for suffix in (".pddl", ".scene.toml"):
        text = (PROBLEMS_DIR / f"stack2{suffix}").read_text()
        (tmp_path / f"stack2{suffix}").write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    assert read_text(tmp_path / "stack2.pddl").startswith("; A block")
    plain = load_goal_scene(PROBLEMS_DIR / "stack2.pddl")
    marked = load_goal_scene(tmp_path / "stack2.pddl")
    assert marked.goal == plain.goal and marked.init == plain.init and marked.initial.names == plain.initial.names
