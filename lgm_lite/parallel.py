"""Independent pieces of work side by side: in this process, in a local process pool, or on Ray (issue 29).

Much of a reproduction is embarrassingly parallel: Table 2 is 600 independent guided trials (§5.1), and each
trial depends only on its scene seed and the checkpoints. Such work is a list of *tasks*, each a picklable,
module-level function applied to a picklable item. :func:`run_tasks` runs them and returns their results in
the items' order whichever backend ran them, so a results file does not depend on the backend; only its
provenance does: the node that ran each task (:func:`node_name`).

The backend (:class:`Backend`, :func:`backend`):

* ``jobs`` 1 and no Ray: one task after another in this process, the default and exactly the behaviour before
  this module;
* ``jobs`` > 1: a pool of ``jobs`` spawned local processes;
* Ray, the distributed engine, picked by ``--ray ADDRESS`` or the environment variable :data:`RAY_ENV`:
  ``local`` starts a Ray on this machine with ``jobs × threads`` CPUs; ``auto`` joins the cluster that
  ``ray start`` made on this machine; any other value is a cluster's address (``ray://host:10001`` or
  ``host:6379``). Each task declares the CPUs it needs (``threads``), so that Ray never packs more of them on
  a node than it has cores. docs/cluster.md says how to run a cluster.
* Ray Tune, for work that is a sweep (the Bisk grid's cells and recipes, ``bisk grid --tune``): each item is a
  trial of a grid search, declaring its ``threads`` CPUs, at most ``jobs`` at a time; Tune keeps its own records
  of the experiment under the folder :attr:`Backend.tune`, and the results come back as on any backend, so the
  results file does not change.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import redirect_stdout
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

from tqdm.auto import tqdm

RAY_ENV = "LGM_RAY_ADDRESS"
"""The environment variable that picks Ray when ``--ray`` is not given (``local``, ``auto`` or an address)."""
RAY_LOCAL = "local"
"""``--ray local``: start a Ray on this machine."""
_TUNE_ENV = {"RAY_CHDIR_TO_TRIAL_DIR": "0"}
"""A Tune trial stays in the working folder, so a task's relative paths mean what they mean elsewhere."""


class ParallelError(RuntimeError):
    """A backend that cannot be used: Ray not installed, or no cluster at the address given."""


@dataclass(frozen=True)
class Backend:
    """Where tasks run: ``jobs`` at a time with ``threads`` torch threads each, on Ray at ``ray`` if given; with
    ``tune`` (a folder for Tune's records), as the trials of a Ray Tune grid search on that Ray."""

    jobs: int = 1
    threads: int = 1
    ray: str | None = None
    tune: str | None = None

    def __post_init__(self) -> None:
        for name in ("jobs", "threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ParallelError(f"{name}={value!r}; expected a positive integer")
        if self.ray is not None and not str(self.ray).strip():
            raise ParallelError("--ray ''; expected local, auto or a Ray cluster address")
        if self.tune is not None and self.ray is None:
            raise ParallelError("Ray Tune without a Ray; expected --ray ADDRESS (backend() picks local)")

    @property
    def serial(self) -> bool:
        """True for the default: every task in this process, one after another."""
        return self.ray is None and self.jobs == 1

    def describe(self) -> str:
        """The backend in words, for provenance: ``serial``, ``pool of 2 processes`` or ``ray (local)``."""
        if self.tune is not None:
            return f"ray tune ({self.ray}), {self.threads} CPU(s) per trial, at most {self.jobs} at a time"
        if self.ray is not None:
            return f"ray ({self.ray}), {self.threads} CPU(s) per task"
        return "serial" if self.jobs == 1 else f"pool of {self.jobs} processes, {self.threads} thread(s) each"


def backend(jobs: int = 1, threads: int = 1, ray: str | None = None, tune: str | None = None) -> Backend:
    """The :class:`Backend` of a command line: Ray at ``ray``, else at :data:`RAY_ENV` if set, else local (with
    ``tune``, a local Ray: Tune needs one)."""
    address = ray if ray is not None else (os.environ.get(RAY_ENV) or None)
    if tune is not None and address is None:
        address = RAY_LOCAL
    return Backend(jobs=jobs, threads=threads, ray=address, tune=tune)


def ray_help(what: str, cpus: str = "--jobs CPUs") -> str:
    """The help of a verb's ``--ray ADDRESS`` option, which runs ``what`` as Ray tasks (one wording for all)."""
    return (f"run {what} as Ray tasks: local (a Ray on this machine, {cpus}), auto (the cluster `ray start` "
            f"joined) or a cluster address; default: ${RAY_ENV}, else no Ray (lgm_lite/parallel.py, docs/cluster.md)")


def node_name() -> str:
    """The machine a task runs on: its host name, with its Ray node id when it runs on Ray."""
    host = socket.gethostname()
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        return f"{host} (ray node {ray.get_runtime_context().get_node_id()[:12]})"
    return host


def run_tasks(fn: Callable[[Any], Any], items: Sequence[Any], where: Backend, progress: bool = True,
              desc: str = "tasks", on_result: Callable[[int, Any, str], None] | None = None,
              ) -> list[tuple[Any, str]]:  # fmt: skip
    """``fn(item)`` for every item on ``where``, as ``(result, node)`` pairs in the items' order.

    ``on_result(index, result, node)`` is called for each item in the items' order, as soon as its task and every
    task before it are done, whichever finished first: a caller that saves as it goes (a table that checkpoints
    its finished runs) sees the same sequence on every backend.
    """
    bar = tqdm(total=len(items), desc=desc, unit="task", disable=not progress, file=sys.stderr)
    ordered = _InOrder(len(items), on_result)
    try:
        if where.tune is not None:
            _on_tune(fn, items, where, bar, ordered)
        elif where.ray is not None:
            _on_ray(fn, items, where, bar, ordered)
        elif where.jobs > 1:
            _in_pool(fn, items, where, bar, ordered)
        else:
            for i, item in enumerate(items):
                ordered.done(i, _run_one(fn, item))
                bar.update()
        return ordered.results
    finally:
        bar.close()


class _InOrder:
    """Results as tasks finish, handed to ``on_result`` in the items' order (the longest finished prefix)."""

    def __init__(self, count: int, on_result: Callable[[int, Any, str], None] | None) -> None:
        self.results: list[Any] = [None] * count
        self._finished = [False] * count
        self._next = 0
        self._on_result = on_result

    def done(self, index: int, pair: tuple[Any, str]) -> None:
        self.results[index], self._finished[index] = pair, True
        while self._next < len(self.results) and self._finished[self._next]:
            if self._on_result is not None:
                self._on_result(self._next, *self.results[self._next])
            self._next += 1


def _run_one(fn: Callable[[Any], Any], item: Any) -> tuple[Any, str]:
    return fn(item), node_name()


def _in_pool(fn: Callable[[Any], Any], items: Sequence[Any], where: Backend, bar, ordered: _InOrder) -> None:
    with ProcessPoolExecutor(max_workers=where.jobs, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_run_one, fn, item): i for i, item in enumerate(items)}
        for future in as_completed(futures):
            ordered.done(futures[future], future.result())
            bar.update()


