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
pair is kept only when the place succeeded:

* stacks: the placed block rests squarely on another block (:func:`lgm_lite.world.tasks.stacks`),
  which it did not already rest on before the grasp; that block is *b*;
* rows: the placed block stands upright on the table within half a block of the
  place pixel, and the nearest other block in view to the place location (*b*) is at
  most :data:`NEXT_TO_DISTANCE` from it, and was not that close to the block before the grasp.

The second rule of each drops the oracle's re-placements of a block that was
already where the command would send it ("stack a on b" with *a* already on *b*),
which say nothing new and would repeat one scene several times.
"""

from __future__ import annotations

import hashlib
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lgm_lite import provenance
from lgm_lite.commands import row_start as row_start_module
from lgm_lite.commands.targets import grasp_target, place_target
from lgm_lite.commands.templates import SPOTQ_TASK, check_task, make_command
from lgm_lite.world import tasks
from lgm_lite.world.camera import Observation
from lgm_lite.world.geometry import BLOCK_SIZE, Workspace
from lgm_lite.world.oracle import ROW_SPACING, Oracle, grasp_angle
from lgm_lite.world.scene import ActionResult, BlockState, BlockWorld, cube_tilt

SOURCES: tuple[str, ...] = ("spotq", "oracle")
NEXT_TO_DISTANCE = 0.09
"""Rows: the most, centre to centre, that *b* may lie from the place location (a gap of at most 4 cm)."""
SPOTQ_EPSILON = 0.05
"""Rows and stacks recorded from SPOT-Q: the share of its actions that explore."""
MAX_EPISODE_ACTIONS = 30
"""Good Robot's trial length (a SPOT-Q episode ends here, or at the goal)."""
ORACLE_MAX_ACTIONS = 16
"""The oracle's action budget per episode: the 6 actions a 4-block goal needs, plus room for retries."""
ACTIONS_PER_PAIR = 30
"""Recording gives up after ``ACTIONS_PER_PAIR * pairs + 300`` actions that yield too few pairs."""
SPOTQ_THREADS = 1
"""Torch threads for SPOT-Q's inference while recording: on 2 busy cores one thread is 4x faster than two,
and a fixed count keeps the floating-point sums, and so the argmax, the same from run to run."""


@dataclass(frozen=True)
class Scene:
    """The scenes a task's pairs are recorded in."""

    blocks: int
    goal: int


SCENES: dict[str, Scene] = {"stacks": Scene(blocks=8, goal=4), "rows": Scene(blocks=4, goal=4)}
"""§5.1: "Stacking tasks use 8 colors and row-making tasks use 4"; the goal is a stack or row of 4."""


class RecordingError(ValueError):
    """A recording that cannot run: no checkpoint for ``spotq``, an unknown source, or too few successes."""


@dataclass(frozen=True)
class ExplorationNoise:
    """The oracle's exploration: what happens to each of its actions on the way to the world.

    With ``jitter_probability`` the pixel moves by Gaussian noise of ``jitter_pixels``
    per axis and the gripper turns by Gaussian noise of ``jitter_angle`` radians; with
    ``other_block_probability`` it instead grasps a different block than it chose, or
    (placing) goes to a different block: onto it for stacks, beside it for rows.
    """

    jitter_probability: float = 0.3
    jitter_pixels: float = 3.0
    jitter_angle: float = 0.2
    other_block_probability: float = 0.15


@dataclass
class Pair:
    """One successful grasp-and-place pair and its annotation."""

    episode: int
    step: int
    """Index, within its episode, of the pair's grasp action."""
    scene_seed: int
    colors: list[str]
    """The scene's colours, in block-index order."""
    color: np.ndarray
    depth: np.ndarray
    ids: np.ndarray
    """Block index at each pixel before the grasp (-1: no block)."""
    ids_after: np.ndarray
    """Block index at each pixel after the place."""
    grasp_pixel: tuple[int, int]
    grasp_angle: float
    place_pixel: tuple[int, int]
    place_angle: float
    poses: np.ndarray
    """``(blocks, 7)``: x, y, z, qx, qy, qz, qw of every block before the grasp."""
    poses_after: np.ndarray
    grasped: int
    """Block index of *a*, the block grasped."""
    target: int
    """Block index of *b*, the block the command names second."""
    command: str
    grasp_mask: np.ndarray
    place_mask: np.ndarray


# -- what counts as a success, and which block is b -----------------------------------
def state_poses(states: Sequence[BlockState]) -> np.ndarray:
    """Block poses ``(blocks, 7)``: position then quaternion (x, y, z, w)."""
    return np.array([[*s.position, *s.orientation] for s in states], dtype=np.float64)


