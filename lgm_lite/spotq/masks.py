"""Common-sense masks (Hundt et al. 2020, §III-B; this paper's App. B.1).

Actions that cannot succeed are masked out of the argmax: a grasp must land on
a block, and when stacking so must a place; when making rows a place may go
to any empty location (App. B.1), i.e. anywhere not on a block, since a block
set down on another can only start a stack. The masks are computed from the
heightmap alone.

A reading taller than any structure the tasks build (:data:`ROBOT_HEIGHT`) is
not a block but the robot itself, e.g. the gripper at an image edge that a real
camera sees (the shifted camera, :mod:`lgm_lite.world.domain`): it is neither
grasped nor stacked on, and a row place avoids it as it avoids a block.
"""

from __future__ import annotations

import numpy as np

BLOCK_PRESENT_HEIGHT = 0.02
"""A heightmap pixel higher than this (metres) has a block under it."""
ROBOT_HEIGHT = 0.25
"""A heightmap pixel higher than this (metres) is the robot, not a block: the tallest structure either task builds
is a stack of four 5 cm blocks (0.20 m), and this leaves a block's height of margin above it. The training
renderer never shows anything this tall."""
TASKS = ("stack", "row")


def check_task(task: str) -> str:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
    return task


def block_mask(depth: np.ndarray) -> np.ndarray:
    """Pixels with a block under them: above :data:`BLOCK_PRESENT_HEIGHT`, and not above :data:`ROBOT_HEIGHT`."""
    return (depth > BLOCK_PRESENT_HEIGHT) & (depth <= ROBOT_HEIGHT)


def occupied_mask(depth: np.ndarray) -> np.ndarray:
    """Pixels with anything above the table under them: a block, or the robot."""
    return depth > BLOCK_PRESENT_HEIGHT


def grasp_mask(depth: np.ndarray) -> np.ndarray:
    """Where a grasp may succeed: on a block."""
    return block_mask(depth)


def place_mask(depth: np.ndarray, task: str) -> np.ndarray:
    """Where a place may succeed: on a block for stacks, on an empty location for rows (App. B.1)."""
    if check_task(task) == "stack":
        return block_mask(depth)
    return ~occupied_mask(depth)


def action_mask(depth: np.ndarray, primitive: str, task: str) -> np.ndarray:
    """The common-sense mask of ``primitive`` for ``task``."""
    if primitive == "grasp":
        return grasp_mask(depth)
    if primitive == "place":
        return place_mask(depth, task)
    raise ValueError(f"unknown primitive {primitive!r}; expected 'grasp' or 'place'")
