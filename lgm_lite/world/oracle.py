"""A scripted oracle that builds stacks and rows from the simulator's true state.

It plays the role of an expert: it reads block poses straight from PyBullet
and calls the same :meth:`~lgm_lite.world.BlockWorld.grasp` and
:meth:`~lgm_lite.world.BlockWorld.place` primitives that SPOT-Q and the guided
policy use, so it exercises the world end to end and can later generate data.
Failed grasps and misplaced blocks are retried within an action budget.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from lgm_lite.world import tasks
from lgm_lite.world.geometry import BLOCK_SIZE
from lgm_lite.world.scene import ActionResult, BlockState, BlockWorld

ROW_SPACING = BLOCK_SIZE + 0.012
"""Centre-to-centre spacing the oracle uses for rows (a 1.2 cm gap)."""
FINGER_REACH = 0.05
"""Distance from a block's centre to the open fingers along the closing direction."""
ROW_CLEARANCE = 0.08
"""A row slot must be this far from every block that is not already in the row."""
ROW_EDGE_MARGIN = 0.04


@dataclass
class OracleResult:
    """One oracle episode: the goal, whether it was reached, and every action taken."""

    task: str
    goal: list[str]
    success: bool
    actions: list[ActionResult] = field(default_factory=list)
    final: list[str] = field(default_factory=list)
    """Colours of the tallest stack (bottom to top) or longest row at the end."""

    @property
    def grasps(self) -> list[ActionResult]:
        return [a for a in self.actions if a.kind == "grasp"]


def _fold(angle: float) -> float:
    """Fold an angle into ``[-pi/4, pi/4)`` (a cube's quarter-turn symmetry)."""
    return (angle + math.pi / 4) % (math.pi / 2) - math.pi / 4


def grasp_angle(states: Sequence[BlockState], index: int) -> float:
    """The finger direction, square to one of the block's faces, that leaves the fingers most room."""
    target = np.asarray(states[index].position[:2])
    others = [np.asarray(s.position[:2]) for i, s in enumerate(states) if i != index]
    best, best_room = states[index].yaw, -1.0
    for angle in (states[index].yaw, states[index].yaw + math.pi / 2):
        direction = np.array([math.cos(angle), math.sin(angle)])
        fingers = [target + direction * FINGER_REACH, target - direction * FINGER_REACH]
        room = min((float(np.linalg.norm(f - o)) for f in fingers for o in others), default=1.0)
        if room > best_room:
            best, best_room = angle, room
    return best


