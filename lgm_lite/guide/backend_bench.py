"""Table 2's trials on a local Ray against the process pool, side by side in one run (issue 29's benchmark).

Table 2 (§5.1) is six cells, each of 100 guided trials (stacks and rows, by TFMR, UNet and SPOT-Q alone).
:func:`backend_benchmark` runs every cell's trials twice, as tasks (:mod:`lgm_lite.guide.trial_tasks`): on a
pool of ``jobs`` local processes and on a local Ray with ``jobs`` CPUs, one torch thread per task on both.
It alternates which backend goes first from cell to cell, so that neither always meets a cold disk cache or a
warm one, and it checks that both give the same metrics and trials (apart from the time per action). Each
backend's time includes what it costs to start: the pool's fresh processes for every cell, and Ray's start
once (its workers then stay up from cell to cell, which is part of what Ray offers). Nothing else should run
on the machine meanwhile.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from lgm_lite.guide.trial_tasks import AgentSpec, evaluate_guided_tasks
from lgm_lite.parallel import RAY_LOCAL, Backend

TABLE2_CELLS = tuple((task, model) for task in ("stacks", "rows") for model in ("transformer", "unet", "rl-only"))
"""Table 2's cells, as (task, model)."""
BACKENDS = ("pool", "ray")
TIMING_KEYS = ("seconds_per_action",)
"""The metrics that may differ between two backends' runs of the same trials: wall times."""


def _where(name: str, jobs: int) -> Backend:
    return Backend(jobs=jobs, threads=1, ray=RAY_LOCAL if name == "ray" else None)


def _same(a: dict, b: dict) -> bool:
    return {k: v for k, v in a.items() if k not in TIMING_KEYS} == {k: v for k, v in b.items() if k not in TIMING_KEYS}


def backend_benchmark(trials: int, seed: int = 0, jobs: int = 2, cells: Sequence[tuple[str, str]] = TABLE2_CELLS,
                      progress: bool = True) -> dict:  # fmt: skip
    """Every cell's ``trials`` trials from scene seed ``seed`` on the pool and on a local Ray, ``jobs`` at a time:
    per cell, each backend's wall seconds and whether their metrics agree; in all, the totals and Ray's time as a
    share of the pool's."""
    rows, totals = [], dict.fromkeys(BACKENDS, 0.0)
    for i, (task, model) in enumerate(cells):
        spec = AgentSpec(task, model)
        order = BACKENDS if i % 2 == 0 else BACKENDS[::-1]
        metrics, seconds = {}, {}
        for name in order:
            start = time.perf_counter()
            metrics[name], _ = evaluate_guided_tasks(spec, trials, seed, _where(name, jobs), progress=progress)
            seconds[name] = round(time.perf_counter() - start, 2)
            totals[name] += seconds[name]
        rows.append({"task": task, "model": model, "trials": trials, "first": order[0], "seconds": seconds,
                     "task_success": metrics["pool"]["task_success"],
                     "same_results": _same(metrics["pool"], metrics["ray"])})  # fmt: skip
    return {"trials_per_cell": trials, "seed": seed, "jobs": jobs, "cells": rows,
            "pool_seconds": round(totals["pool"], 1), "ray_seconds": round(totals["ray"], 1),
            "ray_over_pool": round(totals["ray"] / totals["pool"], 3) if totals["pool"] else None,
            "all_same_results": all(r["same_results"] for r in rows)}  # fmt: skip
