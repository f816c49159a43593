"""Recording successful grasp-and-place pairs from agent trajectories (§4.1).

The paper annotates "successful grasp-and-place action pairs" from the SPOT-Q
trajectories of Hundt et al. Here the agent is either

* ``spotq``: the shipped SPOT-Q policy (``data/checkpoints/spotq_{stack,row}.safetensors``),
  acting greedily on its masked Q maps with a little epsilon-greedy exploration; or
* ``oracle``: the scripted oracle of :mod:`lgm_lite.world.oracle`, with exploration
  noise injected between its decisions and the world (see :class:`ExplorationNoise`),
  for when no checkpoint has been shipped yet.

Scenes follow the guided protocol of §5.1: 8 blocks and a goal height of 4 for
stacks, 4 blocks for rows. Each pair keeps the observation before the grasp
(colour, heightmap and block ids at 224 x 224), the block ids after the place,
both actions (pixel and angle), and every block's pose before and after. A
pair is kept only when the place succeeded and the block did not already stand
where the command would send it (the rules, and which block is *b*: :mod:`lgm_lite.commands.pairs`).

This module runs the episodes and the recording loop (:func:`record_pairs`). Its parts live in

* :mod:`lgm_lite.commands.pairs`: the pair, the success rules and :class:`PairRecorder`;
* :mod:`lgm_lite.commands.exploring`: the oracle's exploration, :class:`ExploringWorld`;
* :mod:`lgm_lite.commands.sources`: the sources, SPOT-Q's checkpoint paths and loading;

and what they define is re-exported here, so ``from lgm_lite.commands.recording import ...`` works as before.
"""

from __future__ import annotations

import collections
import itertools
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from multiprocessing import get_context

import numpy as np
from tqdm import tqdm

from lgm_lite.commands import row_start as row_start_module
from lgm_lite.commands.exploring import ExplorationNoise, ExploringWorld, OutOfView
from lgm_lite.commands.pairs import (
    NEXT_TO_DISTANCE,
    EnoughPairs,
    Pair,
    PairRecorder,
    _Before,
    nearest_block,
    on_table,
    second_block,
    state_poses,
    support_block,
)
from lgm_lite.commands.sources import (
    SOURCES,
    SPOTQ_EPSILON,
    SPOTQ_THREADS,
    RecordingError,
    _set_threads,
    check_row_start,
    checkpoint_path,
    default_source,
    load_spotq,
    resolve_source,
)
from lgm_lite.commands.templates import check_task
from lgm_lite.world import tasks
from lgm_lite.world.oracle import Oracle
from lgm_lite.world.scene import ActionResult, BlockWorld

__all__ = [
    "ACTIONS_PER_PAIR",
    "MAX_EPISODE_ACTIONS",
    "NEXT_TO_DISTANCE",
    "ORACLE_MAX_ACTIONS",
    "SCENES",
    "SOURCES",
    "SPOTQ_EPSILON",
    "SPOTQ_THREADS",
    "EnoughPairs",
    "EpisodeRecord",
    "EpisodeRunner",
    "ExplorationNoise",
    "ExploringWorld",
    "OutOfView",
    "Pair",
    "PairRecorder",
    "RecordingError",
    "Scene",
    "check_row_start",
    "checkpoint_path",
    "default_source",
    "load_spotq",
    "nearest_block",
    "on_table",
    "oracle_episode",
    "record_pairs",
    "resolve_source",
    "scene_seed",
    "second_block",
    "spotq_episode",
    "start_rows_on_centre_face",
    "state_poses",
    "support_block",
]

MAX_EPISODE_ACTIONS = 30
"""Good Robot's trial length (a SPOT-Q episode ends here, or at the goal)."""
ORACLE_MAX_ACTIONS = 16
"""The oracle's action budget per episode: the 6 actions a 4-block goal needs, plus room for retries."""
ACTIONS_PER_PAIR = 30
"""Recording gives up after ``ACTIONS_PER_PAIR * pairs + 300`` actions that yield too few pairs."""


@dataclass(frozen=True)
class Scene:
    """The scenes a task's pairs are recorded in."""

    blocks: int
    goal: int


SCENES: dict[str, Scene] = {"stacks": Scene(blocks=8, goal=4), "rows": Scene(blocks=4, goal=4)}
"""§5.1: "Stacking tasks use 8 colors and row-making tasks use 4"; the goal is a stack or row of 4."""


def oracle_episode(
    world: BlockWorld, task: str, rng: np.random.Generator, recorder: PairRecorder, noise: ExplorationNoise
) -> None:
    """One oracle episode towards a random goal of :data:`SCENES` ``[task].goal`` blocks, with exploration."""
    explorer = ExploringWorld(world, noise, rng, recorder)
    oracle = Oracle(explorer, max_actions=ORACLE_MAX_ACTIONS)  # type: ignore[arg-type]
    order = [str(c) for c in rng.permutation(world.colors)[: SCENES[task].goal]]
    try:
        if task == "stacks":
            oracle.build_stack(order)
        else:
            oracle.build_row(order)
    except OutOfView:
        pass  # the oracle cannot reach a block it cannot see; the next episode starts afresh


