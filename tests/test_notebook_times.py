"""``notebooks time``: the measured times file, merged per cache state, and the line each notebook opens with."""

from __future__ import annotations

import json

import pytest

from lgm_lite.cli import main
from lgm_lite.notebook_times import expected_time, expected_time_line, merge_times, notebook_paths


def test_notebook_paths_are_the_numbered_notebooks_in_order():
    names = [p.name for p in notebook_paths()]
    assert names == sorted(names) and names[0].startswith("01_") and all(n[:2].isdigit() for n in names)
    assert [p.name[:2] for p in notebook_paths(["04"])] == ["04"]
    with pytest.raises(ValueError, match="no notebook starts with 99"):
        notebook_paths(["99"])


def test_times_merge_per_notebook_and_cache_state():
    warm = {"cache": "warm", "notebooks": [{"notebook": "01_a.ipynb", "seconds": 20.0, "passed": True, "error": None}]}
    empty = {"cache": "empty", "notebooks": [{"notebook": "01_a.ipynb", "seconds": 90.0, "passed": True,
                                              "error": None}]}  # fmt: skip
    merged = merge_times(merge_times(None, warm), empty)
    assert merged["notebooks"]["01_a.ipynb"] == {"warm": {"seconds": 20.0, "passed": True, "error": None},
                                                "empty": {"seconds": 90.0, "passed": True, "error": None}}


def test_expected_time_reads_the_measurement_or_says_it_is_missing(tmp_path, capsys):
    times = tmp_path / "times.json"
    assert "not measured yet" in expected_time_line("01_a", times)
    record = {"git_commit": "abcdef123456", "machine": "2 cores",
              "metrics": {"notebooks": {"01_a.ipynb": {"warm": {"seconds": 90.0}, "empty": {"seconds": 300.0}}}}}
    times.write_text(json.dumps(record))
    line = expected_time_line("01_a", times)
    assert "1.5 min from a warm cache and 5.0 min from a empty cache" not in line  # grammar is checked below
    assert "1.5 min from a warm cache" in line and "5.0 min from an empty cache" in line and "abcdef12" in line
    assert expected_time("01_a", times) is None and capsys.readouterr().out == line + "\n"


def test_notebooks_time_refuses_a_directory_for_results(tmp_path, capsys):
    assert main(["notebooks", "time", "--only", "01", "--results", str(tmp_path)]) == 2
    assert "is a directory; expected a JSON file path" in capsys.readouterr().err
