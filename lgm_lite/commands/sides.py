"""Sides of a block in the camera's picture: what "to the left of the blue block" means (lgm_lite's addition).

"Move the red block next to the blue block" names no side: for a lone blue
block every side is right, which keeps the rows IES high (docs/masker.md,
"Where the rows IES comes from"). A side command names one.

**Image frame.** Sides are read in the top-down image as a person looking at
it would: *left* is towards column 0, *right* towards the last column,
*above* towards row 0 and *below* towards the last row. As image directions
``(drow, dcol)``: left ``(0, -1)``, right ``(0, 1)``, above ``(-1, 0)``, below ``(1, 0)``.

**World frame.** The image's column grows with world *x* and its row as world
*y* falls (:mod:`lgm_lite.world.camera`), so left is world -x, right +x,
above +y and below -y, seen from the camera above the table. None of them is
height: "on top of" stays a stacking phrase.

**Which side a recorded place is on.** The direction from *b*'s centre to the
placed block's centre, both from the simulator's poses after the place, is
given a side when it lies within :data:`SIDE_TOLERANCE_DEG` of one of the four
axes; a place on a diagonal gets none, and its pair has no side command.

**Flips.** An image flip maps each side to the flipped direction
(:func:`~lgm_lite.commands.directions.flip_direction`) and the phrase with it
(:func:`~lgm_lite.commands.directions.flip_direction_words`), so an augmented
example's command names the side its flipped image shows.
"""

from __future__ import annotations

import math

import numpy as np

from lgm_lite.commands.directions import EAST, FAMILIES, NORTH, SOUTH, WEST

SIDES: dict[tuple[int, int], str] = dict(FAMILIES[0])
"""Image direction to its side phrase: left (west), right (east), above (north), below (south)."""
SIDE_NAMES: dict[tuple[int, int], str] = {WEST: "left", EAST: "right", NORTH: "above", SOUTH: "below"}
SIDE_TOLERANCE_DEG = 30.0
"""A place is on a side when the direction from *b* to it is within this angle of the side's axis."""


def image_direction(dx: float, dy: float) -> tuple[float, float]:
    """A world displacement ``(dx, dy)`` as an image displacement ``(drow, dcol)``."""
    return -dy, dx


def side_of(b_xy, a_xy, tolerance_deg: float = SIDE_TOLERANCE_DEG) -> tuple[int, int] | None:
    """The side of *b* (world centre ``b_xy``) on which *a* (``a_xy``) stands, or None if on a diagonal."""
    drow, dcol = image_direction(a_xy[0] - b_xy[0], a_xy[1] - b_xy[1])
    if math.hypot(drow, dcol) == 0.0:
        return None
    for direction in SIDES:
        cos = (drow * direction[0] + dcol * direction[1]) / math.hypot(drow, dcol)
        if cos >= math.cos(math.radians(tolerance_deg)):
            return direction
    return None


def example_side(examples: dict[str, np.ndarray], row: int) -> tuple[int, int] | None:
    """The side of *b* that base example ``row``'s placed block ended on (poses after the place)."""
    after = examples["poses_after"][row]
    a, b = int(examples["grasped"][row]), int(examples["target"][row])
    return side_of(after[b][:2], after[a][:2])
