"""The reproduction as a graph of steps (issue 29): what each step waits for, how long the whole takes on N
machines, and a run of it as Ray tasks.

Each :class:`~lgm_lite.reproduce.Step` names the earlier steps whose files it reads (``needs``): SPOT-Q's
training before the datasets it records, the datasets before the maskers, the policies, the reader and the
maskers before the guided trials. The calls of a Bisk grid need nothing: those into one results file each merge
their cells into it as they end (:func:`lgm_lite.provenance.merge_results`), so the Bisk stage
runs beside the rest, one cell call per machine. The plan's order is one topological order of the graph.

* :func:`critical_path`: the longest chain of needs, in the steps' expected minutes: no number of machines
  finishes sooner.
* :func:`schedule`: the steps on ``machines`` machines (one step at a time each, as the minutes were measured
  on a 2-core machine), a list schedule that starts, whenever a machine is free, the ready step with the
  longest chain still behind it. Its makespan is the wall time the plan expects on that many machines.
* :func:`run_on_ray`: the steps as Ray tasks (:mod:`lgm_lite.parallel`), each declaring its CPUs and started
  by Ray once the tasks of its needs are done; a step whose need failed is skipped, not run on stale files.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from lgm_lite.reproduce import ReproduceError, Step

STEP_CPUS = 2
"""The CPUs a step declares on Ray: the plan's minutes are each step's wall time on a 2-core machine."""
SKIPPED = -1
"""The return code recorded for a step not run because a step it needs failed."""


def needs_within(steps: Sequence[Step]) -> dict[str, tuple[str, ...]]:
    """Each step's needs among ``steps`` (a ``--only`` selection drops the others: their files are taken as
    made by an earlier run). A need on a step that comes later, or on itself, is a :class:`ReproduceError`."""
    seen: set[str] = set()
    names = {s.name for s in steps}
    graph = {}
    for step in steps:
        late = [n for n in step.needs if n in names and n not in seen]
        if late:
            raise ReproduceError(f"step {step.name} needs {late[0]}, which does not come before it; expected the "
                                 "plan in an order where every step follows what it needs")  # fmt: skip
        graph[step.name] = tuple(n for n in step.needs if n in names)
        seen.add(step.name)
    return graph


def _longest_behind(steps: Sequence[Step]) -> dict[str, float]:
    """For each step, its minutes plus the longest chain of steps that need it (its 'bottom level')."""
    graph, minutes = needs_within(steps), {s.name: s.minutes for s in steps}
    behind = {name: minutes[name] for name in graph}
    for step in reversed(steps):
        for need in graph[step.name]:
            behind[need] = max(behind[need], minutes[need] + behind[step.name])
    return behind


def critical_path(steps: Sequence[Step]) -> tuple[float, list[str]]:
    """The longest chain of needs through ``steps``: its expected minutes and its steps, first to last."""
    if not steps:
        return 0.0, []
    graph, minutes = needs_within(steps), {s.name: s.minutes for s in steps}
    finish: dict[str, float] = {}
    via: dict[str, str | None] = {}
    for step in steps:
        start, via[step.name] = max(((finish[n], n) for n in graph[step.name]), default=(0.0, None))
        finish[step.name] = start + minutes[step.name]
    name: str | None = max(finish, key=finish.get)
    total, chain = finish[name], []
    while name is not None:
        chain.append(name)
        name = via[name]
    return total, chain[::-1]


@dataclass(frozen=True)
class Slot:
    """Where and when :func:`schedule` runs a step (minutes from the start)."""

    machine: int
    start: float
    end: float


def schedule(steps: Sequence[Step], machines: int) -> dict[str, Slot]:
    """A list schedule of ``steps`` on ``machines`` machines that honours every need: whenever a machine is free,
    it starts the ready step with the longest chain behind it (:func:`_longest_behind`), ties in plan order."""
    if isinstance(machines, bool) or not isinstance(machines, int) or machines < 1:
        raise ReproduceError(f"machines={machines!r}; expected a whole number of machines >= 1")
    graph, behind = needs_within(steps), _longest_behind(steps)
    order = {s.name: i for i, s in enumerate(steps)}
    minutes = {s.name: s.minutes for s in steps}
    free = [0.0] * machines
    slots: dict[str, Slot] = {}
    waiting = set(graph)
    while waiting:
        ready = [n for n in waiting if all(m in slots for m in graph[n])]
        earliest = {n: max((slots[m].end for m in graph[n]), default=0.0) for n in ready}
        machine = min(range(machines), key=lambda i: free[i])
        now = max(free[machine], min(earliest.values()))
        startable = [n for n in ready if earliest[n] <= now]
        name = max(startable, key=lambda n: (behind[n], -order[n]))
        slots[name] = Slot(machine, now, now + minutes[name])
        free[machine] = slots[name].end
        waiting.remove(name)
    return slots


def makespan(slots: dict[str, Slot]) -> float:
    """When the last step of a :func:`schedule` ends, in minutes."""
    return max((slot.end for slot in slots.values()), default=0.0)


def plan_times(steps: Sequence[Step], machines: Sequence[int]) -> dict:
    """The plan's expected minutes: one machine after another, its critical path, and its makespan on each of
    ``machines``, with the critical path's steps, for ``reproduce --dry-run --machines``."""
    total, chain = critical_path(steps)
    return {"steps": len(steps), "serial_minutes": round(sum(s.minutes for s in steps), 1),
            "critical_path_minutes": round(total, 1), "critical_path": chain,
            "makespan_minutes": {str(n): round(makespan(schedule(steps, n)), 1) for n in machines}}  # fmt: skip


