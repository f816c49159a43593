"""``notebooks time``: the measured times file, merged per cache state, and the line each notebook opens with."""

from __future__ import annotations

import json
import re

import pytest

from lgm_lite.cli import main
from lgm_lite.notebook_times import NOTEBOOKS_DIR, expected_time, expected_time_line, merge_times, notebook_paths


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
    stamped = merge_times(merge_times(None, warm), {**empty, "notebooks": [{**empty["notebooks"][0],
                          "git_commit": "bbbb", "machine": "AMD"}]}, old_commit="aaaa",
                          old_machine="Intel")["notebooks"]["01_a.ipynb"]  # fmt: skip
    assert stamped["warm"]["git_commit"] == "aaaa" and stamped["empty"]["git_commit"] == "bbbb"
    assert stamped["warm"]["machine"] == "Intel" and stamped["empty"]["machine"] == "AMD"  # each keeps its own


def test_expected_time_reads_the_measurement_or_says_it_is_missing(tmp_path, capsys):
    times = tmp_path / "times.json"
    assert "not measured yet" in expected_time_line("01_a", times)
    record = {"git_commit": "abcdef123456", "machine": "2 cores",
              "metrics": {"notebooks": {"01_a.ipynb": {"warm": {"seconds": 90.0}, "empty": {"seconds": 300.0}}}}}
    times.write_text(json.dumps(record))
    line = expected_time_line("01_a", times)
    assert "1.5 min from a warm cache and 5.0 min from an empty cache (fresh machine, notebooks in order)" in line
    assert "abcdef12" in line and "on 2 cores," in line
    assert expected_time("01_a", times) is None and capsys.readouterr().out == line + "\n"
    record["metrics"]["notebooks"]["01_a.ipynb"]["warm"]["machine"] = "AMD EPYC"  # re-timed elsewhere
    times.write_text(json.dumps(record))
    assert "on 2 cores and AMD EPYC," in expected_time_line("01_a", times)


def test_notebooks_time_refuses_a_directory_for_results(tmp_path, capsys):
    assert main(["notebooks", "time", "--only", "01", "--results", str(tmp_path)]) == 2
    assert "is a directory; expected a JSON file path" in capsys.readouterr().err


NOTEBOOKS = [pytest.param(p, id=p.name) for p in notebook_paths()]


@pytest.mark.parametrize("path", NOTEBOOKS)
def test_each_notebook_opens_with_its_measured_time(path):
    notebook = json.loads(path.read_text(encoding="utf-8"))
    first = next(c for c in notebook["cells"] if c["cell_type"] == "code")
    assert f'expected_time("{path.stem}")' in "".join(first["source"]), (
        f"{path.name}: the first code cell should print its measured time (expected_time({path.stem!r}))")


HARD_THREADS = re.compile(r"(set_num_threads\(\s*\d|threads\s*=\s*\d|--threads\s+\d|LGM_THREADS\s*=\s*\d)")


@pytest.mark.parametrize("path", [*NOTEBOOKS, *[pytest.param(p, id=p.name) for p in sorted(
    (NOTEBOOKS_DIR / "solutions").glob("*.ipynb"))]])  # fmt: skip
def test_no_notebook_hard_codes_a_thread_count(path):
    notebook = json.loads(path.read_text(encoding="utf-8"))
    code = "\n".join("".join(c["source"]) for c in notebook["cells"] if c["cell_type"] == "code")
    found = HARD_THREADS.findall(code)
    assert not found, f"{path.name} fixes a thread count ({found[0]!r}); expected provenance.idle_cores()"


def test_the_thread_check_catches_a_fixed_count():
    assert HARD_THREADS.search("torch.set_num_threads(2)") and HARD_THREADS.search("MaskerConfig(threads=2)")
    assert not HARD_THREADS.search("torch.set_num_threads(idle_cores())")


def _write_notebook(path, source: str) -> None:
    import nbformat

    nbformat.write(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)]), path)


@pytest.mark.parametrize("mode, sees_the_first", [("series", True), ("each", False)])
def test_an_empty_cache_is_shared_in_series_and_fresh_for_each(tmp_path, monkeypatch, mode, sees_the_first):
    from lgm_lite import notebook_times

    folder = tmp_path / "notebooks"
    folder.mkdir()
    _write_notebook(folder / "01_make.ipynb", "import os, pathlib\n"
                    "root = pathlib.Path(os.environ['LGM_CACHE'])\nassert not any(root.iterdir())\n"
                    "(root / 'made').write_text('1')")  # fmt: skip
    check = "assert (root / 'made').exists()" if sees_the_first else "assert not (root / 'made').exists()"
    root = "import os, pathlib\nroot = pathlib.Path(os.environ['LGM_CACHE'])\n"
    _write_notebook(folder / "02_use.ipynb", root + check)
    monkeypatch.setattr(notebook_times, "NOTEBOOKS_DIR", folder)
    run = notebook_times.time_notebooks(empty_cache=mode, progress=False)
    assert run["cache"] == {"series": "empty", "each": "empty_alone"}[mode]
    assert [(r["notebook"], r["passed"]) for r in run["notebooks"]] == [("01_make.ipynb", True), ("02_use.ipynb", True)]


def test_an_unknown_empty_cache_mode_is_refused():
    from lgm_lite.notebook_times import time_notebooks

    with pytest.raises(ValueError, match="empty cache mode 'both' is unknown; expected one of series, each"):
        time_notebooks(empty_cache="both", progress=False)


def test_expected_time_names_the_commit_of_each_entry(tmp_path):
    times = tmp_path / "times.json"
    entry = {"warm": {"seconds": 60.0, "git_commit": "11111111aaaa"},
             "empty": {"seconds": 120.0, "git_commit": "22222222bbbb"}}
    record = {"git_commit": "99999999ffff", "machine": "2 cores", "metrics": {"notebooks": {"01_a.ipynb": entry}}}
    times.write_text(json.dumps(record))
    line = expected_time_line("01_a", times)
    assert "commit 11111111, 22222222;" in line and "99999999" not in line


def test_the_times_table_marks_a_notebook_over_its_bar(tmp_path):
    from lgm_lite.tables import notebook_times_table

    entry = {"warm": {"seconds": 240.0, "passed": True, "git_commit": "aaaaaaa1"},
             "empty": {"seconds": 727.0, "passed": True, "git_commit": "bbbbbbb2"}}  # fmt: skip
    record = {"metrics": {"notebooks": {"03_x.ipynb": entry}}, "command": "c", "seed": None, "git_commit": "ccc",
              "wall_seconds": 1.0, "machine": "2 cores", "created": "now"}  # fmt: skip
    (tmp_path / "notebook_times.json").write_text(json.dumps(record))
    table = notebook_times_table(tmp_path)
    assert "| `03_x.ipynb` | 4.0 min | 12.1 min | yes / **no** | aaaaaaa, bbbbbbb |" in table
    assert "4.0 min together (bar 25)" in table