class Oracle:
    """Builds a stack or a row in a :class:`BlockWorld`, one grasp and place at a time."""

    def __init__(
        self,
        world: BlockWorld,
        max_actions: int = 24,
        on_action: Callable[[ActionResult], None] | None = None,
    ) -> None:
        self.world = world
        self.max_actions = max_actions
        self.on_action = on_action

    def _record(self, result: OracleResult, action: ActionResult) -> None:
        result.actions.append(action)
        if self.on_action is not None:
            self.on_action(action)

    # -- primitives ------------------------------------------------------------
    def _move(
        self,
        result: OracleResult,
        color: str,
        xy: tuple[float, float],
        yaw: float,
        across: float | None = None,
    ) -> bool:
        """Grasp the ``color`` block and place it centred on ``xy`` with its faces at ``yaw``.

        With ``across``, the fingers open at right angles to that direction when
        they let go, so they cannot knock the neighbours of a row.
        """
        world = self.world
        states = world.block_states()
        index = world.block(color).index
        angle = grasp_angle(states, index)
        grasp = world.grasp(world.block_pixel(color), angle)
        self._record(result, grasp)
        if not grasp.success:
            return False
        held_offset = _fold(states[index].yaw - angle)
        place_angle = yaw - held_offset
        if across is not None:
            # a quarter turn maps the cube onto itself: pick the turn whose fingers lie across the row
            turns = [place_angle + k * math.pi / 2 for k in range(2)]
            place_angle = max(turns, key=lambda a: abs(math.sin(a - across)))
        pixel = world.workspace.world_to_pixel(*xy)
        place = world.place(pixel, place_angle)
        self._record(result, place)
        return place.success

    def _in_view(self, *colors: str) -> bool:
        """Whether every named block is still where the camera (and so a pixel action) can reach it."""
        ws = self.world.workspace
        return all(ws.contains(*self.world.block_states()[self.world.block(c).index].position[:2]) for c in colors)

    def _budget_left(self, result: OracleResult) -> bool:
        return len(result.actions) + 2 <= self.max_actions

    # -- stacks ----------------------------------------------------------------
    def build_stack(self, order: Sequence[str]) -> OracleResult:
        """Stack the blocks of ``order`` bottom to top; ``order[0]`` stays where it is."""
        order = [self.world.block(c).color for c in order]
        result = OracleResult("stack", list(order), False)
        level = 1
        while level < len(order) and self._budget_left(result):
            states = self.world.block_states()
            if tasks.off_table(states) or not self._stack_holds(states, order[:level]):
                break
            if not self._in_view(order[level], order[level - 1]):
                break  # pushed out of the camera's view: no pixel can reach it
            base = states[self.world.block(order[level - 1]).index]
            self._move(result, order[level], base.position[:2], base.yaw)
            if self._stack_holds(self.world.block_states(), order[: level + 1]):
                level += 1
        states = self.world.block_states()
        result.final = tasks.stack_colors(states)
        result.success = result.final == list(order)
        return result

    @staticmethod
    def _stack_holds(states: Sequence[BlockState], colors: Sequence[str]) -> bool:
        return any([states[i].color for i in s[: len(colors)]] == list(colors) for s in tasks.stacks(states))

    # -- rows --------------------------------------------------------------------
    def build_row(self, order: Sequence[str] | None = None) -> OracleResult:
        """Line up the blocks of ``order`` (all blocks by default) in a row, in that order."""
        order = [self.world.block(c).color for c in (order or self.world.colors)]
        result = OracleResult("row", list(order), False)
        plan = self._plan_row(order)
        if plan is None:
            result.final = tasks.row_colors(self.world.block_states())
            return result
        sequence, slots, yaw = plan
        anchor = self.world.block_states()[self.world.block(sequence[0]).index]
        placed = 1 if math.dist(anchor.position[:2], slots[0]) < 0.01 else 0
        while placed < len(sequence) and self._budget_left(result):
            if tasks.off_table(self.world.block_states()) or not self._in_view(sequence[placed]):
                break
            moved = self._move(result, sequence[placed], slots[placed], yaw, across=yaw)
            if moved and (placed == 0 or self._row_holds(sequence[: placed + 1])):
                placed += 1
        result.final = tasks.row_colors(self.world.block_states())
        result.success = result.final in (list(order), list(reversed(order)))
        return result

    def _row_holds(self, colors: Sequence[str]) -> bool:
        states = self.world.block_states()
        for row in tasks.rows(states):
            names = [states[i].color for i in row]
            for candidate in (names, names[::-1]):
                if candidate[: len(colors)] == list(colors):
                    return True
        return False

    def _plan_row(self, order: list[str]) -> tuple[list[str], list[tuple[float, float]], float] | None:
        """Choose the row's slots: from either end block where there is room, else anywhere free.

        Returns the colours in building order, one slot per colour (the first
        is where the anchor block stands or must be moved to) and the row's yaw.
        """
        states = self.world.block_states()
        for sequence in (order, order[::-1]):
            anchor = states[self.world.block(sequence[0]).index]
            for k in range(8):
                yaw = anchor.yaw + k * math.pi / 4
                slots = self._slots(anchor.position[:2], yaw, len(sequence))
                if self._slots_free(states, slots[1:], keep=self.world.block(sequence[0]).index):
                    return list(sequence), slots, yaw
        ws = self.world.workspace
        grid = np.linspace(-ws.size / 2 + ROW_EDGE_MARGIN, ws.size / 2 - ROW_EDGE_MARGIN, 9)
        for gx in grid:
            for gy in grid:
                for k in range(4):
                    yaw = k * math.pi / 2
                    slots = self._slots((ws.center_x + gx, ws.center_y + gy), yaw, len(order))
                    if self._slots_free(states, slots, keep=self.world.block(order[0]).index):
                        return list(order), slots, yaw
        return None

    @staticmethod
    def _slots(origin: Sequence[float], yaw: float, count: int) -> list[tuple[float, float]]:
        step = np.array([math.cos(yaw), math.sin(yaw)]) * ROW_SPACING
        return [(float(origin[0] + step[0] * j), float(origin[1] + step[1] * j)) for j in range(count)]

    def _slots_free(self, states: Sequence[BlockState], slots: Sequence[tuple[float, float]], keep: int) -> bool:
        """Every slot lies inside the workspace and clear of every block but ``keep``."""
        ws = self.world.workspace
        return all(
            ws.contains(x, y, margin=ROW_EDGE_MARGIN)
            and all(
                math.hypot(s.position[0] - x, s.position[1] - y) >= ROW_CLEARANCE
                for i, s in enumerate(states)
                if i != keep
            )
            for x, y in slots
        )
