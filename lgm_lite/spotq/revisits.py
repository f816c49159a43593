"""Breaking the greedy loop: do not repeat an action from a scene that has been seen before.

A greedy policy is a function of what it sees. When an action leaves the
scene as it was, for example a block picked up and set down where it lay, the
policy sees the same image and chooses the same action again. The trial then
loops until Good Robot's 30-action limit. All 11 failed trials of the shipped row
policy at plain greedy were such loops (docs/spotq.md).

:class:`RevisitMemory` is lgm_lite's addition to the test protocol. It is not
part of Good Robot. Within one trial it keeps, per primitive (and per
command, for guided trials), a summary of each scene (its blocks) and the
action cell chosen in it. When a later observation shows the same scene, the cells chosen there
before, and their neighbours, are removed from the argmax. So the policy takes
its next-best action instead of repeating one it already knows leads back here.
Scenes are compared by the blocks segmented from the colour image and
heightmap the robot sees (:func:`visible_blocks`), never by the simulator's
state, and nothing changes in a trial that does not revisit a scene.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field

import numpy as np

from lgm_lite.spotq.segments import block_centres, segment_blocks, segment_means
from lgm_lite.world.camera import Observation
from lgm_lite.world.geometry import PIXEL_SIZE

POSITION_TOLERANCE = 0.01
"""Two observations show the same scene when they hold the same blocks, each within this (m) of
where it was, ..."""
HEIGHT_TOLERANCE = 0.01
"""... at the same height (m) ..."""
COLOR_TOLERANCE = 30
"""... and of the same colour (no mean RGB channel differing by more than this, of 255). A block
turned on the spot counts as unmoved: where it lies matters for a row or a stack, not its yaw."""
AVOID_RADIUS = 2
"""Cells (at the Q maps' resolution, 8 mm each) around a remembered choice that are avoided too."""


def visible_blocks(obs: Observation, segments: np.ndarray | None = None) -> np.ndarray:
    """One row per block seen from above: centroid (m, in image axes), mean height (m) and mean RGB.

    ``segments`` is :func:`~lgm_lite.spotq.segments.segment_blocks` of ``obs``, when already computed.
    """
    segments = segment_blocks(obs.color, obs.depth) if segments is None else segments
    centres = block_centres(segments) * PIXEL_SIZE
    heights = segment_means(segments, obs.depth)[:, None]
    return np.concatenate([centres, heights, segment_means(segments, obs.color)], axis=1).reshape(-1, 6)


def without(mask: np.ndarray, avoid: np.ndarray | None) -> np.ndarray:
    """``mask`` less the ``avoid`` cells (from :meth:`RevisitMemory.avoid`), unless that would leave no cell."""
    if avoid is None or not (mask & ~avoid).any():
        return mask
    return mask & ~avoid


def same_scene(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two :func:`visible_blocks` summaries show the same blocks in the same places.

    An empty view (every block in hand or out of sight) is never "the same": it says nothing about where things are.
    """
    if len(a) != len(b) or not len(a):
        return False
    unmatched = list(range(len(b)))
    for block in a:
        near = [j for j in unmatched
                if np.hypot(*(block[:2] - b[j, :2])) <= POSITION_TOLERANCE
                and abs(block[2] - b[j, 2]) <= HEIGHT_TOLERANCE
                and np.abs(block[3:] - b[j, 3:]).max() <= COLOR_TOLERANCE]  # fmt: skip
        if not near:
            return False
        unmatched.remove(near[0])
    return True


@dataclass
class RevisitMemory:
    """The scenes seen in one trial and the cells chosen in them, to avoid repeating a choice."""

    radius: int = AVOID_RADIUS
    _seen: list[tuple[Hashable, np.ndarray, int, int]] = field(default_factory=list)
    _last: tuple[Observation, np.ndarray] | None = None

    def forget(self) -> None:
        """Start a new trial."""
        self._seen.clear()
        self._last = None

    def _summary(self, obs: Observation, segments: np.ndarray | None) -> np.ndarray:
        """:func:`visible_blocks` of ``obs``, computed once for the ``avoid`` and ``record`` of one step."""
        if self._last is None or self._last[0] is not obs:
            self._last = (obs, visible_blocks(obs, segments))
        return self._last[1]

    def record(self, obs: Observation, key: Hashable, row: int, col: int, segments: np.ndarray | None = None) -> None:
        """Remember that cell (``row``, ``col``) was chosen in ``obs`` under ``key`` (the primitive, say).

        ``segments``, when given, is ``obs``'s :func:`~lgm_lite.spotq.segments.segment_blocks` (saves segmenting again).
        """
        self._seen.append((key, self._summary(obs, segments), row, col))

    def avoid(
        self, obs: Observation, key: Hashable, shape: tuple[int, int], segments: np.ndarray | None = None
    ) -> np.ndarray | None:
        """Cells of a ``shape`` grid chosen before in this scene under ``key``, with their neighbours; None if none."""
        here = self._summary(obs, segments)  # kept for this step's record
        chosen = [(r, c) for k, seen, r, c in self._seen if k == key and same_scene(seen, here)]
        if not chosen:
            return None
        rows, cols = np.indices(shape)
        banned = np.zeros(shape, dtype=bool)
        for r, c in chosen:
            banned |= (np.abs(rows - r) <= self.radius) & (np.abs(cols - c) <= self.radius)
        return banned
