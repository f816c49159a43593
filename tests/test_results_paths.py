"""Results paths are checked before the work and claimed for the run (issue 27, point 2).

* :func:`lgm_lite.provenance.check_results_path` refuses, with one line, a path no results file can be
  written to, and keeps the normal re-run (an existing results record) allowed.
* Every verb that takes ``--results`` refuses a bad one with exit 2 and one line before its work: the
  line names the results file even when the verb's other inputs are bad too, and nothing is trained,
  built or written.
* ``guide --command ... --results`` writes a results record.
* Two processes aimed at one results file: the second is refused with one line (naming the first's pid)
  and the first keeps its record; a killed run's claim does not block the next.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from lgm_lite.provenance import (
    ResultsPathError,
    check_results_path,
    claim_results,
    lock_path,
    read_results,
    release_results,
    results_record,
    write_results,
)
from tests.cli_helpers import run_main

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
CELL = "bisk_full_unet_static_state_k1_recon"
"""A cell of Table 7, for ``bisk grid --only``."""


def a_record(tmp_path, name="old.json", seed=0) -> Path:
    return write_results(tmp_path / name, results_record({"x": 1}, seed, 1.0, "earlier run"))


# -- check_results_path -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda d: d, "is a directory; expected a JSON file path"),
        (lambda d: f"{d}/", "is a directory"),
        (lambda d: f"{d}/sub/", "names a folder (it ends in a slash)"),
        (lambda d: "", "is empty"),
        (lambda d: (d / "afile").write_text("x") and d / "afile" / "r.json", "is a file, not a folder"),
        (lambda d: (d / "afile").write_text("x") and d / "afile" / "deeper" / "r.json", "is a file, not a folder"),
        (lambda d: (d / "notes.json").write_text('{"a": 1}') and d / "notes.json", "JSON but not a results record"),
        (lambda d: (d / "page.html").write_text("<html>") and d / "page.html", "it is not JSON"),
        (lambda d: f"{d}/a\0b.json", "NUL character"),
        (lambda d: d / ("x" * 300 + ".json"), "cannot be used"),
    ],
)
def test_check_results_path_refuses_what_cannot_take_a_results_file(tmp_path, make, needle):
    with pytest.raises(ResultsPathError, match=None) as info:
        check_results_path(make(tmp_path))
    message = str(info.value)
    assert needle in message and "\n" not in message and len(message) < 300, message


def test_check_results_path_refuses_a_device_file():
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null here")
    with pytest.raises(ResultsPathError, match="not a regular file"):
        check_results_path("/dev/null")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root may write any folder")
def test_check_results_path_refuses_a_folder_this_user_cannot_write(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(ResultsPathError, match="is not writable"):
            check_results_path(locked / "new" / "r.json")
    finally:
        locked.chmod(0o700)


def test_check_results_path_allows_a_new_file_an_empty_one_and_a_rerun(tmp_path):
    assert check_results_path(tmp_path / "new" / "deeper" / "r.json") == tmp_path / "new" / "deeper" / "r.json"
    assert not (tmp_path / "new").exists()  # checking makes nothing
    (tmp_path / "empty.json").write_text("")
    assert check_results_path(tmp_path / "empty.json").name == "empty.json"
    assert check_results_path(a_record(tmp_path)).name == "old.json"  # the normal re-run replaces it


def test_a_long_path_is_shortened_in_the_message(tmp_path):
    with pytest.raises(ResultsPathError) as info:
        check_results_path(tmp_path / ("y" * 5000))
    assert len(str(info.value)) < 300 and "characters)" in str(info.value)


# -- every verb: a bad --results is one line, exit 2, before the work -------------------------------------------
def verbs(bad: str, tmp: Path) -> list[list[str]]:
    """Every verb of these stages that takes --results, with the others of its inputs missing or bad too
    (a checkpoint, data or a file that does not exist), so that only a results check made first can name
    the results file. Each verb that writes a run folder or checkpoint points it at ``tmp/out``."""
    none = str(tmp / "nothing_here")
    out = str(tmp / "out")
    return [
        ["world", "bench", "--trials", "1", "--results", bad],
        ["masker", "train", "--model", "unet", "--train-on", "rows", "--data", none, "--out", out, "--results", bad],
        ["masker", "eval", "--checkpoint", none, "--data", none, "--results", bad],
        ["masker", "row-sides", "--checkpoint", none, "--data", none, "--results", bad],
        ["masker", "table1", "--data", none, "--out", out, "--results", bad],
        ["masker", "table3", "--data", none, "--out", out, "--results", bad],
        ["masker", "efficiency", "--data", none, "--out", out, "--results", bad],
        ["reader", "train", "--out", out, "--count", "1", "--results", bad],
        ["reader", "bench", "--masker", none, "--results", bad],
        ["reader", "refusals", "--file", none, "--results", bad],
        ["guide", "--task", "stacks", "--masker", none, "--results", bad],
        ["guide", "trials", "--task", "rows", "--spotq-row", none, "--results", bad],
        ["guide", "--command", "stack the red block on the blue block", "--masker", none, "--results", bad],
        ["guide", "run", "stack the red block on the blue block", "--masker", none, "--results", bad],
        ["bisk", "stats", "--data", none, "--results", bad],
        ["bisk", "train", "--model", "unet", "--k", "1", "--data", none, "--out", out, "--results", bad],
        ["bisk", "grid", "--only", CELL, "--data", none, "--out", out, "--results", bad],
        ["bisk", "probe", "--data", none, "--results", bad],
        ["notebooks", "time", "--only", "01", "--results", bad],
        ["envs", "check", "--trials", "1", "--results", bad],
    ]


@pytest.mark.parametrize("index", range(len(verbs("x", Path("x")))))
def test_a_directory_results_path_is_refused_first_with_one_line(index, tmp_path, capsys, monkeypatch):
    import lgm_lite.notebook_times
    import lgm_lite.world.bench

    def no_work(*args, **kwargs):
        raise AssertionError("the work started before --results was checked")

    monkeypatch.setattr(lgm_lite.world.bench, "run_bench", no_work)
    monkeypatch.setattr(lgm_lite.notebook_times, "time_notebooks", no_work)
    folder = tmp_path / "results_folder"
    folder.mkdir()
    argv = verbs(str(folder), tmp_path)[index]
    code, out, err = run_main(argv, capsys)
    assert code == 2 and len(err) == 1, err
    assert "results_folder" in err[0] and "is a directory; expected a JSON file path" in err[0], err
    assert not (tmp_path / "out").exists() and list(folder.iterdir()) == []  # nothing trained, built or written


@pytest.mark.parametrize("index", [0, 2, 10, 14])
def test_a_results_path_under_a_file_is_refused_with_one_line(index, tmp_path, capsys, monkeypatch):
    import lgm_lite.world.bench

    monkeypatch.setattr(lgm_lite.world.bench, "run_bench", lambda *a, **k: pytest.fail("the bench ran"))
    (tmp_path / "afile").write_text("x")
    argv = verbs(str(tmp_path / "afile" / "r.json"), tmp_path)[index]
    code, _, err = run_main(argv, capsys)
    assert code == 2 and len(err) == 1 and "is a file, not a folder" in err[0], err


def test_a_file_that_is_not_a_results_record_is_kept(tmp_path, capsys, monkeypatch):
    import lgm_lite.world.bench

    monkeypatch.setattr(lgm_lite.world.bench, "run_bench", lambda *a, **k: pytest.fail("the bench ran"))
    notes = tmp_path / "notes.json"
    notes.write_text('{"mine": true}')
    code, _, err = run_main(["world", "bench", "--results", str(notes)], capsys)
    assert code == 2 and len(err) == 1 and "would lose it" in err[0], err
    assert json.loads(notes.read_text()) == {"mine": True}


def test_a_grid_record_without_cells_is_refused_before_any_cell_trains(tmp_path, capsys):
    bad = write_results(tmp_path / "t7.json", results_record({"no": "cells"}, 0, 1.0, "x"))
    code, _, err = run_main(["bisk", "grid", "--only", CELL, "--out", str(tmp_path / "out"), "--results", str(bad)],
                            capsys)  # fmt: skip
    assert code == 2 and len(err) == 1 and "holds no grid cells" in err[0], err
    assert not (tmp_path / "out").exists()


def test_the_claims_of_a_verb_are_given_back_when_it_ends(tmp_path, capsys, monkeypatch):
    import lgm_lite.world.bench

    monkeypatch.setattr(lgm_lite.world.bench, "run_bench", lambda *a, **k: {"trials": 1})
    target = tmp_path / "bench.json"
    for seed in ("1", "2"):  # the second run in this process is a re-run, not a second writer
        code, out, err = run_main(["world", "bench", "--seed", seed, "--results", str(target)], capsys)
        assert code == 0, err
    assert read_results(target)["seed"] == 2
    holder = subprocess.run([sys.executable, "-c", CLAIM_AND_EXIT, str(target)], env=ENV, capture_output=True,
                            text=True, timeout=120)  # fmt: skip
    assert holder.returncode == 0, holder.stderr  # another process can claim it: nothing is left held here


# -- guide --command --results ----------------------------------------------------------------------------------
def test_guide_command_writes_its_results_record(tmp_path, capsys):
    results = tmp_path / "guide" / "commands.json"
    code, out, err = run_main(["guide", "--model", "reference", "--seed", "1001", "--json", "--no-progress",
                               "--command", "stack the brown block on the red block", "--results", str(results)],
                              capsys)  # fmt: skip
    assert code == 0, err
    record = read_results(results)
    metrics = record["metrics"]
    assert record["seed"] == 1001 and metrics["model"] == "reference" and metrics["commands_done"] == 1
    (report,) = metrics["commands"]
    assert report["command"] == "stack the brown block on the red block" and report["done"]
    assert report["understood"] == {"task": "stacks", "a": "brown", "b": "red"}
    assert metrics["checkpoints"]["spotq"].endswith("spotq_stack.safetensors")
    assert json.loads(out.strip().splitlines()[-1])["commands"] == metrics["commands"]  # the same run as printed


# -- two processes, one results file --------------------------------------------------------------------------
CLAIM_AND_EXIT = textwrap.dedent("""
    import sys
    from lgm_lite.provenance import claim_results
    claim_results(sys.argv[1])
