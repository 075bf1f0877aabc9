"""bench.run's CSV: rows are appended only under the header they are written with."""

import csv

import pytest

from bench.run import CSV_FIELDS, csv_header_problem, main


def test_an_older_header_is_refused_before_any_run(tmp_path, capsys):
    old = tmp_path / "old.csv"
    old.write_text(",".join(f for f in CSV_FIELDS if f != "code") + "\n")
    assert "has other columns" in csv_header_problem(old)
    with pytest.raises(SystemExit) as exc:
        main(["--scenes", "no-such-scene", "--csv", str(old)])  # refused before the scene is looked up
    assert exc.value.code == 2
    assert "append to a new file" in capsys.readouterr().err


def test_a_new_empty_or_matching_file_takes_rows(tmp_path):
    same = tmp_path / "same.csv"
    with same.open("w", newline="") as f:
        csv.writer(f).writerow(CSV_FIELDS)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    for path in (tmp_path / "new.csv", empty, same):
        assert csv_header_problem(path) == ""
