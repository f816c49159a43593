"""Where a row starts beside a lone block: lgm_lite's convention for recording the rows data (§4.1, §5.1).

"Move the *a* block next to the *b* block" names no side, so the reference place of a rows
example is the side that the recording policy chose, and IES (§5.1) scores a masker against it.

* When *b* already has a row neighbour, the row is extended on the side away from it, and
  the image shows which side that is.
* When *b* stands **alone**, any side starts a row. Left to itself, SPOT-Q picks among them by
  habits of its network in the image frame (mostly above or to the right of *b*). The four
  flips of §4.1 spread such a habit over all four sides, so no masker can learn it, and on
  the paper's rows IES these cases sat at the floor of a side-blind guess
  (``masker row-sides`` measured 1.22 against a floor of 1.34, 17 of the 46 test examples).

``commands build --row-start centre`` (an option; the default, ``policy``, keeps SPOT-Q's own
choice, as the paper did) keeps a place beside a lone *b* to the cells on *b*'s **face towards
the workspace centre** (the side with the most room), and SPOT-Q chooses the pixel and angle
within them, greedily or, when it explores, at random, as it would anywhere. The workspace
centre is the image centre, which the four flips leave where it is, so the flipped examples
obey the same rule and it can be read from the image.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lgm_lite.world.geometry import Workspace
from lgm_lite.world.scene import BlockState

ROW_STARTS: tuple[str, ...] = ("policy", "centre")
"""Where a row begun beside a lone block goes: where SPOT-Q puts it, or on the block's face towards the centre."""
NEIGHBOUR_RADIUS = 0.08
"""A block whose centre lies within 8 cm of *b*'s (a gap of at most 3 cm) is in *b*'s row."""
START_RADIUS = 0.09
"""The cells beside *b* that a row start may use: centres at most this far (m) from *b*'s centre,
the recorder's ``NEXT_TO_DISTANCE``."""


def is_lone(states: Sequence[BlockState], b: int, exclude: int, workspace: Workspace | None = None) -> bool:
    """Whether block ``b`` has no other block in view (besides ``exclude``, the block being moved) within
    :data:`NEIGHBOUR_RADIUS`."""
    ws = workspace or Workspace()
    centre = states[b].position[:2]
    return not any(
        i not in (b, exclude) and ws.contains(*s.position[:2]) and math.dist(s.position[:2], centre) <= NEIGHBOUR_RADIUS
        for i, s in enumerate(states)
    )


def centre_face(state: BlockState, workspace: Workspace | None = None) -> np.ndarray:
    """The unit outward normal (world x, y) of the vertical face of ``state`` that looks most towards the
    workspace centre."""
    ws = workspace or Workspace()
    towards = np.array([ws.center_x, ws.center_y]) - np.asarray(state.position[:2])
    turns = state.yaw + np.arange(4) * math.pi / 2
    normals = np.stack([np.cos(turns), np.sin(turns)], axis=1)
    return normals[int(np.argmax(normals @ towards))]


def face_cells(
    state: BlockState, face: np.ndarray, side: int, stride: int, workspace: Workspace | None = None
) -> np.ndarray:
    """``(side, side)`` booleans over a grid of cells ``stride`` heightmap pixels wide: the cells whose centre
    lies within :data:`START_RADIUS` of the block and in the 90-degree wedge that ``face`` looks out on."""
    ws = workspace or Workspace()
    xs, ys = (grid[stride // 2 :: stride, stride // 2 :: stride][:side, :side] for grid in ws.pixel_grid())
    dx, dy = xs - state.position[0], ys - state.position[1]
    along = dx * face[0] + dy * face[1]
    across = -dx * face[1] + dy * face[0]
    return (along > np.abs(across)) & (np.hypot(dx, dy) <= START_RADIUS)