""")

HOLD = textwrap.dedent("""
    import sys
    from lgm_lite.provenance import claim_results, results_record, write_results
    path = claim_results(sys.argv[1])
    print("claimed", flush=True)
    sys.stdin.readline()  # the work: until the test says it is done
    write_results(path, results_record({"by": "first"}, 1, 1.0))
    print("wrote", flush=True)
""")


def hold(path: Path) -> subprocess.Popen:
    """A real process that claims ``path``, works until told to stop, then writes its record."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], env=ENV, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout.readline().strip() == "claimed", proc.stderr.read()
    return proc


def test_a_second_run_on_a_claimed_results_file_is_refused_and_the_first_keeps_it(tmp_path, capsys, monkeypatch):
    import lgm_lite.world.bench

    monkeypatch.setattr(lgm_lite.world.bench, "run_bench", lambda *a, **k: pytest.fail("the second run worked"))
    target = tmp_path / "shared.json"
    first = hold(target)
    try:
        code, _, err = run_main(["world", "bench", "--seed", "2", "--results", str(target)], capsys)
        assert code == 2 and len(err) == 1, err
        assert f"is being written by another run (pid {first.pid}" in err[0] and "--results" in err[0], err
        cli = subprocess.run([sys.executable, "-m", "lgm_lite", "world", "bench", "--results", str(target)],
                             env=ENV, capture_output=True, text=True, timeout=300)  # fmt: skip
        lines = [line for line in cli.stderr.splitlines() if line.strip() and "pybullet build time" not in line]
        assert cli.returncode == 2 and len(lines) == 1 and f"pid {first.pid}" in lines[0], cli.stderr
    finally:
        stdout, stderr = first.communicate("done\n", timeout=120)
    assert first.returncode == 0 and "wrote" in stdout, stderr
    assert read_results(target)["metrics"] == {"by": "first"}


