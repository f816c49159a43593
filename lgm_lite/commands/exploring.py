"""The oracle's exploration while recording pairs (§4.1): :class:`ExploringWorld`, a proxy of the world.

When no SPOT-Q checkpoint is shipped, pairs are recorded from the scripted oracle of
:mod:`lgm_lite.world.oracle`. Left alone it would only ever act well; so its grasps
and places pass through :class:`ExplorationNoise` on the way to the world (a jittered
pixel and angle, or another block than it chose), and each grasp and the place
after it are shown to a :class:`~lgm_lite.commands.pairs.PairRecorder`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lgm_lite.commands.pairs import PairRecorder, _Before
from lgm_lite.world.oracle import ROW_SPACING, grasp_angle
from lgm_lite.world.scene import ActionResult, BlockWorld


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