def support_block(states: Sequence[BlockState], index: int) -> int | None:
    """The block that block ``index`` rests on, if it is part of a stack above another block."""
    for column in tasks.stacks(states):
        if index in column[1:]:
            return column[column.index(index) - 1]
    return None


def on_table(state: BlockState) -> bool:
    """Upright on the table (the test :mod:`lgm_lite.world.tasks` uses for rows)."""
    return abs(state.position[2] - BLOCK_SIZE / 2) <= tasks.ON_TABLE_Z and cube_tilt(state.orientation) <= (
        tasks.UPRIGHT_TILT
    )


def nearest_block(
    states: Sequence[BlockState], xy: Sequence[float], exclude: int, workspace: Workspace | None = None
) -> tuple[int, float]:
    """The block in view (other than ``exclude``) whose centre is nearest ``xy`` in the plane, and its distance."""
    ws = workspace or Workspace()
    best, best_distance = -1, math.inf
    for i, s in enumerate(states):
        distance = math.dist(s.position[:2], xy)
        if i != exclude and ws.contains(*s.position[:2]) and distance < best_distance:
            best, best_distance = i, distance
    return best, best_distance


def second_block(
    task: str,
    before: Sequence[BlockState],
    after: Sequence[BlockState],
    grasped: int,
    place_xy: Sequence[float],
    place_success: bool,
    workspace: Workspace | None = None,
) -> int | None:
    """*b* for a grasp of block ``grasped`` and a place at ``place_xy``; None when the pair is no success."""
    if not place_success:
        return None
    if task == "stacks":
        below = support_block(after, grasped)
        if below is None or support_block(before, grasped) == below:
            return None
        return below
    if not on_table(after[grasped]):
        return None
    near, distance = nearest_block(before, place_xy, exclude=grasped, workspace=workspace)
    if near < 0 or distance > NEXT_TO_DISTANCE:
        return None
    already = math.dist(before[grasped].position[:2], before[near].position[:2]) <= NEXT_TO_DISTANCE
    return None if already else near


# -- turning a grasp and a place into a pair ------------------------------------------
@dataclass
class _Before:
    obs: Observation
    states: list[BlockState]
    step: int


class EnoughPairs(Exception):
    """Raised by :class:`PairRecorder` once it has all the pairs it needs, to end the episode there."""


class PairRecorder:
    """Collects pairs: call :meth:`before_grasp` just before a grasp and :meth:`after_place` after its place.

    With ``needed``, the pair that completes the count raises :class:`EnoughPairs`
    after it is recorded, so no action is simulated only to be thrown away.
    """

    def __init__(
        self, task: str, world: BlockWorld, on_pair: Callable[[Pair], None], needed: int | None = None
    ) -> None:
        self.task = task
        self.world = world
        self.on_pair = on_pair
        self.needed = needed
        self.recorded = 0
        self.actions = 0
        """Actions in all episodes so far."""
        self.episode = 0
        self.scene_seed = 0
        self.steps = 0

    def start_episode(self, episode: int, scene_seed: int) -> None:
        self.episode, self.scene_seed, self.steps = episode, scene_seed, 0

    def count_action(self) -> None:
        self.steps += 1
        self.actions += 1

    def before_grasp(self, obs: Observation | None = None) -> _Before:
        return _Before(obs or self.world.observe(), self.world.block_states(), self.steps)

    def after_place(self, before: _Before, grasp: ActionResult, place: ActionResult) -> Pair | None:
        """The pair of ``grasp`` and ``place`` if it is a success, passed to ``on_pair``; else None."""
        if not grasp.success or grasp.color is None:
            return None
        world = self.world
        after = world.block_states()
        a = world.block(grasp.color).index
        place_xy = world.workspace.pixel_to_world(*place.pixel)
        b = second_block(self.task, before.states, after, a, place_xy, place.success, world.workspace)
        if b is None:
            return None
        poses = state_poses(before.states)
        pair = Pair(
            episode=self.episode,
            step=before.step,
            scene_seed=self.scene_seed,
            colors=list(world.colors),
            color=before.obs.color,
            depth=before.obs.depth,
            ids=before.obs.ids,
            ids_after=world.observe().ids,
            grasp_pixel=tuple(int(v) for v in grasp.pixel),
            grasp_angle=float(grasp.angle),
            place_pixel=tuple(int(v) for v in place.pixel),
            place_angle=float(place.angle),
            poses=poses,
            poses_after=state_poses(after),
            grasped=a,
            target=b,
            command=make_command(self.task, world.colors[a], world.colors[b]),
            grasp_mask=grasp_target(poses, a, world.workspace),
            place_mask=place_target(self.task, poses, b, place.pixel, world.workspace),
        )
        self.on_pair(pair)
        self.recorded += 1
        if self.needed is not None and self.recorded >= self.needed:
            raise EnoughPairs
        return pair


