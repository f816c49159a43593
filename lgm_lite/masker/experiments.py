"""The masker's experiments: Table 1 (train on one task or both, §5.1) and Table 3 (unseen colour pairs, §4.3).

Each table is a list of training runs and the evaluations that read them:

* **Table 1**: UNet and TFMR, each trained on rows, on stacks and on both;
  the row models are tested on the rows test split, the stack models on the
  stacks test split, and the both-task models on each.
* **Data efficiency** (lgm_lite's addition, after §5.1's claim that the Transformer
  learns from few examples): UNet and TFMR trained on both tasks with a share of the
  train split's recorded pairs (5% to 100%), several seeds each, tested as Table 1's
  both-task models are (:func:`efficiency_runs`, :func:`efficiency_cells`).
* **Table 3**: TFMR trained on every compositional fold's ``unseen{k}_train``
  and on its random control ``random{k}_train`` (same size, all colour pairs
  seen), tested on the matching test split; block accuracy and IES are
  averaged over the folds, per task.

Runs are independent, so :func:`run_table` can train two at a time (one
thread each), which on a 2-core machine finishes a table in about half the
wall time. Every run trains for a fixed number of steps (a minutes cap
guards the budget), so the same seed repeats the same table; the per-run
wall time is recorded beside the metrics.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from lgm_lite.commands.splits import NUM_FOLDS
from lgm_lite.masker.train import MaskerConfig
from lgm_lite.provenance import usable_cores

TASKS = ("rows", "stacks")
TRAIN_ON = ("rows", "stacks", "both")


def tasks_of(train_on: str) -> list[str]:
    """The tasks a ``--train-on`` value names."""
    if train_on not in TRAIN_ON:
        raise ValueError(f"unknown --train-on {train_on!r}; expected one of {', '.join(TRAIN_ON)}")
    return list(TASKS) if train_on == "both" else [train_on]


def dataset_task(folder: str | Path) -> str | None:
    """The task of a `commands build` folder (from its manifest), or None when ``folder`` is not one."""
    from lgm_lite.commands.build import MANIFEST

    manifest = Path(folder) / MANIFEST
    return json.loads(manifest.read_text())["metrics"]["task"] if manifest.is_file() else None


def dataset_domain(folder: str | Path) -> str:
    """The camera a `commands build` folder was recorded with (from its manifest): ``"sim"`` or the shifted
    camera's label; ``"sim"`` for a build from before the shifted camera."""
    from lgm_lite.commands.build import MANIFEST

    return json.loads((Path(folder) / MANIFEST).read_text())["metrics"].get("domain", "sim")


def dataset_folders(data: str | Path | None, tasks: list[str], progress: bool = True) -> dict[str, Path]:
    """The dataset folder of each task.

    ``data`` is a folder holding one `commands build` per task (``DIR/rows``,
    ``DIR/stacks``), or a single build (its task must be the only one asked
    for). ``None`` uses the cached default builds, building them first if needed.
    """
    from lgm_lite.commands.build import MANIFEST, ensure_dataset
    from lgm_lite.commands.storage import DatasetError

    if data is None:
        return {t: ensure_dataset(t, progress=progress) for t in tasks}
    root = Path(data)
    task = dataset_task(root)
    if task is not None:
        if tasks != [task]:
            raise DatasetError(f"{root} is a {task} dataset; expected a folder holding {' and '.join(tasks)}")
        return {task: root}
    folders = {t: root / t for t in tasks}
    for task, folder in folders.items():
        if not (folder / MANIFEST).is_file():
            raise DatasetError(f"{folder} is not a `commands build` folder; expected {root}/{task} for {task}")
    return folders


def describe_data(folders: dict[str, Path]) -> dict[str, dict]:
    """Each dataset's folder and the `commands build` command that regenerates it byte for byte."""
    out = {}
    for task, folder in folders.items():
        build = json.loads((Path(folder) / "build.json").read_text())
        out[task] = {"folder": str(folder), "command": build["metrics"].get("command"),
                     "source": build["metrics"].get("source"), "seed": build["metrics"].get("seed")}  # fmt: skip
    return out


@dataclass
class Run:
    """One training run and the test splits it is evaluated on."""

    name: str
    model: str
    tasks: list[str]
    train_split: str = "train"
    dev_split: str = "dev"
    test_split: str = "test"
    config: MaskerConfig = field(default_factory=MaskerConfig)


def table1_runs(steps: int, minutes: float, seed: int = 0) -> list[Run]:
    """Table 1's six trainings: UNet and TFMR on both tasks (first: they are the shipped models), rows, stacks."""
    runs = []
    for train_on in ("both", "rows", "stacks"):
        for model in ("unet", "transformer"):
            cfg = MaskerConfig(model=model, seed=seed, minutes=minutes, max_steps=steps, epochs=1000, threads=1)
            runs.append(Run(f"{model}_{train_on}", model, tasks_of(train_on), config=cfg))
    return runs