def _racer(path: str, index: int, barrier, outcomes, release) -> None:
    """One of several processes that all claim ``path`` at once; the winner writes once the others are done."""
    from lgm_lite.provenance import ResultsPathError, claim_results, results_record, write_results

    barrier.wait()
    try:
        claim_results(path)
    except ResultsPathError as exc:
        outcomes.put((index, os.getpid(), "refused", str(exc)))
        return
    outcomes.put((index, os.getpid(), "claimed", ""))
    release.wait(120)  # the run's work, while the others try
    write_results(path, results_record({"by": index}, index, 1.0))


def test_racing_processes_lose_no_result_silently(tmp_path):
    racers = 4
    path = str(tmp_path / "raced.json")
    context = multiprocessing.get_context("spawn")
    barrier, outcomes, release = context.Barrier(racers), context.Queue(), context.Event()
    procs = [context.Process(target=_racer, args=(path, i, barrier, outcomes, release)) for i in range(racers)]
    for proc in procs:
        proc.start()
    try:
        results = [outcomes.get(timeout=120) for _ in range(racers)]
    finally:
        release.set()
        for proc in procs:
            proc.join(120)
    winners = [r for r in results if r[2] == "claimed"]
    assert len(winners) == 1, results
    (winner, winner_pid, _, _), refused = winners[0], [r for r in results if r[2] == "refused"]
    for _, _, _, message in refused:  # each loser was told, in one line, who holds the file
        assert "\n" not in message and f"being written by another run (pid {winner_pid}" in message, message
    assert all(proc.exitcode == 0 for proc in procs)
    assert read_results(path)["metrics"] == {"by": winner}  # the one run that wrote is the one that holds it