def _on_ray(fn: Callable[[Any], Any], items: Sequence[Any], where: Backend, bar, ordered: _InOrder) -> None:
    ray = ray_session(where)
    remote = ray.remote(num_cpus=where.threads)(_run_one)
    pending = {remote.remote(fn, item): i for i, item in enumerate(items)}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            ordered.done(pending.pop(ref), ray.get(ref))
            bar.update()


def _tune_trial(config: dict, fn: Callable[[Any], Any], items: Sequence[Any]) -> None:
    """One Ray Tune trial: ``fn`` on the item the grid search gave it, reported to Tune with its node (JSON)."""
    from ray import tune

    result, node = _run_one(fn, items[config["item"]])
    metrics = {k: v for k, v in result.items() if isinstance(v, (int, float))} if isinstance(result, dict) else {}
    tune.report({**metrics, "result_json": json.dumps(result), "node": node})


def _on_tune(fn: Callable[[Any], Any], items: Sequence[Any], where: Backend, bar, ordered: _InOrder) -> None:
    """The items as the trials of a Ray Tune grid search (their results must be JSON: Tune logs them)."""
    ray_session(where)
    from ray import tune

    trainable = tune.with_resources(tune.with_parameters(_tune_trial, fn=fn, items=list(items)),
                                    {"cpu": where.threads})  # fmt: skip
    tuner = tune.Tuner(trainable, param_space={"item": tune.grid_search(list(range(len(items))))},
                       tune_config=tune.TuneConfig(max_concurrent_trials=where.jobs),
                       run_config=tune.RunConfig(name=f"lgm_{time.strftime('%Y%m%d-%H%M%S')}_{os.getpid()}",
                                                 storage_path=os.path.abspath(where.tune), verbose=0))  # fmt: skip
    with redirect_stdout(sys.stderr):  # Tune's tables would break a verb's --json on stdout
        grid = tuner.fit()
    for result in grid:
        if result.error is not None:
            first = (str(result.error).strip().splitlines() or [type(result.error).__name__])[-1]
            raise ParallelError(f"a Ray Tune trial failed ({result.path}): {first}")
        ordered.done(result.config["item"], (json.loads(result.metrics["result_json"]), result.metrics["node"]))
        bar.update()


def ray_session(where: Backend):
    """The ``ray`` module, connected as ``where`` says (once per process; a connection already made is kept)."""
    try:
        import ray
    except ImportError:
        raise ParallelError("--ray needs Ray; expected it installed (pip install -r requirements.txt)") from None
    if ray.is_initialized():
        return ray
    try:
        if where.ray == RAY_LOCAL:
            # Ray starts its workers at nice 15 unless told: they would lose the cores to any other process,
            # and a run's time would depend on what else the machine does (a pool's processes are not niced)
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(num_cpus=where.jobs * where.threads, include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": {"OMP_NUM_THREADS": str(where.threads), **_TUNE_ENV}})  # fmt: skip
        else:
            ray.init(address=where.ray, log_to_driver=False, runtime_env={"env_vars": dict(_TUNE_ENV)})
    except ConnectionError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ParallelError(f"no Ray cluster at --ray {where.ray!r} ({first}); expected local, auto (after "
                            "`ray start --head`) or a running cluster's address") from None  # fmt: skip
    return ray
