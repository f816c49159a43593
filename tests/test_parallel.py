"""Independent tasks side by side (lgm_lite/parallel.py, issue 29): the backends, their errors, and guided trials
on a local Ray giving the results of one process."""

from __future__ import annotations

import json
import socket
import sys
import time

import pytest

from lgm_lite.parallel import RAY_ENV, Backend, ParallelError, backend, ray_session, run_tasks
from tests.cli_helpers import run_main


def test_a_backend_is_serial_by_default_and_ray_is_picked_by_option_or_environment(monkeypatch):
    monkeypatch.delenv(RAY_ENV, raising=False)
    assert backend().serial and backend().describe() == "serial"
    assert backend(jobs=2).describe() == "pool of 2 processes, 1 thread(s) each" and not backend(jobs=2).serial
    monkeypatch.setenv(RAY_ENV, "auto")
    assert backend().ray == "auto" and not backend().serial
    assert backend(ray="local").ray == "local"  # the option wins over the environment
    monkeypatch.delenv(RAY_ENV)
    tuned = backend(jobs=2, tune="runs/tune")  # Tune needs a Ray: a local one unless one is named
    assert (tuned.ray, tuned.tune) == ("local", "runs/tune") and tuned.describe().startswith("ray tune (local)")


@pytest.mark.parametrize("bad, match", [(dict(jobs=0), "jobs=0; expected a positive integer"),
                                        (dict(threads=True), "threads=True"),
                                        (dict(ray=" "), "expected local, auto or a Ray cluster address"),
                                        (dict(tune="runs/tune"), "Ray Tune without a Ray; expected")])  # fmt: skip
def test_a_bad_backend_is_one_line(bad, match):
    with pytest.raises(ParallelError, match=match) as info:
        Backend(**bad)
    assert "\n" not in str(info.value)


def test_without_ray_installed_ray_is_refused_in_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(ParallelError, match="--ray needs Ray; expected it installed"):
        ray_session(Backend(ray="local"))


@pytest.mark.parametrize("jobs", [1, 2])
def test_tasks_come_back_in_order_with_the_node_that_ran_them(jobs):
    out = run_tasks(abs, [-3, 1, -2, 5, -4], Backend(jobs=jobs), progress=False)
    assert [result for result, _ in out] == [3, 1, 2, 5, 4]
    assert {node for _, node in out} == {socket.gethostname()}


def test_results_reach_on_result_in_order_whichever_task_finishes_first():
    seen = []
    out = run_tasks(abs, [-3, 1, -2], Backend(jobs=2), progress=False,
                    on_result=lambda i, result, node: seen.append((i, result)))  # fmt: skip
    assert seen == [(0, 3), (1, 1), (2, 2)] and [r for r, _ in out] == [3, 1, 2]


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray of 2 CPUs for this module's Ray tests (``ray_session`` keeps a connection made), shut down
    after them: each verb's ``--ray local`` joins it."""
    ray = pytest.importorskip("ray", reason="Ray is in requirements.txt; pip install -r requirements.txt")
    ray_session(Backend(jobs=2, ray="local"))
    yield ray
    ray.shutdown()


def _without(record: dict, keys: tuple[str, ...]) -> dict:
    return {k: v for k, v in record.items() if k not in keys}


def test_guided_trials_on_a_local_ray_equal_those_of_one_process(local_ray, tmp_path, capsys):
    common = ["guide", "--task", "rows", "--model", "transformer", "--trials", "2", "--seed", "5", "--json",
              "--no-progress"]  # fmt: skip
    assert run_main([*common, "--results", str(tmp_path / "one.json")], capsys)[0] == 0
    code, _, err = run_main([*common, "--ray", "local", "--jobs", "2", "--results", str(tmp_path / "ray.json")],
                            capsys)  # fmt: skip
    assert code == 0, err
    one, on_ray = (json.loads((tmp_path / f"{name}.json").read_text()) for name in ("one", "ray"))
    timing = ("seconds_per_action",)
    assert _without(one["metrics"], timing) == _without(on_ray["metrics"], timing)
    assert on_ray["backend"].startswith("ray (local)") and "backend" not in one
    assert on_ray["tasks"] == [{"seeds": [5, 6], "node": on_ray["tasks"][0]["node"]}]
    assert "ray node" in on_ray["tasks"][0]["node"]