def test_a_killed_runs_claim_does_not_block_the_next(tmp_path):
    target = tmp_path / "after_crash.json"
    first = hold(target)
    first.send_signal(signal.SIGKILL)
    first.wait(60)
    assert lock_path(target).exists()  # the lock file stays; its OS lock went with the process
    try:
        assert claim_results(target) == target
        write_results(target, results_record({"by": "second"}, 2, 1.0))
    finally:
        release_results(target)
    assert read_results(target)["metrics"] == {"by": "second"}


def test_write_results_refuses_a_file_another_run_has_claimed(tmp_path, monkeypatch):
    import lgm_lite.provenance

    monkeypatch.setattr(lgm_lite.provenance, "WRITE_WAIT", 0.2)
    target = tmp_path / "claimed.json"
    first = hold(target)
    try:
        with pytest.raises(ResultsPathError, match=f"being written by another run \\(pid {first.pid}"):
            write_results(target, results_record({"by": "intruder"}, 3, 1.0))
    finally:
        first.communicate("done\n", timeout=120)
    assert read_results(target)["metrics"] == {"by": "first"}


def test_reproduce_refuses_a_second_run_into_a_folder_being_written(tmp_path, capsys):
    first = hold(tmp_path / "reproduce.json")
    try:
        code, _, err = run_main(["reproduce", "--out", str(tmp_path), "--only", "tables"], capsys)
    finally:
        first.communicate("done\n", timeout=120)
    assert code == 2 and len(err) == 1, err
    assert "reproduce record" in err[0] and f"pid {first.pid}" in err[0] and "--out" in err[0], err


# -- bisk grid: calls side by side merge into one file (issue 29: the Bisk grid on a cluster) --------------------
def test_grid_calls_side_by_side_both_keep_their_cells(tmp_path, capsys, monkeypatch):
    """A grid call reads the file again under its lock when it ends: another call that wrote meanwhile keeps
    its cells (the plan's grid calls into one file need not wait for each other, lgm_lite/plan_graph.py)."""
    from dataclasses import asdict

    from lgm_lite.bisk import training

    target = tmp_path / "t7.json"
    other = "bisk_full_unet_static_image_k1_recon"
    base = ["--steps", "1", "--jobs", "1", "--results", str(target), "--json", "--no-progress"]

    def fake_cell(run, out_dir, steps, minutes, seed, threads, configs, directory):
        if run.name == CELL:  # while this cell "trains", a second call runs its cell and writes the file
            assert run_main(["bisk", "grid", "--only", other, "--out", str(tmp_path / "b"), *base], capsys)[0] == 0
        return {**asdict(run), "name": run.name, "seed": seed, "threads": threads, "steps": steps,
                "dev_block_accuracy": 0.5, "dev_ies": 1.0, "test": {"block_accuracy": 0.5, "ies": 1.0}}

    monkeypatch.setattr(training, "run_cell", fake_cell)
    code, _, err = run_main(["bisk", "grid", "--only", CELL, "--out", str(tmp_path / "a"), *base], capsys)
    assert code == 0, err
    assert [c["name"] for c in read_results(target)["metrics"]["cells"]] == [CELL, other]


def test_a_merge_that_cannot_take_the_lock_keeps_its_record_beside_the_file(tmp_path, monkeypatch):
    from lgm_lite import provenance

    monkeypatch.setattr(provenance, "MERGE_WAIT", 0.5)
    target = tmp_path / "shared.json"
    first = hold(target)
    try:
        with pytest.raises(ResultsPathError, match=r"being written by another run .*; this run's record is kept as"):
            provenance.merge_results(target, lambda old: results_record({"cells": [], "old": old}, 0, 1.0, "mine"))
    finally:
        first.communicate("done\n", timeout=120)
    (aside,) = tmp_path.glob("shared.unmerged-*.json")
    assert read_results(aside)["command"] == "mine" and read_results(target)["metrics"] == {"by": "first"}


def test_the_holder_is_read_once_its_stamp_is_written(tmp_path):
    """A loser can look at the lock between the winner taking it and stamping it: the file still empty, or still
    naming the run that held it before. The holder is read again until the stamp names a live process."""
    import threading

    from lgm_lite.provenance import _holder

    lock = tmp_path / "x.json.lock"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    for before in ("", json.dumps({"pid": int(dead.stdout), "command": "an old run"})):
        lock.write_text(before)
        stamp = json.dumps({"pid": os.getpid(), "command": "the winner"})
        writer = threading.Timer(0.1, lambda s=stamp: lock.write_text(s))
        writer.start()
        assert _holder(lock) == f"pid {os.getpid()}: the winner"
        writer.join()
    lock.write_text("")
    assert _holder(lock, wait=0.05) == "pid unknown"
