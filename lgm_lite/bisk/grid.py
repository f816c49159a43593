"""The top-down state grid of the Bisk et al. data, and its grasp and place masks (§4.4, App. C.1).

"We translate the 3D Cartesian coordinates of each block ... into a top-down
grid view, where each pixel corresponds to the ID of the block located at that
position" (§4.4). Here:

* **Size**: :data:`GRID_SIZE` x :data:`GRID_SIZE` (64 x 64) cells, each
  ``side_length / 4`` board units wide, so a block covers
  :data:`BLOCK_CELLS` x :data:`BLOCK_CELLS` (4 x 4) cells. The grid spans
  ``16 x side_length`` = 2.44 units, centred on the board's origin: the whole
  board, x and z in [-1, 1], with a margin of about 6 cells on each side.
* **Coordinates**: looking down the board's y axis (up), ``col`` grows with x
  and ``row`` grows as z *falls*, so "left" in an instruction is towards
  column 0 and "up" (away from the annotator) towards row 0. A block centred at
  ``(x, z)`` sits at the continuous cell position
  ``col_f = 32 + x / cell``, ``row_f = 32 - z / cell``, and covers the 4 x 4
  cells starting at ``round(row_f - 2)``, ``round(col_f - 2)`` (clipped to the grid).
  Rotations about the vertical are ignored: every footprint is axis-aligned.
* **Values**: the block id (0 to 19), or :data:`EMPTY` (-1). Where blocks
  overlap in plan, the topmost (largest y) wins; equal heights go to the
  larger id. The state map of Eq. (2) is ``grid + 1`` (0 is the background).
* **Targets**: the grasp mask is the moved block's cells in the grid before the
  move, the place mask its cells after it (App. C.1: "all elements are zero
  except the pixels corresponding to the block which is moved"). A block
  hidden under another has no cells; then its mask is its whole footprint.
"""

from __future__ import annotations

import numpy as np

GRID_SIZE = 64
BLOCK_CELLS = 4
"""Cells per block side."""
EMPTY = -1


def cell_size(side_length: float) -> float:
    """Board units per grid cell: a quarter of a block side."""
    return side_length / BLOCK_CELLS


def cell_position(x: np.ndarray | float, z: np.ndarray | float, side_length: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(row_f, col_f)`` of board points ``(x, z)``: cell ``(r, c)`` spans ``[r, r + 1)``."""
    cell = cell_size(side_length)
    col = GRID_SIZE / 2 + np.asarray(x, dtype=np.float64) / cell
    row = GRID_SIZE / 2 - np.asarray(z, dtype=np.float64) / cell
    return row, col


def centre_cell(position: np.ndarray, side_length: float) -> np.ndarray:
    """The cell ``(row, col)`` holding a block's centre (``position`` is ``[x, y, z]``), int64, clipped to the grid."""
    row, col = cell_position(position[0], position[2], side_length)
    cell = np.floor([row, col]).astype(np.int64)
    return np.clip(cell, 0, GRID_SIZE - 1)


def footprint_origin(position: np.ndarray, side_length: float) -> tuple[int, int]:
    """The first ``(row, col)`` of a block's 4 x 4 footprint (may lie off the grid)."""
    row, col = cell_position(position[0], position[2], side_length)
    half = BLOCK_CELLS / 2
    return int(np.floor(row - half + 0.5)), int(np.floor(col - half + 0.5))


def footprint(position: np.ndarray, side_length: float) -> np.ndarray:
    """A block's 4 x 4 footprint on the grid, as a ``(64, 64)`` bool mask."""
    mask = np.zeros((GRID_SIZE, GRID_SIZE), dtype=bool)
    r0, c0 = footprint_origin(position, side_length)
    rows = slice(max(r0, 0), max(min(r0 + BLOCK_CELLS, GRID_SIZE), 0))
    cols = slice(max(c0, 0), max(min(c0 + BLOCK_CELLS, GRID_SIZE), 0))
    mask[rows, cols] = True
    return mask


def state_grid(positions: np.ndarray, side_length: float) -> np.ndarray:
    """The ``(64, 64)`` int16 grid of block ids (topmost wins) for ``(blocks, 3)`` positions ``[x, y, z]``."""
    positions = np.asarray(positions, dtype=np.float64)
    grid = np.full((GRID_SIZE, GRID_SIZE), EMPTY, dtype=np.int16)
    # paint from the lowest block up, so that a higher block overwrites what it covers; ties: larger id last
    order = np.lexsort((np.arange(len(positions)), positions[:, 1]))
    for block in order:
        grid[footprint(positions[block], side_length)] = block
    return grid


def state_classes(grid: np.ndarray) -> np.ndarray:
    """The state map of Eq. (2): 0 for the background, ``1 + id`` for a block (int64)."""
    return np.asarray(grid, dtype=np.int64) + 1


def block_mask(grid: np.ndarray, positions: np.ndarray, block: int, side_length: float) -> np.ndarray:
    """The cells showing ``block`` in ``grid``; its whole footprint when another block hides it entirely."""
    mask = np.asarray(grid) == block
    return mask if mask.any() else footprint(positions[block], side_length)


def move_masks(before: np.ndarray, after: np.ndarray, block: int, side_length: float) -> tuple[np.ndarray, np.ndarray]:
    """The grasp mask (``block`` before the move) and the place mask (after it), each ``(64, 64)`` bool."""
    grasp = block_mask(state_grid(before, side_length), before, block, side_length)
    place = block_mask(state_grid(after, side_length), after, block, side_length)
    return grasp, place