# -- SPOT-Q ----------------------------------------------------------------------------------
def start_rows_on_centre_face(world: BlockWorld, policy, q: np.ndarray, depth: np.ndarray, action, rng):
    """SPOT-Q's row place, chosen again within *b*'s face towards the centre when *b* stands alone.

    *b* is the block in view nearest the chosen place. The convention and why: :mod:`lgm_lite.commands.row_start`.
    An explored place is drawn again at random within those cells, a greedy one is their argmax.
    """
    states = world.block_states()
    held = world.held.index if world.held is not None else -1
    xy = world.workspace.pixel_to_world(*action.pixel)
    b, distance = nearest_block(states, xy, exclude=held, workspace=world.workspace)
    if b < 0 or distance > NEXT_TO_DISTANCE or not row_start_module.is_lone(states, b, held, world.workspace):
        return action
    face = row_start_module.centre_face(states[b], world.workspace)
    side = q.shape[-1]
    cells = row_start_module.face_cells(states[b], face, side, world.workspace.pixels // side, world.workspace)
    return policy.choose(q, depth, "place", 1.0 if action.explored else 0.0, rng, avoid=~cells)


def spotq_episode(world: BlockWorld, task: str, policy, rng: np.random.Generator, recorder: PairRecorder,
                  row_start: str = "policy") -> None:  # fmt: skip
    """One trial of Good Robot's protocol: act until the goal, 30 actions, or too few blocks on the table.

    With ``row_start="centre"``, row places beside a lone block follow :mod:`lgm_lite.commands.row_start`.
    """
    goal = SCENES[task].goal
    before: _Before | None = None
    grasp: ActionResult | None = None
    for _ in range(MAX_EPISODE_ACTIONS):
        states = world.block_states()
        if tasks.progress(policy.task, states) >= goal or len(states) - len(tasks.off_table(states)) < goal:
            break
        obs = world.observe()
        primitive = "place" if world.held is not None else "grasp"
        q = policy.q_maps(obs)
        action = policy.choose(q, obs.depth, primitive, SPOTQ_EPSILON, rng)
        if primitive == "place" and task == "rows" and row_start == "centre":
            action = start_rows_on_centre_face(world, policy, q, obs.depth, action, rng)
        if primitive == "grasp":
            before = recorder.before_grasp(obs)
            grasp = policy.act(world, action)
        else:
            result = policy.act(world, action)
            if before is not None and grasp is not None:
                recorder.after_place(before, grasp, result)
            before = grasp = None
        recorder.count_action()


# -- the recording loop ---------------------------------------------------------------------
def scene_seed(seed: int, task: str, episode: int) -> int:
    """The world seed of one episode, from the build seed: distinct per task and episode."""
    state = np.random.SeedSequence([int(seed), 1 + sorted(SCENES).index(task), int(episode)]).generate_state(1)
    return int(state[0] & 0x7FFFFFFF)


@dataclass
class EpisodeRecord:
    """What one episode gave: its successful pairs in order, and how many actions it had taken at each.

    ``steps_at_pair[k]`` counts the actions before pair ``k``'s place, the count at which a recording that
    needs only ``k + 1`` more pairs stops; ``steps`` counts the whole episode's actions.
    """

    episode: int
    pairs: list[Pair]
    steps_at_pair: list[int]
    steps: int


class EpisodeRunner:
    """One process's world and agent, running the episodes of a build by their index.

    An episode depends only on the build's seed and its index (its scene seed and its rng), never on the
    episodes before it, so runners in several processes give the same episodes as one runner alone.
    """

    def __init__(self, task: str, seed: int, source: str, noise: ExplorationNoise, row_start: str = "policy",
                 domain: str = "sim"):  # fmt: skip
        self.task, self.seed, self.source, self.noise, self.row_start = task, seed, source, noise, row_start
        self.policy, self.info = (None, {}) if source == "oracle" else load_spotq(task, domain)
        if source == "oracle":
            self.info = {"exploration": asdict(noise), "max_actions": ORACLE_MAX_ACTIONS}
        self.threads = _set_threads(SPOTQ_THREADS) if self.policy is not None else None
        self.world = BlockWorld(seed=scene_seed(seed, task, 0), num_blocks=SCENES[task].blocks, domain=domain)

    def run(self, episode: int, needed: int | None = None) -> EpisodeRecord:
        """Episode ``episode``; with ``needed``, it stops at the pair that makes that many."""
        pairs: list[Pair] = []
        steps_at_pair: list[int] = []
        recorder = PairRecorder(self.task, self.world, lambda pair: (pairs.append(pair),
                                steps_at_pair.append(recorder.steps)), needed=needed)  # fmt: skip
        world_seed = scene_seed(self.seed, self.task, episode)
        self.world.reset(world_seed, SCENES[self.task].blocks)
        recorder.start_episode(episode, world_seed)
        rng = np.random.default_rng([int(self.seed), episode])
        try:
            if self.policy is None:
                oracle_episode(self.world, self.task, rng, recorder, self.noise)
            else:
                spotq_episode(self.world, self.task, self.policy, rng, recorder, self.row_start)
        except EnoughPairs:
            pass
        return EpisodeRecord(episode, pairs, steps_at_pair, recorder.steps)

    def close(self) -> None:
        self.world.close()
        if self.threads is not None:
            _set_threads(self.threads)


_WORKER: EpisodeRunner | None = None
"""A worker process's runner (:func:`_start_worker`)."""


def _start_worker(task: str, seed: int, source: str, noise: ExplorationNoise, row_start: str, domain: str) -> None:
    global _WORKER
    _WORKER = EpisodeRunner(task, seed, source, noise, row_start, domain)


def _run_in_worker(episode: int) -> EpisodeRecord:
    assert _WORKER is not None, "the worker was not started"
    return _WORKER.run(episode)


def _episodes_here(runner: EpisodeRunner, still_needed: Callable[[], int]) -> Iterator[EpisodeRecord]:
    """Episodes 0, 1, 2, ... in this process, each stopping at the last pair still needed."""
    for episode in itertools.count():
        yield runner.run(episode, needed=still_needed())


def _episodes_in_pool(jobs: int, args: tuple) -> Iterator[EpisodeRecord]:
    """Episodes 0, 1, 2, ... run ``jobs`` at a time in worker processes, yielded in order.

    Workers run whole episodes, as they cannot know where the count will be reached; the merge keeps the
    pairs a single process would have recorded, and the episodes still running when it stops are dropped.
    Twice ``jobs`` episodes are queued at a time, so a worker that finishes ahead of the episode the merge
    waits for starts the next one rather than idling.
    """
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"), initializer=_start_worker,
                               initargs=args)  # fmt: skip
    try:
        running = collections.deque(pool.submit(_run_in_worker, e) for e in range(2 * jobs))
        next_episode = 2 * jobs
        while True:
            record = running.popleft().result()
            running.append(pool.submit(_run_in_worker, next_episode))
            next_episode += 1
            yield record
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def record_pairs(
    task: str,
    pairs: int,
    seed: int,
    source: str | None = None,
    noise: ExplorationNoise | None = None,
    progress: bool = True,
    row_start: str = "policy",
    jobs: int = 1,
    domain: str = "sim",
) -> tuple[list[Pair], dict]:
    """Record ``pairs`` successful pairs for ``task``; returns them and a description of how.

    Episodes run in seeded scenes one after another until enough pairs are
    collected, and the last one stops at the last pair needed; so the same
    arguments always give the same pairs, and a smaller count gives a prefix of them.
    With ``jobs`` above 1 the episodes run in that many processes (:class:`EpisodeRunner`) and are merged
    in episode order: the same pairs and description as with one. ``domain`` is the camera the agent acts
    through and the pairs are recorded through (:mod:`lgm_lite.world.domain`; the shifted one is simulated).
    """
    check_task(task)
    source = resolve_source(task, source)
    check_row_start(task, source, row_start)
    noise = noise or ExplorationNoise()
    collected: list[Pair] = []
    runner = EpisodeRunner(task, seed, source, noise, row_start, domain)  # also this process's agent description
    if jobs > 1:
        records = _episodes_in_pool(jobs, (task, seed, source, noise, row_start, domain))
    else:
        records = _episodes_here(runner, lambda: pairs - len(collected))
    bar = tqdm(total=pairs, desc=f"commands {task} ({source})", unit="pair", disable=not progress, file=sys.stderr)
    actions = episodes = 0
    try:
        for record in records:
            if actions >= ACTIONS_PER_PAIR * pairs + 300:
                raise RecordingError(
                    f"{source} gave only {len(collected)} successful {task} pairs in {actions} actions "
                    f"({episodes} episodes); expected {pairs}"
                )
            wanted = pairs - len(collected)
            collected += record.pairs[:wanted]
            bar.update(min(wanted, len(record.pairs)))
            episodes += 1
            if len(record.pairs) >= wanted:
                actions += record.steps_at_pair[wanted - 1]
                break
            actions += record.steps
    finally:
        bar.close()
        records.close()
        runner.close()
    scene = SCENES[task]
    description = {
        "source": source,
        "episodes": episodes,
        "actions": actions,
        "scene": {"blocks": scene.blocks, "goal": scene.goal},
        **runner.info,
        **({"row_start": row_start} if source == "spotq" and task == "rows" else {}),
    }
    return collected, description
