"""Good Robot's test protocol for SPOT-Q policies (Hundt et al. 2020, §IV).

Each of ``trials`` seeded scenes runs until the goal (a stack of height 4 or
a row of 4) is reached or 30 actions have been taken, acting greedily on the
masked Q maps. A trial is not reset when progress goes backwards: the policy
must recover by itself. When too few blocks remain on the table to reach the
goal, the trial ends as a failure.

By default the greedy choice does not repeat itself in a scene it has already
seen (:mod:`lgm_lite.spotq.revisits`, lgm_lite's addition); ``break_loops=False``
is Good Robot's plain greedy protocol.

* ``trial_success``: the share of trials that reached the goal;
* ``action_efficiency``: successful trials x ideal actions / actions taken,
  the ideal being 6 (three grasp-and-place pairs) for a 4-block stack or row;
* ``mean_actions``: actions per trial; ``seconds_per_action``: wall time per action.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from lgm_lite.spotq.policy import SpotQPolicy
from lgm_lite.spotq.revisits import RevisitMemory
from lgm_lite.world import tasks
from lgm_lite.world.domain import LABEL as DOMAIN_LABEL
from lgm_lite.world.domain import make_domain
from lgm_lite.world.scene import BlockWorld

IDEAL_ACTIONS = 6


@dataclass
class TrialOutcome:
    seed: int
    success: bool
    actions: int
    max_progress: int


def run_trial(
    policy: SpotQPolicy,
    world: BlockWorld,
    seed: int,
    blocks: int,
    goal: int,
    max_actions: int,
    break_loops: bool = True,
) -> TrialOutcome:
    """One greedy test trial in a fresh scene for ``seed`` (``break_loops``: see :mod:`~lgm_lite.spotq.revisits`)."""
    world.reset(seed, blocks)
    task = policy.task
    memory = RevisitMemory() if break_loops else None
    progress = best = tasks.progress(task, world.block_states())
    taken = 0
    while taken < max_actions and progress < goal:
        states = world.block_states()
        if len(states) - len(tasks.off_table(states)) < goal:
            break
        obs = world.observe()
        primitive = "place" if world.held is not None else "grasp"
        q = policy.q_maps(obs)
        avoid = memory.avoid(obs, primitive, q.shape[2:]) if memory is not None else None
        action = policy.choose(q, obs.depth, primitive, avoid=avoid)
        if memory is not None:
            memory.record(obs, primitive, action.row, action.col)
        policy.act(world, action)
        taken += 1
        progress = tasks.progress(task, world.block_states())
        best = max(best, progress)
    return TrialOutcome(seed, progress >= goal, taken, best)


GOAL = 4
"""Blocks in the test protocol's goal: a stack of four, or a row of four (Good Robot's)."""


def evaluate(
    policy: SpotQPolicy,
    trials: int = 100,
    seed: int = 0,
    blocks: int = 4,
    goal: int = GOAL,
    max_actions: int = 30,
    progress: bool = True,
    break_loops: bool = True,
    domain: str = "sim",
    effects: list[str] | None = None,
) -> dict:
    """Run the test protocol; returns the metrics, with ``failed_seeds`` (the scenes of failed trials).

    ``domain`` is the camera the policy sees through: ``"sim"`` (what it was trained on) or ``"shifted"``
    (the simulated second camera of :mod:`lgm_lite.world.domain`, issue 28); ``effects`` leaves only those
    of its effects on (:data:`lgm_lite.world.domain.EFFECTS`: the per-effect ablation). A scene with fewer blocks
    than the goal needs is a ``ValueError``: no trial in it could succeed."""
    if blocks < goal:
        raise ValueError(f"--blocks {blocks} is fewer than the {goal} blocks the goal needs; expected at least {goal}")
    world = BlockWorld(seed=seed, num_blocks=blocks, domain=make_domain(domain, effects))
    outcomes: list[TrialOutcome] = []
    start = time.perf_counter()
    for i in tqdm(range(trials), desc=f"spotq eval {policy.task}", unit="trial", disable=not progress,
                  file=sys.stderr):  # fmt: skip
        outcomes.append(run_trial(policy, world, seed + i, blocks, goal, max_actions, break_loops))
    wall = time.perf_counter() - start
    world.close()
    actions = sum(o.actions for o in outcomes)
    successes = sum(o.success for o in outcomes)
    return {
        "task": policy.task,
        "domain": "sim" if domain == "sim" else DOMAIN_LABEL,
        **({} if effects is None else {"effects": list(effects)}),
        "trials": trials,
        "blocks": blocks,
        "goal": goal,
        "max_actions": max_actions,
        "break_loops": break_loops,
        "trial_success": successes / trials,
        "action_efficiency": successes * IDEAL_ACTIONS / max(actions, 1),
        "mean_actions": actions / trials,
        "mean_max_progress": float(np.mean([o.max_progress for o in outcomes])),
        "seconds_per_action": wall / max(actions, 1),
        "failed_seeds": [o.seed for o in outcomes if not o.success],
    }