# -- the oracle, with exploration noise ----------------------------------------------------
class OutOfView(Exception):
    """The oracle aimed at a block that has been pushed out of the camera's view: the episode ends there."""


class ExploringWorld:
    """The world as the oracle sees it: its grasps and places pass through :class:`ExplorationNoise`.

    Everything else (block poses, colours, the workspace) is the real world's,
    so the oracle keeps planning from the true state and recovers from the
    noise as it recovers from any failure. Each grasp and place is also shown
    to a :class:`PairRecorder`.
    """

    def __init__(self, world: BlockWorld, noise: ExplorationNoise, rng: np.random.Generator, recorder: PairRecorder):
        self._world = world
        self._noise = noise
        self._rng = rng
        self._recorder = recorder
        self._before: _Before | None = None
        self._grasp: ActionResult | None = None

    def __getattr__(self, name: str):
        return getattr(self._world, name)

    def _jitter(self, pixel: tuple[int, int], angle: float) -> tuple[tuple[int, int], float]:
        noise, rng = self._noise, self._rng
        if rng.random() >= noise.jitter_probability:
            return pixel, angle
        last = self._world.workspace.pixels - 1
        row, col = (int(np.clip(round(v + rng.normal(0.0, noise.jitter_pixels)), 0, last)) for v in pixel)
        return (row, col), float(angle + rng.normal(0.0, noise.jitter_angle))

    def _other_block(self, exclude: set[int]) -> int | None:
        if self._rng.random() >= self._noise.other_block_probability:
            return None
        states = self._world.block_states()
        ws = self._world.workspace
        choices = [i for i, s in enumerate(states) if i not in exclude and ws.contains(*s.position[:2], margin=0.01)]
        return int(self._rng.choice(choices)) if choices else None

    def _in_view(self, pixel: Sequence[int]) -> tuple[int, int]:
        row, col = (int(v) for v in pixel)
        if not (0 <= row < self._world.workspace.pixels and 0 <= col < self._world.workspace.pixels):
            raise OutOfView(f"pixel ({row}, {col}) is off the image")
        return row, col

    def grasp(self, pixel: tuple[int, int], angle: float) -> ActionResult:
        world = self._world
        other = self._other_block(exclude=set())
        if other is not None:
            pixel, angle = world.block_pixel(world.colors[other]), grasp_angle(world.block_states(), other)
        pixel, angle = self._jitter(self._in_view(pixel), angle)
        self._before = self._recorder.before_grasp()
        self._grasp = world.grasp(pixel, angle)
        self._recorder.count_action()
        return self._grasp

    def place(self, pixel: tuple[int, int], angle: float) -> ActionResult:
        world = self._world
        held = world.held.index if world.held is not None else -1
        other = self._other_block(exclude={held})
        if other is not None:
            pixel = self._beside(other) if self._recorder.task == "rows" else world.block_pixel(world.colors[other])
        pixel, angle = self._jitter(self._in_view(pixel), angle)
        result = world.place(pixel, angle)
        self._recorder.count_action()
        if self._before is not None and self._grasp is not None:
            self._recorder.after_place(self._before, self._grasp, result)
        self._before = self._grasp = None
        return result

    def _beside(self, index: int) -> tuple[int, int]:
        """A pixel one row slot away from block ``index``, along one of its faces, kept on the image."""
        state = self._world.block_states()[index]
        turn = state.yaw + int(self._rng.integers(4)) * math.pi / 2
        x = state.position[0] + ROW_SPACING * math.cos(turn)
        y = state.position[1] + ROW_SPACING * math.sin(turn)
        last = self._world.workspace.pixels - 1
        row, col = self._world.workspace.world_to_pixel(x, y)
        return int(np.clip(row, 0, last)), int(np.clip(col, 0, last))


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
def checkpoint_path(task: str) -> Path:
    """Where the shipped SPOT-Q checkpoint for a dataset task lives: ``data/checkpoints/spotq_{stack,row}``."""
    return provenance.CHECKPOINTS_DIR / f"spotq_{SPOTQ_TASK[check_task(task)]}.safetensors"


def default_source(task: str) -> str:
    """``spotq`` when the task's checkpoint is shipped, else ``oracle``."""
    return "spotq" if checkpoint_path(task).is_file() else "oracle"


