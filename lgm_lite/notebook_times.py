"""How long each notebook takes at the default run level, measured, and the line each notebook opens with.

``python -m lgm_lite notebooks time`` executes the notebooks one at a time, in order, at the default level
(what a person in JupyterLab gets: neither ``LGM_QUICK`` nor ``LGM_FULL``), each in a fresh kernel, and writes
``data/results/notebook_times.json``: every notebook's wall time with the cache as it was (``warm``, the
default ``$LGM_CACHE``), or with ``--empty-cache`` from a new empty cache folder, the first run on a fresh
machine, which builds the datasets and renders: ``series`` (the default) shares one folder across the notebooks
in order, as a student stepping through them meets it (``empty``), and ``each`` gives every notebook its own
(``empty_alone``: a notebook opened first). The results file records the command, commit and
machine like every other.

Each notebook's first code cell calls :func:`expected_time`, which prints its measured times from that file,
so the time a student reads is the time the committed code took, not a promise.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

from lgm_lite.provenance import REPO_ROOT, RESULTS_DIR, git_commit, machine

NOTEBOOKS_DIR = REPO_ROOT / "notebooks"
TIMES_FILE = RESULTS_DIR / "notebook_times.json"
LEVEL_VARIABLES = ("LGM_QUICK", "LGM_FULL")
"""Unset for the default level."""
CELL_TIMEOUT = 1800
"""Seconds one cell may run before the measurement calls the notebook failed."""


def notebook_paths(only: list[str] | None = None) -> list[Path]:
    """The numbered notebooks in order, or those whose names start with one of ``only`` (e.g. ``04``)."""
    paths = sorted(NOTEBOOKS_DIR.glob("[0-9][0-9]_*.ipynb"))
    if only:
        paths = [p for p in paths if any(p.name.startswith(o) for o in only)]
        if not paths:
            raise ValueError(f"no notebook starts with {', '.join(only)}; expected e.g. 01 or 04_masker")
    return paths


def run_notebook(path: Path, env: dict[str, str], timeout: int = CELL_TIMEOUT) -> dict:
    """Execute ``path`` in a fresh kernel with the environment ``env``; its wall time and whether it passed."""
    import nbformat
    from nbclient import NotebookClient

    notebook = nbformat.read(path, as_version=4)
    saved = {k: os.environ.get(k) for k in set(env) | set(LEVEL_VARIABLES)}
    for k in LEVEL_VARIABLES:
        os.environ.pop(k, None)
    os.environ.update(env)
    start = time.perf_counter()
    error = None
    try:
        NotebookClient(notebook, timeout=timeout, kernel_name="python3",
                       resources={"metadata": {"path": str(path.parent)}}).execute()  # fmt: skip
    except Exception as exc:  # a failing cell: record which, keep measuring the others
        error = (str(exc).strip().splitlines() or [type(exc).__name__])[-1][:300]
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return {"notebook": path.name, "seconds": round(time.perf_counter() - start, 1), "passed": error is None,
            "error": error}  # fmt: skip


EMPTY_CACHE_MODES = ("series", "each")
"""``series``: one new empty cache that the notebooks share, run in order (a fresh machine, stepped through);
``each``: every notebook alone from its own empty cache (one opened first on a fresh machine)."""
CACHE_STATES = {"warm": "a warm cache", "empty": "an empty cache (fresh machine, notebooks in order)",
                "empty_alone": "an empty cache (this notebook alone)"}  # fmt: skip
"""The cache states that a times file records, and how the expected-time line names each."""


def time_notebooks(only: list[str] | None = None, empty_cache: str | None = None, progress: bool = True) -> dict:
    """Run the notebooks one at a time at the default level; each one's wall time.

    ``empty_cache`` is ``None`` (the cache as it is: ``warm``), or one of :data:`EMPTY_CACHE_MODES`
    (``empty`` for a shared series, ``empty_alone`` for each on its own).
    """
    from tqdm import tqdm

    if empty_cache not in (None, *EMPTY_CACHE_MODES):
        raise ValueError(f"empty cache mode {empty_cache!r} is unknown; expected one of {', '.join(EMPTY_CACHE_MODES)}")
    paths = notebook_paths(only)
    env = {"MPLBACKEND": "Agg"}
    holder = tempfile.TemporaryDirectory(prefix="lgm_empty_cache_") if empty_cache else None
    shared = tempfile.mkdtemp(dir=holder.name) if empty_cache == "series" else None
    runs = []
    for path in tqdm(paths, desc="notebooks", unit="notebook", disable=not progress, file=sys.stderr):
        run_env = dict(env)
        if holder is not None:
            run_env["LGM_CACHE"] = shared or tempfile.mkdtemp(dir=holder.name)
        runs.append(run_notebook(path, run_env))
        print(f"{path.name}: {runs[-1]['seconds']:.0f} s{'' if runs[-1]['passed'] else ' FAILED'}",
              file=sys.stderr, flush=True)  # fmt: skip
    if holder is not None:
        holder.cleanup()
    cache = {None: "warm", "series": "empty", "each": "empty_alone"}[empty_cache]
    commit, host = git_commit(), machine()
    for run in runs:  # each entry keeps the code and the machine it timed, as later runs merge into the same file
        run["git_commit"], run["machine"] = commit, host
    return {"cache": cache, "notebooks": runs, "total_seconds": round(sum(r["seconds"] for r in runs), 1)}


def merge_times(old: dict | None, new: dict, old_commit: str | None = None, old_machine: str | None = None) -> dict:
    """The times file's metrics with ``new`` (one cache state) folded in: per notebook, per cache state.

    An older entry that does not name its commit or its machine gets ``old_commit`` and ``old_machine``, those of
    the file it came from, so that each entry keeps saying where it was measured.
    """
    stamps = {"git_commit": old_commit, "machine": old_machine}

    def stamped(entry: dict) -> dict:
        return {**entry, **{k: v for k, v in stamps.items() if k not in entry and v is not None}}

    table = {name: {cache: stamped(entry) for cache, entry in states.items()}
             for name, states in (old or {}).get("notebooks", {}).items()}  # fmt: skip
    for run in new["notebooks"]:
        keys = ("seconds", "passed", "error", "git_commit", "machine")
        table.setdefault(run["notebook"], {})[new["cache"]] = {k: run[k] for k in keys if k in run}
    return {"notebooks": dict(sorted(table.items()))}


def expected_time(notebook: str, times_file: Path = TIMES_FILE) -> None:
    """Print the measured time of ``notebook`` (a notebook's first cell: nothing is returned, so it shows once)."""
    print(expected_time_line(notebook, times_file))


def expected_time_line(notebook: str, times_file: Path = TIMES_FILE) -> str:
    """The measured time of ``notebook`` (its file name, with or without ``.ipynb``), as one line."""
    name = notebook if notebook.endswith(".ipynb") else f"{notebook}.ipynb"
    line = f"{name}: not measured yet (python -m lgm_lite notebooks time)"
    if times_file.is_file():
        record = json.loads(times_file.read_text())
        entry = record["metrics"]["notebooks"].get(name, {})
        parts = [f"{entry[c]['seconds'] / 60:.1f} min from {name}" for c, name in CACHE_STATES.items() if c in entry]
        commits = sorted({str(entry[c].get("git_commit", record.get("git_commit")))[:8] for c in entry})
        machines = sorted({str(entry[c].get("machine", record.get("machine", "a 2-core machine"))) for c in entry})
        if parts:
            line = (f"Expected time at the default level: {' and '.join(parts)} (measured one notebook at a time "
                    f"on {' and '.join(machines)}, commit {', '.join(commits)}; "
                    "data/results/notebook_times.json).")  # fmt: skip
    return line