def _run_step(argv: Sequence[str], data_dir: str, *needed: dict) -> dict:
    """One step in a subprocess, as a Ray task: ``python -m lgm_lite ARGV`` with ``LGM_DATA_DIR=data_dir``, unless
    a step it needs did not succeed. Returns its exit code, its start and end (epoch seconds) and its node."""
    from lgm_lite.parallel import node_name

    start = time.time()
    failed = [n["name"] for n in needed if n["returncode"] != 0]
    if failed:
        return {"returncode": SKIPPED, "start": start, "end": start, "node": node_name(), "after": failed}
    env = {**os.environ, "LGM_DATA_DIR": data_dir}
    code = subprocess.run([sys.executable, "-m", "lgm_lite", *argv], env=env, check=False).returncode
    return {"returncode": code, "start": start, "end": time.time(), "node": node_name()}


def _named(name: str, result: dict) -> dict:
    return {**result, "name": name}


def run_on_ray(steps: Sequence[Step], out: str | Path, where, log: Callable[[str], None] | None = None,
               cpus: int = STEP_CPUS) -> list[dict]:  # fmt: skip
    """Every step of ``steps`` as a Ray task on ``where`` (a :class:`~lgm_lite.parallel.Backend` with ``ray``),
    each declaring ``cpus`` CPUs and waiting for the tasks of its needs; ``out`` must be one folder that every
    node sees (a shared file system on a cluster). Returns each step's record in plan order: the step, its
    command, exit code (:data:`SKIPPED` after a failed need), wall seconds and node."""
    from lgm_lite.parallel import ray_session

    ray = ray_session(where)
    log = log or (lambda text: print(text, file=sys.stderr))
    graph = needs_within(steps)
    task = ray.remote(_run_step).options(num_cpus=cpus)
    named = ray.remote(_named).options(num_cpus=0)
    refs: dict = {}
    data_dir = str(Path(out).resolve())
    for step in steps:
        result = task.remote(step.argv, data_dir, *(refs[n] for n in graph[step.name]))
        refs[step.name] = named.remote(step.name, result)
    records, pending = {}, {ref: name for name, ref in refs.items()}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            result = ray.get(ref)
            name = pending.pop(ref)
            records[name] = result
            code = result["returncode"]
            state = {0: "done", SKIPPED: "skipped (a step it needs failed)"}.get(code, f"FAILED (exit {code})")
            log(f"{name}: {state} in {result['end'] - result['start']:.0f} s on {result['node']}")
    return [{**asdict(step), "command": step.command, "returncode": records[step.name]["returncode"],
             "wall_seconds": round(records[step.name]["end"] - records[step.name]["start"], 1),
             "started": records[step.name]["start"], "node": records[step.name]["node"]} for step in steps]


__all__ = ["SKIPPED", "STEP_CPUS", "Slot", "critical_path", "makespan", "needs_within", "plan_times", "run_on_ray",
           "schedule"]