EFFICIENCY_FRACTIONS = (0.05, 0.1, 0.25, 0.5, 1.0)
"""The shares of the training pairs on the data-efficiency curve."""
EFFICIENCY_SEEDS = (0, 1, 2)


def efficiency_runs(steps: int, minutes: float, fractions=EFFICIENCY_FRACTIONS, seeds=EFFICIENCY_SEEDS) -> list[Run]:
    """The data-efficiency curve's trainings: each model, share of the pairs and seed, on both tasks.

    Every run takes the same number of steps, so a smaller share is seen more often, not for less time:
    the curve asks how much a model learns from fewer recorded pairs, not from less compute.
    """
    runs = []
    for fraction in fractions:
        for seed in seeds:
            for model in ("unet", "transformer"):
                cfg = MaskerConfig(model=model, seed=seed, minutes=minutes, max_steps=steps, epochs=1000, threads=1,
                                   train_fraction=fraction)  # fmt: skip
                runs.append(Run(f"{model}_both_{round(fraction * 100):g}pct_seed{seed}", model, list(TASKS),
                                config=cfg))  # fmt: skip
    return runs


def efficiency_cells(results: list[dict]) -> list[dict]:
    """Per model, share and test task: the mean and standard deviation over seeds of block accuracy and IES."""
    cells = []
    for model in ("unet", "transformer"):
        for fraction in sorted({r["config"]["train_fraction"] for r in results}):
            rs = [r for r in results if r["model"] == model and r["config"]["train_fraction"] == fraction]
            if not rs:  # ``--only`` left this model out at this share
                continue
            for test in TASKS:
                acc = [r["test"][test]["block_accuracy"] for r in rs]
                ies = [r["test"][test]["ies"] for r in rs]
                cells.append({"model": model, "fraction": fraction, "test": test, "seeds": [r["config"]["seed"]
                              for r in rs], "pairs": [r["train_pairs"] for r in rs][0],
                              "block_accuracy": float(np.mean(acc)), "block_accuracy_std": float(np.std(acc)),
                              "ies": float(np.mean(ies)), "ies_std": float(np.std(ies)),
                              "block_accuracy_per_seed": acc, "ies_per_seed": ies})  # fmt: skip
    return cells


def table3_runs(steps: int, minutes: float, seed: int = 0, folds: int = NUM_FOLDS) -> list[Run]:
    """Table 3's trainings: TFMR on every fold's unseen split and its random control, per task."""
    runs = []
    for task in TASKS:
        for k in range(folds):
            for design in ("unseen", "random"):
                cfg = MaskerConfig(model="transformer", seed=seed, minutes=minutes, max_steps=steps, epochs=1000,
                                   threads=1)  # fmt: skip
                runs.append(Run(f"transformer_{task}_{design}{k}", "transformer", [task], f"{design}{k}_train",
                                f"{design}{k}_dev", f"{design}{k}_test", cfg))  # fmt: skip
    return runs


def execute(run: Run, folders: dict[str, Path], out_dir: Path) -> dict:
    """Train ``run``, then evaluate its best checkpoint on each of its tasks' test split."""
    import torch

    from lgm_lite.commands.dataset import load_split
    from lgm_lite.masker.model import load_masker
    from lgm_lite.masker.train import evaluate_masker, train_masker

    torch.set_num_threads(run.config.threads)
    path = out_dir / run.name
    start = time.perf_counter()
    summary = train_masker([folders[t] for t in run.tasks], path, run.config, run.train_split, run.dev_split,
                           progress=False)  # fmt: skip
    masker, card = load_masker(path)
    tests = {t: evaluate_masker(masker, load_split(folders[t], run.test_split, augment=False)) for t in run.tasks}
    pairs = {t: load_split(folders[t], run.train_split, augment=False).subset(run.config.train_fraction,
                                                                           run.config.seed).base_size
             for t in run.tasks}  # fmt: skip
    return {
        "name": run.name, "model": run.model, "train_on": run.tasks, "train_split": run.train_split,
        "test_split": run.test_split, "train_pairs": pairs, "steps": summary["steps"],
        "capped": bool(run.config.max_steps and summary["steps"] < run.config.max_steps), "best_epoch": card["epoch"],
        "best_step": card["step"], "train_seconds": round(summary["wall_seconds"], 1),
        "seconds": round(time.perf_counter() - start, 1), "test": tests, "checkpoint": str(path),
        "config": asdict(run.config),
    }  # fmt: skip


REUSE_IGNORES = ("threads", "minutes")
"""Config keys that do not decide a finished, uncapped run's result: how many cores it had, and its time cap."""


