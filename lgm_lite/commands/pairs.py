"""Successful grasp-and-place pairs (§4.1): what a pair keeps, when a grasp and a place make one, and *b*.

The paper annotates "successful grasp-and-place action pairs" from agent
trajectories (:mod:`lgm_lite.commands.recording`). Each pair keeps the observation
before the grasp (colour, heightmap and block ids at 224 x 224), the block ids
after the place, both actions (pixel and angle), and every block's pose before
and after. A pair is kept only when the place succeeded:

* stacks: the placed block rests squarely on another block (:func:`lgm_lite.world.tasks.stacks`),
  which it did not already rest on before the grasp; that block is *b*;
* rows: the placed block stands upright on the table within half a block of the
  place pixel, and the nearest other block in view to the place location (*b*) is at
  most :data:`NEXT_TO_DISTANCE` from it, and was not that close to the block before the grasp.

The second rule of each drops the oracle's re-placements of a block that was
already where the command would send it ("stack a on b" with *a* already on *b*),
which say nothing new and would repeat one scene several times.
:class:`PairRecorder` applies the rules to each grasp and the place after it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lgm_lite.commands.targets import grasp_target, place_target
from lgm_lite.commands.templates import make_command
from lgm_lite.world import tasks
from lgm_lite.world.camera import Observation
from lgm_lite.world.geometry import BLOCK_SIZE, Workspace
from lgm_lite.world.scene import ActionResult, BlockState, BlockWorld, cube_tilt

NEXT_TO_DISTANCE = 0.09
"""Rows: the most, centre to centre, that *b* may lie from the place location (a gap of at most 4 cm)."""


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