TIMES = ("seconds", "train_seconds", "trained_seconds", "ms_per_example", "table_minutes", "node")
"""What may differ between two backends' runs of one table: wall times and the node."""


def _table_runs(record: dict) -> list[dict]:
    """A masker table's runs without their wall times and nodes (ms per example sits in each test split)."""
    runs = []
    for run in record["metrics"]["runs"]:
        test = {task: _without(m, TIMES) for task, m in run["test"].items()}
        runs.append({**_without(run, TIMES + ("history", "checkpoint")), "test": test,
                     "history": [_without(h, TIMES) for h in run.get("history", [])]})  # fmt: skip
    return runs


def test_a_table1_run_on_a_local_ray_equals_the_process_pools(local_ray, oracle_commands, tmp_path, capsys):
    """``masker table1 --ray local``: the same runs as the local pool (one thread each), each naming its node."""
    common = ["masker", "table1", "--data", str(oracle_commands), "--steps", "2", "--only", "unet_stacks",
              "transformer_stacks", "--jobs", "2", "--json", "--no-progress"]  # fmt: skip
    for name, extra in (("pool", []), ("ray", ["--ray", "local"])):
        code, _, err = run_main([*common, *extra, "--out", str(tmp_path / name), "--results",
                                 str(tmp_path / f"{name}.json")], capsys)  # fmt: skip
        assert code == 0, err
    pool, on_ray = (json.loads((tmp_path / f"{name}.json").read_text()) for name in ("pool", "ray"))
    assert _table_runs(pool) == _table_runs(on_ray) and len(_table_runs(pool)) == 2
    assert [_without(c, TIMES) for c in pool["metrics"]["cells"]] == \
        [_without(c, TIMES) for c in on_ray["metrics"]["cells"]]  # fmt: skip
    assert on_ray["backend"].startswith("ray (local)") and pool["backend"].startswith("pool of 2")
    assert all("ray node" in r["node"] for r in on_ray["metrics"]["runs"])
    assert all(r["node"] == socket.gethostname() for r in pool["metrics"]["runs"])


@pytest.mark.bisk_data  # skips without the data, fails instead under LGM_REQUIRE_BISK=1 (tests/bisk_data.py)
def test_a_bisk_cell_on_a_local_ray_and_as_a_tune_trial_equals_the_one_in_this_process(local_ray, tmp_path, capsys):
    """``bisk grid --ray local`` and ``bisk grid --tune``: a cell of Table 7 at a tiny size, the row of the serial
    run but for its node; Tune keeps its records of the trial under OUT/tune."""
    cell = "bisk_full_unet_static_state_k1_recon"
    common = ["bisk", "grid", "--only", cell, "--configs", "1", "--steps", "2", "--jobs", "1", "--threads", "1",
              "--json", "--no-progress"]  # fmt: skip
    for name, extra in (("one", []), ("ray", ["--ray", "local"]), ("tune", ["--tune"])):
        code, _, err = run_main([*common, *extra, "--out", str(tmp_path / name), "--results",
                                 str(tmp_path / f"{name}.json")], capsys)  # fmt: skip
        assert code == 0, err
    records = {n: json.loads((tmp_path / f"{n}.json").read_text()) for n in ("one", "ray", "tune")}
    one = records["one"]["metrics"]["cells"][0]
    moved = TIMES + ("checkpoint", "dev_history")
    for name in ("ray", "tune"):
        (other,) = records[name]["metrics"]["cells"]
        assert _without(one, moved + ("test",)) == _without(other, moved + ("test",)), name
        assert _without(one["test"], TIMES) == _without(other["test"], TIMES) and one["test"]["examples"] > 0
        assert [_without(h, TIMES) for h in one["dev_history"]] == [_without(h, TIMES) for h in other["dev_history"]]
        assert "ray node" in other["node"] and "node" not in one
    assert records["tune"]["backend"].startswith("ray tune (local)")
    assert list((tmp_path / "tune" / "tune").glob("lgm_*/*/result.json")), "Tune kept no record of the trial"