def resolve_source(task: str, source: str | None) -> str:
    """The source to record from: ``source``, checked, or the default for ``task``."""
    check_task(task)
    if source is None:
        return default_source(task)
    if source not in SOURCES:
        raise RecordingError(f"unknown source {source!r}; expected one of {', '.join(SOURCES)}")
    if source == "spotq" and not checkpoint_path(task).is_file():
        raise RecordingError(
            f"--source spotq needs the shipped SPOT-Q checkpoint {checkpoint_path(task)}, which does not exist; "
            f"expected it from `spotq train --task {SPOTQ_TASK[task]} --export`, or use --source oracle"
        )
    return source


def check_row_start(task: str, source: str, row_start: str) -> str:
    """``row_start`` if it is one of :data:`~lgm_lite.commands.row_start.ROW_STARTS` and fits the task and source."""
    if row_start not in row_start_module.ROW_STARTS:
        expected = ", ".join(row_start_module.ROW_STARTS)
        raise RecordingError(f"unknown row start {row_start!r}; expected one of {expected}")
    if row_start != "policy" and (task, source) != ("rows", "spotq"):
        raise RecordingError(f"--row-start {row_start} applies to rows recorded from SPOT-Q; expected --task rows "
                             f"--source spotq (got --task {task} --source {source})")  # fmt: skip
    return row_start


def load_spotq(task: str):
    """The shipped SPOT-Q policy for ``task`` and a description of it for the dataset's metadata."""
    from lgm_lite.spotq.checkpoint import load_policy

    path = checkpoint_path(task)
    policy, card = load_policy(path, task=SPOTQ_TASK[task])
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    info = {
        "checkpoint": provenance.display_path(path),
        "sha256": digest,
        "trained_by": card.get("command"),
        "checkpoint_seed": card.get("seed"),
        "epsilon": SPOTQ_EPSILON,
        "threads": SPOTQ_THREADS,
    }
    return policy, info


def _set_threads(count: int) -> int:
    """Set torch's intra-op thread count; returns the previous one."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    return previous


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


def record_pairs(
    task: str,
    pairs: int,
    seed: int,
    source: str | None = None,
    noise: ExplorationNoise | None = None,
    progress: bool = True,
    row_start: str = "policy",
) -> tuple[list[Pair], dict]:
    """Record ``pairs`` successful pairs for ``task``; returns them and a description of how.

    Episodes run in seeded scenes one after another until enough pairs are
    collected, and the last one stops at the last pair needed; so the same
    arguments always give the same pairs, and a smaller count gives a prefix of them.
    """
    check_task(task)
    source = resolve_source(task, source)
    check_row_start(task, source, row_start)
    noise = noise or ExplorationNoise()
    scene = SCENES[task]
    collected: list[Pair] = []
    policy, info = (None, {}) if source == "oracle" else load_spotq(task)
    if source == "oracle":
        info = {"exploration": asdict(noise), "max_actions": ORACLE_MAX_ACTIONS}
    threads = _set_threads(SPOTQ_THREADS) if policy is not None else None
    world = BlockWorld(seed=scene_seed(seed, task, 0), num_blocks=scene.blocks)
    bar = tqdm(total=pairs, desc=f"commands {task} ({source})", unit="pair", disable=not progress, file=sys.stderr)
    recorder = PairRecorder(task, world, collected.append, needed=pairs)
    episode = 0
    try:
        while len(collected) < pairs:
            if recorder.actions >= ACTIONS_PER_PAIR * pairs + 300:
                raise RecordingError(
                    f"{source} gave only {len(collected)} successful {task} pairs in {recorder.actions} actions "
                    f"({episode} episodes); expected {pairs}"
                )
            world_seed = scene_seed(seed, task, episode)
            world.reset(world_seed, scene.blocks)
            recorder.start_episode(episode, world_seed)
            rng = np.random.default_rng([int(seed), episode])
            before = len(collected)
            try:
                if policy is None:
                    oracle_episode(world, task, rng, recorder, noise)
                else:
                    spotq_episode(world, task, policy, rng, recorder, row_start)
            finally:
                bar.update(len(collected) - before)
                episode += 1
    except EnoughPairs:
        pass
    finally:
        bar.close()
        world.close()
        if threads is not None:
            _set_threads(threads)
    description = {
        "source": source,
        "episodes": episode,
        "actions": recorder.actions,
        "scene": {"blocks": scene.blocks, "goal": scene.goal},
        **info,
        **({"row_start": row_start} if source == "spotq" and task == "rows" else {}),
    }
    return collected, description
