"""Independent tasks side by side (lgm_lite/parallel.py, issue 29): the backends, their errors, and guided trials
on a local Ray giving the results of one process."""

from __future__ import annotations

import json
import socket
import sys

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


@pytest.mark.parametrize("bad, match", [(dict(jobs=0), "jobs=0; expected a positive integer"),
                                        (dict(threads=True), "threads=True"),
                                        (dict(ray=" "), "expected local, auto or a Ray cluster address")])  # fmt: skip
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


def test_guided_trials_on_a_local_ray_equal_those_of_one_process(tmp_path, capsys):
    ray = pytest.importorskip("ray", reason="Ray is in requirements.txt; pip install -r requirements.txt")
    common = ["guide", "--task", "rows", "--model", "transformer", "--trials", "2", "--seed", "5", "--json",
              "--no-progress"]  # fmt: skip
    assert run_main([*common, "--results", str(tmp_path / "one.json")], capsys)[0] == 0
    try:
        code, _, err = run_main([*common, "--ray", "local", "--jobs", "2", "--results", str(tmp_path / "ray.json")],
                                capsys)  # fmt: skip
    finally:
        ray.shutdown()
    assert code == 0, err
    one, on_ray = (json.loads((tmp_path / f"{name}.json").read_text()) for name in ("one", "ray"))
    timing = ("seconds_per_action",)
    assert {k: v for k, v in one["metrics"].items() if k not in timing} == \
        {k: v for k, v in on_ray["metrics"].items() if k not in timing}  # fmt: skip
    assert on_ray["backend"].startswith("ray (local)") and "backend" not in one
    assert on_ray["tasks"] == [{"seeds": [5, 6], "node": on_ray["tasks"][0]["node"]}]
    assert "ray node" in on_ray["tasks"][0]["node"]