def test_tasks_as_tune_trials_come_back_in_order(local_ray, tmp_path):
    seen = []
    out = run_tasks(abs, [-3, 1, -2], Backend(jobs=2, ray="local", tune=str(tmp_path)), progress=False,
                    on_result=lambda i, result, node: seen.append((i, result)))  # fmt: skip
    assert seen == [(0, 3), (1, 1), (2, 2)] and all("ray node" in node for _, node in out)


def test_a_grid_over_several_recipes_runs_the_cells_of_each(capsys):
    """``--recipe paper lgm``: the cells of both grids (here the refusal of an unknown cell lists them)."""
    code, _, err = run_main(["bisk", "grid", "--recipe", "paper", "lgm", "--only", "no_such_cell", "--json"], capsys)
    (line,) = err
    assert code == 2 and "of bisk_full_unet_static_state_k1_recon, " in line  # the paper grid's first cell ...
    assert line.endswith(", bisk_full_transformer_contextual_image_k2_norecon_lgm")  # ... to the lgm grid's last


def test_a_plan_on_a_local_ray_starts_each_step_after_its_needs_and_skips_after_a_failure(local_ray, tmp_path):
    """``reproduce --ray``: the steps as Ray tasks (lgm_lite/plan_graph.py), one CPU each here so that two run at
    once; a step starts once its needs are done, and one after a failed step is skipped, not run."""
    from lgm_lite.parallel import Backend
    from lgm_lite.plan_graph import SKIPPED, run_on_ray
    from lgm_lite.reproduce import Step

    ok, bad = ("reproduce", "--help"), ("reproduce", "--only", "nope", "--dry-run")
    steps = [Step("world", "a", ok, 1.0), Step("world", "c", ok, 1.0), Step("world", "b", ok, 1.0, ("a",)),
             Step("world", "d", ok, 1.0, ("b", "c")), Step("world", "e", bad, 1.0), Step("world", "f", ok, 1.0, ("e",))]
    done = {r["name"]: r for r in run_on_ray(steps, tmp_path, Backend(jobs=2, ray="local"), log=lambda _: None,
                                            cpus=1)}  # fmt: skip
    assert [done[n]["returncode"] for n in "acbdef"] == [0, 0, 0, 0, 2, SKIPPED]
    for name, needs in (("b", "a"), ("d", "bc")):
        for need in needs:
            assert done[name]["started"] >= done[need]["started"] + done[need]["wall_seconds"] - 0.1, (name, need)
    assert all("ray node" in r["node"] for r in done.values())


def test_the_backend_benchmark_alternates_the_backends_and_compares_their_trials(monkeypatch):
    """``guide backends`` (lgm_lite/guide/backend_bench.py): each cell on both backends, the first alternating by
    cell, times summed per backend, and a cell whose trials differ between them flagged (the trials themselves are
    stood in for: the real ones are the guided-trials test above)."""
    from lgm_lite.guide import backend_bench

    calls = []

    def fake(spec, trials, seed, where, progress=True):
        calls.append((spec.task, "ray" if where.ray else "pool"))
        time.sleep(0.3 if where.ray else 0.6)  # long enough that the totals' rounding to 0.1 s hardly moves the ratio
        differs = spec.task == "rows" and where.ray is not None
        return {"task_success": 1.0, "trials": trials, "seconds_per_action": len(calls),
                "per_trial": [seed + differs]}, {}  # fmt: skip

    monkeypatch.setattr(backend_bench, "evaluate_guided_tasks", fake)
    out = backend_bench.backend_benchmark(3, seed=5, jobs=2, cells=[("stacks", "unet"), ("rows", "unet")],
                                          progress=False)  # fmt: skip
    assert calls == [("stacks", "pool"), ("stacks", "ray"), ("rows", "ray"), ("rows", "pool")]
    assert [c["first"] for c in out["cells"]] == ["pool", "ray"]
    assert [c["same_results"] for c in out["cells"]] == [True, False] and not out["all_same_results"]
    assert out["pool_seconds"] == pytest.approx(sum(c["seconds"]["pool"] for c in out["cells"]), abs=0.1)
    assert out["ray_over_pool"] == pytest.approx(out["ray_seconds"] / out["pool_seconds"], abs=0.05)
    assert out["ray_over_pool"] == pytest.approx(0.5, abs=0.1)
