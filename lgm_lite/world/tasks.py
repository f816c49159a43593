"""Task-progress checks for stacking and row-making, as in Good Robot (Hundt et al. 2020, §III).

Everything here is a pure function of block poses, so it is cheap, testable on
hand-made states, and shared by the oracle, SPOT-Q's rewards and the guided
trials. Progress is the stack height for stacking and the row length for rows;
SPOT resets a trial when progress goes backwards or a stack topples.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from lgm_lite.world.geometry import BLOCK_SIZE
from lgm_lite.world.scene import OFF_TABLE_Z, BlockState, cube_tilt

ON_TOP_XY = 0.6 * BLOCK_SIZE
"""A block rests on another when their centres are this close in x-y ..."""
ON_TOP_Z = (0.8 * BLOCK_SIZE, 1.2 * BLOCK_SIZE)
"""... and it sits this much higher."""
ON_TABLE_Z = 0.2 * BLOCK_SIZE
"""A block is on the table when its centre is within this of half a block above it."""
UPRIGHT_TILT = math.radians(15)
"""A block tilted more than this is not resting on a face: it has toppled or leans."""

ROW_SEPARATION = 0.08
"""Row check: the largest centre-to-centre distance between neighbours in a row (a gap under 3 cm)."""
ROW_DISTANCE = 0.02
"""Row check: the largest distance of a block's centre from the row's line."""


def _upright(s: BlockState) -> bool:
    return cube_tilt(s.orientation) <= UPRIGHT_TILT


def _on_table(s: BlockState) -> bool:
    return abs(s.position[2] - BLOCK_SIZE / 2) <= ON_TABLE_Z and _upright(s)


def _rests_on(top: BlockState, bottom: BlockState) -> bool:
    dx = top.position[0] - bottom.position[0]
    dy = top.position[1] - bottom.position[1]
    dz = top.position[2] - bottom.position[2]
    return math.hypot(dx, dy) <= ON_TOP_XY and ON_TOP_Z[0] <= dz <= ON_TOP_Z[1] and _upright(top)


def stacks(states: Sequence[BlockState]) -> list[list[int]]:
    """Every vertical stack, as block indices from bottom to top, tallest first.

    A stack starts at an upright block on the table; each next block rests
    squarely on the one below. A lone block on the table is a stack of one.
    """
    found = []
    for base, s in enumerate(states):
        if not _on_table(s):
            continue
        column = [base]
        while True:
            above = [i for i, t in enumerate(states) if i not in column and _rests_on(t, states[column[-1]])]
            if not above:
                break
            column.append(above[0])
        found.append(column)
    found.sort(key=len, reverse=True)
    return found


def stack_height(states: Sequence[BlockState]) -> int:
    """Height, in blocks, of the tallest stack (0 when no block stands on the table)."""
    tallest = stacks(states)
    return len(tallest[0]) if tallest else 0


def stack_colors(states: Sequence[BlockState]) -> list[str]:
    """Colours of the tallest stack from bottom to top."""
    tallest = stacks(states)
    return [states[i].color for i in tallest[0]] if tallest else []


def rows(
    states: Sequence[BlockState],
    separation: float = ROW_SEPARATION,
    distance: float = ROW_DISTANCE,
) -> list[list[int]]:
    """Every maximal row on the table, as block indices in order along it, longest first.

    A row is a chain of upright blocks on the table that all lie within
    ``distance`` of the line through its two end blocks, with neighbours no
    further apart than ``separation`` (centre to centre) and not overlapping;
    and it must be straight: each block also lies within ``distance`` of the
    line fitted through the others.
    """
    on_table = [i for i, s in enumerate(states) if _on_table(s)]
    xy = {i: np.asarray(states[i].position[:2]) for i in on_table}
    found: list[list[int]] = [[i] for i in on_table]
    for a, b in itertools.permutations(on_table, 2):
        axis = xy[b] - xy[a]
        length = float(np.linalg.norm(axis))
        if length < 1e-9:
            continue
        axis /= length
        normal = np.array([-axis[1], axis[0]])
        members = []
        for i in on_table:
            rel = xy[i] - xy[a]
            along, off = float(rel @ axis), float(abs(rel @ normal))
            if off <= distance and -1e-9 <= along <= length + 1e-9:
                members.append((along, i))
        members.sort()
        chain = [members[0]]
        for along, i in members[1:]:
            gap = along - chain[-1][0]
            if gap > separation:
                break
            if gap >= 0.9 * BLOCK_SIZE:
                chain.append((along, i))
        members = [i for _, i in chain]
        if chain[-1][1] == b and _straight([xy[i] for i in members], distance):
            found.append(members)
    found.sort(key=len, reverse=True)
    return found


def _line_distance(point: np.ndarray, others: list[np.ndarray]) -> float:
    """Distance of ``point`` from the least-squares line through ``others`` (two or more points)."""
    pts = np.stack(others)
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre)
    direction = vt[0]
    rel = point - centre
    return float(abs(rel[0] * direction[1] - rel[1] * direction[0]))


def _straight(points: list[np.ndarray], distance: float) -> bool:
    """Every point lies within ``distance`` of the line fitted through the *other* points.

    Leaving each point out of its own fit keeps one stray block (an end block
    placed a few centimetres to the side, say) from dragging the line towards itself.
    """
    if len(points) < 3:
        return True
    return all(_line_distance(p, points[:i] + points[i + 1 :]) <= distance for i, p in enumerate(points))


def row_length(states: Sequence[BlockState], **thresholds: float) -> int:
    """Length, in blocks, of the longest row (see :func:`rows` for the thresholds)."""
    longest = rows(states, **thresholds)
    return len(longest[0]) if longest else 0


def row_colors(states: Sequence[BlockState]) -> list[str]:
    """Colours of the longest row, in order along it."""
    longest = rows(states)
    return [states[i].color for i in longest[0]] if longest else []


def progress(task: str, states: Sequence[BlockState]) -> int:
    """Task progress: stack height for ``"stack"``, row length for ``"row"``."""
    if task == "stack":
        return stack_height(states)
    if task == "row":
        return row_length(states)
    raise ValueError(f"unknown task {task!r}; expected 'stack' or 'row'")


def progress_reversed(previous: int, current: int) -> bool:
    """SPOT's progress reversal: the task's progress fell since the last check."""
    return current < previous


def stack_toppled(previous_height: int, current_height: int, action: str) -> bool:
    """Whether a stack was knocked down.

    A grasp may legitimately lower the stack by one (taking its top block); a
    place never lowers it. Any larger fall is a topple.
    """
    if action not in ("grasp", "place"):
        raise ValueError(f"unknown action {action!r}; expected 'grasp' or 'place'")
    allowed = 1 if action == "grasp" else 0
    return current_height < previous_height - allowed


def off_table(states: Sequence[BlockState]) -> list[int]:
    """Indices of blocks that have fallen off the table."""
    return [i for i, s in enumerate(states) if s.position[2] < OFF_TABLE_Z]