def reuse_runs(runs: list[Run], data: dict[str, dict], sources: list[dict]) -> tuple[dict[str, dict], list[dict]]:
    """The finished results among earlier tables' records (``sources``) that ``runs`` can take over unrun.

    A stored run is reused for the planned run of its name when it trained on the same data (the build
    command, source and seed of :func:`describe_data`), with the same config but for :data:`REUSE_IGNORES`,
    and was not stopped by its time cap. Returns the reused results by run name, and the provenance of each
    source that gave at least one, for the new record's ``extends``.
    """
    planned = {r.name: r for r in runs}
    same_data = {t: {k: v for k, v in d.items() if k != "folder"} for t, d in data.items()}
    reused, parts = {}, []
    for record in sources:
        metrics = record["metrics"]
        stored_data = {t: {k: v for k, v in d.items() if k != "folder"} for t, d in metrics.get("data", {}).items()}
        taken = []
        for result in metrics.get("runs", []):
            run = planned.get(result.get("name"))
            if run is None or run.name in reused or result.get("capped") or stored_data != same_data:
                continue
            want = {k: v for k, v in asdict(run.config).items() if k not in REUSE_IGNORES}
            have = {k: v for k, v in result.get("config", {}).items() if k not in REUSE_IGNORES}
            if want == have:
                reused[run.name] = result
                taken.append(run.name)
        if taken:
            parts.append({k: record[k] for k in ("command", "git_commit", "created", "wall_seconds")} | {"runs": taken})
    return reused, parts


def run_table(runs: list[Run], folders: dict[str, Path], out_dir: str | Path, jobs: int = 2,
              on_result: Callable[[dict], None] | None = None, ray: str | None = None) -> list[dict]:  # fmt: skip
    """Execute ``runs``, ``jobs`` at a time, in a fresh process and one thread each, or with ``jobs`` 1,
    in this process with every core; or as Ray tasks at ``ray`` (or ``$LGM_RAY_ADDRESS``; :mod:`lgm_lite.parallel`),
    each declaring the one CPU its run trains with. Results in the order of ``runs``, the same on every backend.

    ``on_result`` is called with each result as soon as it (and every run before it) is done. Off the serial path,
    each result records the node that ran it (``node``).
    """
    from lgm_lite.parallel import backend, run_tasks

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    where = backend(jobs, 1, ray)
    if where.serial:  # one run at a time has the machine to itself
        runs = with_threads(runs, usable_cores())

    def report(i: int, result: dict, node: str) -> None:
        if not where.serial:
            result["node"] = node
        _report(i, len(runs), result)
        if on_result:
            on_result(result)

    done = run_tasks(partial(execute, folders=folders, out_dir=out), runs, where, progress=False, on_result=report)
    return [result for result, _ in done]


def _report(i: int, total: int, result: dict) -> None:
    scores = ", ".join(f"{t} {m['block_accuracy']:.3f} / IES {m['ies']:.2f}" for t, m in result["test"].items())
    print(f"[{i + 1}/{total}] {result['name']}: {scores} ({result['seconds']:.0f} s)", file=sys.stderr, flush=True)
    if result.get("capped"):  # the wall-clock cap bound before the steps did: the run depends on the machine's load
        print(f"  warning: {result['name']} stopped at the --minutes cap after {result['steps']} steps, before its "
              f"{result['config']['max_steps']}; raise --minutes for a run that the same seed repeats",
              file=sys.stderr, flush=True)  # fmt: skip


def table1_cells(results: list[dict]) -> list[dict]:
    """Table 1's rows, in the paper's order: (model, train, test) with block accuracy and IES; the rows of the
    runs in ``results`` (``--only`` runs some)."""
    by_name = {r["name"]: r for r in results}
    cells = []
    for test in TASKS:
        for train_on in (test, "both"):
            for model in ("unet", "transformer"):
                r = by_name.get(f"{model}_{train_on}")
                if r is None:
                    continue
                m = r["test"][test]
                cells.append({"model": model, "train": train_on, "test": test,
                              "block_accuracy": m["block_accuracy"], "ies": m["ies"],
                              "ms_per_example": m["ms_per_example"], "seconds": r["seconds"]})  # fmt: skip
    return cells


def table3_cells(results: list[dict]) -> list[dict]:
    """Table 3's rows: per task and design (random, unseen), fold means of block accuracy and IES."""
    cells = []
    for task in TASKS:
        for design in ("random", "unseen"):
            rs = [r for r in results if r["train_on"] == [task] and r["train_split"].startswith(design)]
            if not rs:
                continue
            acc = [r["test"][task]["block_accuracy"] for r in rs]
            ies = [r["test"][task]["ies"] for r in rs]
            cells.append({"task": task, "design": design, "folds": len(rs), "block_accuracy": float(np.mean(acc)),
                          "ies": float(np.mean(ies)), "block_accuracy_per_fold": acc, "ies_per_fold": ies})  # fmt: skip
    return cells


def with_threads(runs: list[Run], threads: int) -> list[Run]:
    """``runs`` with each one's torch thread count set to ``threads``."""
    return [replace(r, config=replace(r.config, threads=threads)) for r in runs]
