"""Guided trials as independent tasks (issue 29): Table 2's trials (§5.1) over processes or a Ray cluster.

Each guided trial depends only on its scene seed and the checkpoints: :func:`~lgm_lite.guide.trials.run_guided_trial`
resets the world to the seed and makes the agent forget the trial before. So a run of trials splits into
*chunks* of seeds (:class:`TrialChunk`), each a task of :func:`lgm_lite.parallel.run_tasks`. A worker builds
the world and the agent once (:func:`worker_agent`, from an :class:`AgentSpec` of checkpoint paths) and runs
every chunk it is given with them; the chunks' trials are put back in seed order, so the run's metrics and
per-trial records are those of ``guide`` run in one process. What differs is the provenance
(:func:`evaluate_guided_tasks`): the backend and the node each chunk ran on.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from lgm_lite.guide import GUIDE_TASKS
from lgm_lite.guide.trials import MAX_ACTIONS, TASK_BLOCKS, TrialResult, run_guided_trial, trials_metrics
from lgm_lite.parallel import Backend, run_tasks

TRIALS_PER_TASK = 5
"""Trials per task: small enough for a cluster to share 100 trials among many nodes, large enough that a task's
overhead (a few ms on Ray) is nothing beside its trials (seconds each)."""


@dataclass(frozen=True)
class AgentSpec:
    """What a worker needs to build a run's guided agent: the mask source, the camera, the checkpoints (None:
    the shipped ones) and the fusion rules turned off, with the torch threads it runs on."""

    task: str
    model: str = "transformer"
    domain: str = "sim"
    masker: str | None = None
    spotq_stack: str | None = None
    spotq_row: str | None = None
    without: tuple[str, ...] = ()
    threads: int = 1


def build_agent(spec: AgentSpec, world, tasks_needed: tuple[str, ...] = GUIDE_TASKS):
    """The guided agent of ``spec`` in ``world``: the SPOT-Q policies of ``tasks_needed`` (by default both: the
    reader may read a command as the other task) and the mask source."""
    from lgm_lite.guide.agent import GuidedAgent, load_policies
    from lgm_lite.guide.maskers import load_mask_source

    policies = load_policies({"stacks": spec.spotq_stack, "rows": spec.spotq_row}, tasks_needed, spec.domain)
    return GuidedAgent(world, policies, load_mask_source(spec.model, world, spec.masker, spec.domain), spec.without)


_AGENTS: dict[AgentSpec, object] = {}
"""This process's agents, one per spec: a worker builds its world and models once, for every chunk it runs."""


def worker_agent(spec: AgentSpec):
    """This process's agent for ``spec``, built on first use (torch set to ``spec.threads`` threads)."""
    if spec not in _AGENTS:
        import torch

        from lgm_lite.world.scene import BlockWorld

        torch.set_num_threads(spec.threads)
        world = BlockWorld(seed=0, num_blocks=TASK_BLOCKS[spec.task], domain=spec.domain)
        _AGENTS[spec] = build_agent(spec, world)
    return _AGENTS[spec]


@dataclass(frozen=True)
class TrialChunk:
    """One task: the trials of scene seeds ``seeds`` for ``spec``, with their commands in ``language``."""

    spec: AgentSpec
    seeds: tuple[int, ...]
    max_actions: int = MAX_ACTIONS
    language: str = "template"


def run_chunk(chunk: TrialChunk) -> list[dict]:
    """A task's trials, as plain records (:class:`~lgm_lite.guide.trials.TrialResult` fields)."""
    agent = worker_agent(chunk.spec)
    return [asdict(run_guided_trial(agent, chunk.spec.task, seed, max_actions=chunk.max_actions,
                                    language=chunk.language)) for seed in chunk.seeds]  # fmt: skip


def chunks(spec: AgentSpec, trials: int, seed: int, max_actions: int = MAX_ACTIONS,
           language: str = "template") -> list[TrialChunk]:  # fmt: skip
    """Scene seeds ``seed`` to ``seed + trials - 1`` in chunks of :data:`TRIALS_PER_TASK`."""
    seeds = list(range(seed, seed + trials))
    return [TrialChunk(spec, tuple(seeds[i : i + TRIALS_PER_TASK]), max_actions, language)
            for i in range(0, trials, TRIALS_PER_TASK)]  # fmt: skip


def evaluate_guided_tasks(spec: AgentSpec, trials: int, seed: int, where: Backend, max_actions: int = MAX_ACTIONS,
                          language: str = "template", progress: bool = True) -> tuple[dict, dict]:  # fmt: skip
    """:func:`~lgm_lite.guide.trials.evaluate_guided`'s metrics for ``trials`` trials run as tasks on ``where``,
    and their provenance: the backend and, per task, its seeds and the node that ran it."""
    start = time.perf_counter()
    work = chunks(spec, trials, seed, max_actions, language)
    done = run_tasks(run_chunk, work, where, progress, desc=f"guide {spec.task} {spec.model} ({where.describe()})")
    results = [TrialResult(**record) for records, _ in done for record in records]
    metrics = trials_metrics(results, spec.task, seed, max_actions, language, time.perf_counter() - start)
    tasks = [{"seeds": [chunk.seeds[0], chunk.seeds[-1]], "node": node} for chunk, (_, node) in zip(work, done)]
    return metrics, {"backend": where.describe(), "tasks": tasks}
