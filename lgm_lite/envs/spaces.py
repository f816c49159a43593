"""The environments' observation and action spaces, and the checks on an action (§5.1, App. A.3, App. B.2).

**Observation** (:func:`observation_space`), a ``gymnasium.spaces.Dict``:

* ``color``: the top-down colour image, ``Box(0, 255, (224, 224, 3), uint8)``;
* ``heightmap``: metres above the table, ``Box(0, CAMERA_HEIGHT, (224, 224), float32)`` (App. B.2: 224 x 224,
  2 mm a pixel);
* ``command``: the current goal step's command, ``Text`` of at most :data:`COMMAND_MAX_LENGTH` characters of
  :data:`COMMAND_CHARSET` (every template and paraphrase the project generates fits);
* ``held``: the block in the gripper, ``Discrete(1 + 8)``: 0 for none, ``1 + i`` for ``COLOR_NAMES[i]``. SPOT-Q's
  primitive follows the gripper (App. A.3), and the guided agent puts a wrong block back where it took it.

**Action** (:func:`action_space`): ``MultiDiscrete([4, 8, 56, 56])``, the integers ``(primitive, rotation,
row, col)`` of SPOT-Q's action grid (:class:`lgm_lite.spotq.policy.Action`): ``rotation`` ``k`` turns the
fingers to ``k * pi / 8``, and cell ``(row, col)`` of the 56 x 56 grid is executed at its centre heightmap pixel
``(4 row + 2, 4 col + 2)``. The primitives (:data:`PRIMITIVES`):

* ``grasp``;
* ``place_block``: place the held block with its centre over the pixel (the row policy's anchor);
* ``place_gripper``: place with the hand over the pixel (the stack policy's anchor, and a put-back's: the block
  goes down where it was grasped);
* ``refuse``: do nothing, for a command the agent cannot carry out; the turn counts and the command comes again
  in other words (the module notes of :mod:`lgm_lite.guide.trials`).
"""

from __future__ import annotations

import math
import string

import numpy as np

from lgm_lite.spotq.network import DOWNSAMPLE, NUM_ROTATIONS
from lgm_lite.world.camera import CAMERA_HEIGHT
from lgm_lite.world.colors import COLOR_NAMES

IMAGE_SIZE = 224
"""Pixels a side of the colour image and heightmap (App. B.2)."""
GRID = IMAGE_SIZE // DOWNSAMPLE
"""Cells a side of SPOT-Q's action grid (56)."""
PRIMITIVES = ("grasp", "place_block", "place_gripper", "refuse")
"""The action's first integer, by index."""
PLACE_ANCHORS = {"place_block": "block", "place_gripper": "gripper"}
"""What each place primitive puts over its pixel (``BlockWorld.place``'s ``anchor``)."""
COMMAND_MAX_LENGTH = 160
"""Characters in a command at most: the longest paraphrase drawn is under 90."""
COMMAND_CHARSET = string.ascii_letters + string.digits + " .,;:!?'-"
"""The characters a command may hold: letters in any case (Title and UPPER case paraphrases), digits and the
punctuation of the paraphrase grammar (:mod:`lgm_lite.commands.paraphrase`)."""
HELD_NONE = 0
"""``held`` with nothing in the gripper."""


def rotation_angle(rotation: int) -> float:
    """The finger angle of rotation index ``rotation``, as SPOT-Q's policy computes it (float32 ``k * pi / R``)."""
    return float(np.float32(rotation * math.pi / NUM_ROTATIONS))


def cell_pixel(row: int, col: int) -> tuple[int, int]:
    """The heightmap pixel at the centre of grid cell ``(row, col)`` (as :attr:`Action.pixel`)."""
    return row * DOWNSAMPLE + DOWNSAMPLE // 2, col * DOWNSAMPLE + DOWNSAMPLE // 2


def held_index(color: str | None) -> int:
    """``held``'s value for the block ``color`` in the gripper (None: :data:`HELD_NONE`)."""
    return HELD_NONE if color is None else 1 + COLOR_NAMES.index(color)


def held_color(index: int) -> str | None:
    """The colour that ``held``'s value ``index`` names (None for :data:`HELD_NONE`)."""
    return None if int(index) == HELD_NONE else COLOR_NAMES[int(index) - 1]


def observation_space():
    """The observation ``Dict`` (module notes)."""
    from gymnasium import spaces

    return spaces.Dict({
        "color": spaces.Box(0, 255, (IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8),
        "heightmap": spaces.Box(0.0, CAMERA_HEIGHT, (IMAGE_SIZE, IMAGE_SIZE), np.float32),
        "command": spaces.Text(COMMAND_MAX_LENGTH, min_length=1, charset=COMMAND_CHARSET),
        "held": spaces.Discrete(1 + len(COLOR_NAMES)),
    })  # fmt: skip


def action_space():
    """The action ``MultiDiscrete([4, 8, 56, 56])``: primitive, rotation, row, col (module notes)."""
    from gymnasium import spaces

    return spaces.MultiDiscrete([len(PRIMITIVES), NUM_ROTATIONS, GRID, GRID], dtype=np.int64)


def check_action(action) -> tuple[str, int, int, int]:
    """``(primitive name, rotation, row, col)`` of ``action``, or a ``ValueError`` naming the bad value and the
    expected range."""
    values = np.asarray(action)
    expected = (f"expected 4 integers (primitive 0-{len(PRIMITIVES) - 1}, rotation 0-{NUM_ROTATIONS - 1}, "
                f"row 0-{GRID - 1}, col 0-{GRID - 1})")  # fmt: skip
    if values.shape != (4,) or not (np.issubdtype(values.dtype, np.integer) or _whole(values)):
        raise ValueError(f"action {_short(action)} is not 4 integers; {expected}")
    primitive, rotation, row, col = (int(v) for v in values)
    for name, value, size in (("primitive", primitive, len(PRIMITIVES)), ("rotation", rotation, NUM_ROTATIONS),
                              ("row", row, GRID), ("col", col, GRID)):  # fmt: skip
        if not 0 <= value < size:
            hint = f" ({', '.join(f'{i}: {p}' for i, p in enumerate(PRIMITIVES))})" if name == "primitive" else ""
            raise ValueError(f"action {name} {value} is off the grid; expected 0-{size - 1}{hint}")
    return PRIMITIVES[primitive], rotation, row, col


def _whole(values: np.ndarray) -> bool:
    """Whether a float array holds whole numbers only."""
    return np.issubdtype(values.dtype, np.floating) and bool(np.all(np.isfinite(values))) and bool(
        np.all(values == np.round(values)))  # fmt: skip


def _short(value) -> str:
    text = repr(np.asarray(value).tolist()) if isinstance(value, np.ndarray) else repr(value)
    return text if len(text) <= 80 else text[:60] + "..." + text[-15:]
