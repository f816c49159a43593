"""lgm_lite's own rules for row places, on top of App. B.1's thresholding (:mod:`lgm_lite.guide.fusion`).

* **the common-sense mask's "empty location"**: App. B.1's thresholding keeps
  M = (mask > threshold) ∩ any empty location. lgm_lite reads "empty location" as a
  spot where a whole block fits beside its neighbours: the set-down block's
  centre at least 3.5 cm and at most 5 cm from the nearest block pixel, the band
  SPOT-Q's row policy was trained to place in (``ROW_GAP_BAND`` in
  :mod:`lgm_lite.spotq.policy`; :func:`row_place_band`). A pixel that is merely off a block may lie a
  millimetre from a neighbour, and a block set down there lands on it. As for
  grasps, only the inner part of the thresholded mask is kept
  (:data:`ROW_PLACE_MARGIN` from its edge) when any of it lies in the band: a
  predicted place mask is a block's footprint, and its centre is where the
  block's centre should go; a place near the footprint's edge can leave the
  row's line by more than the 2 cm a row allows. When no
  pixel there passes the threshold, M is the part of that band nearest to the
  block the place mask points at (:func:`row_place_mask`).
* **room to finish the row** (guided trials, which know the row's length, and a
  masker, not RL only): a row place is kept only if
  it continues the line of *b*'s row and the blocks still to come fit beyond
  it, in view and on free table (:func:`row_room`). The commands name
  neighbours in goal order, so the first place fixes the direction in which
  the whole row grows; begun towards the image's edge, the row cannot be
  finished whatever the masks say. The row-place candidates above are tried
  in order and the first with such a place wins (:func:`roomy_row_place`), so a
  mask sure of a side without room gives way to the band beside its block.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from lgm_lite.guide.binary_masks import (
    ROW_PLACE_THRESHOLD,
    erode,
    select_block,
    threshold_mask,
    to_action_grid,
    upsample,
)
from lgm_lite.spotq.masks import BLOCK_PRESENT_HEIGHT
from lgm_lite.spotq.network import DOWNSAMPLE
from lgm_lite.spotq.policy import ROW_GAP_BAND
from lgm_lite.spotq.segments import block_centres, segment_blocks
from lgm_lite.world.geometry import PIXEL_SIZE
from lgm_lite.world.tasks import ROW_DISTANCE, ROW_SEPARATION

EDGE_MARGIN = 0.03
"""Row places: a set-down block's centre stays this far (m) inside the image, so all of it stays in view."""
ROW_PLACE_MARGIN = 8
"""Row places: pixels kept clear of the thresholded place mask's edge (its inner part, where the centre goes)."""
ROW_LINE_TOLERANCE = 0.01
"""Rows (:func:`row_room`): a place that extends a row keeps its centre this close (m) to the row's line."""
ROW_SLOT_CLEARANCE = 0.8
"""Rows (:func:`row_room`): a slot still to be filled is blocked by a block centre nearer than this many spacings."""


def block_distance(present: np.ndarray) -> np.ndarray:
    """Distance (m) from each pixel to the nearest pixel of ``present`` (inf if there is none), at 224 x 224.

    Measured from the boundary pixels of ``present`` only, on a grid subsampled 2 x 2 and repeated back.
    """
    present = np.asarray(present, dtype=bool)
    inner = present.copy()
    inner[1:-1, 1:-1] = (
        present[1:-1, 1:-1] & present[:-2, 1:-1] & present[2:, 1:-1] & present[1:-1, :-2] & present[1:-1, 2:]
    )
    rows, cols = np.nonzero(present & ~inner)
    h, w = present.shape
    if not len(rows):
        return np.full((h, w), np.inf)
    rr, cc = np.mgrid[0:h:2, 0:w:2]
    d2 = np.full(rr.shape, np.inf)
    for start in range(0, len(rows), 256):
        r, c = rows[start : start + 256], cols[start : start + 256]
        d2 = np.minimum(d2, ((rr[..., None] - r) ** 2 + (cc[..., None] - c) ** 2).min(axis=-1))
    distance = upsample(np.sqrt(d2), 2)[:h, :w] * PIXEL_SIZE
    return np.where(present, 0.0, distance)


def row_place_band(depth: np.ndarray, band: tuple[float, float] = ROW_GAP_BAND) -> np.ndarray:
    """Row places where a block fits beside a neighbour: ``band[0] <= distance to the nearest block <= band[1]``,
    and the whole block stays in view (its centre :data:`EDGE_MARGIN` inside the image's edge)."""
    distance = block_distance(np.asarray(depth) > BLOCK_PRESENT_HEIGHT)
    inside = np.zeros(distance.shape, dtype=bool)
    m = int(round(EDGE_MARGIN / PIXEL_SIZE))
    inside[m:-m, m:-m] = True
    return (distance >= band[0]) & (distance <= band[1]) & inside


def row_place_candidates(
    mask: np.ndarray, color: np.ndarray, depth: np.ndarray, allowed: np.ndarray, segments: np.ndarray | None = None
) -> Iterator[np.ndarray]:
    """The binary row-place masks M to try, best first; :func:`row_place_mask` takes the first non-empty one.

    1. the thresholded mask's inner part, where a block fits beside a neighbour (the band);
    2. the whole thresholded mask, in the band;
    3. when no pixel there passes the threshold (the masker is unsure where beside
       its block to go): the part of the band whose nearest block is the one the
       place mask points at (chosen as for grasps). "Next to *b*" in the template
       data means that *b* is the nearest block to where the block was set down
       (§4.1; :mod:`lgm_lite.commands.pairs`);
    4. the plain threshold over ``allowed``.

    A guided trial that knows its row's length keeps, of each candidate, the places that leave room to
    finish the row (:func:`row_room`), and moves on to the next candidate when none is left.
    """
    band = row_place_band(depth) & allowed
    above = np.asarray(mask) > ROW_PLACE_THRESHOLD
    for region in (erode(above, ROW_PLACE_MARGIN), above):
        yield region & band
    if segments is None:
        segments = segment_blocks(color, depth)
    present = np.asarray(depth) > BLOCK_PRESENT_HEIGHT  # blocks, and the robot, which a row place avoids too
    label = select_block(mask, segments, present)
    if label is not None:
        to_b = block_distance(segments == label)
        yield band & (to_b <= ROW_GAP_BAND[1]) & (to_b <= block_distance(present & (segments != label)))
    yield threshold_mask(mask, allowed)


def row_place_mask(
    mask: np.ndarray, color: np.ndarray, depth: np.ndarray, allowed: np.ndarray, segments: np.ndarray | None = None
) -> np.ndarray:
    """Binary M for a row place: the first non-empty of :func:`row_place_candidates` (else an empty M)."""
    candidates = row_place_candidates(mask, color, depth, allowed, segments)
    return next((c for c in candidates if c.any()), np.zeros_like(allowed, dtype=bool))


def row_room(cells: np.ndarray, segments: np.ndarray, goal_length: int, factor: int = DOWNSAMPLE) -> np.ndarray:
    """The row places of ``cells`` (an action-grid mask) from which a row of ``goal_length`` can still be finished.

    lgm_lite's addition to App. B.1, for guided rows only. Commands name
    neighbours in goal order, so the block set down next to *b* (its nearest
    block) fixes the row's direction d, from *b* to the new block, and every
    later block goes further along d. A place is kept when

    * when *b* already has a row neighbour, it continues that row's line
      beyond *b* (within :data:`ROW_LINE_TOLERANCE` of it; a row allows 2 cm), and
    * the blocks still to come after it, at the same spacing along d, all fit
      in view (their centres :data:`EDGE_MARGIN` inside the image) on free table
      (no block's centre within :data:`ROW_SLOT_CLEARANCE` of a spacing).

    Without it a row begun towards the image's edge, or towards a block that
    stays put until the last command, cannot be finished whatever the masks
    say. The result may be empty; with no block in view every cell is kept.
    :func:`roomy_row_place` decides what to do when nothing is kept.
    """
    centres = block_centres(segments)
    picked = np.argwhere(cells)
    if not len(centres) or not len(picked):
        return np.asarray(cells, dtype=bool)
    keep = np.zeros_like(cells, dtype=bool)
    for r, c in picked:
        place = np.array([r * factor + factor // 2, c * factor + factor // 2], dtype=np.float64)
        keep[r, c] = _row_can_finish(place, centres, segments.shape, goal_length)
    return keep


def _row_can_finish(place: np.ndarray, centres: np.ndarray, shape: tuple[int, int], goal_length: int) -> bool:
    """:func:`row_room`'s test for one place (pixel coordinates), given the block centres (pixels)."""
    b = centres[int(np.argmin(np.linalg.norm(centres - place, axis=1)))]
    step = place - b
    if not step.any():
        return False
    behind = _blocks_behind(b, step, centres)
    if behind is None:
        return False
    margin = EDGE_MARGIN / PIXEL_SIZE
    h, w = shape
    clearance = ROW_SLOT_CLEARANCE * float(np.linalg.norm(step))
    for j in range(1, goal_length - (behind + 2) + 1):
        q = place + step * j
        if not (margin <= q[0] <= h - 1 - margin and margin <= q[1] <= w - 1 - margin):
            return False
        if np.linalg.norm(centres - q, axis=1).min() < clearance:
            return False
    return True


def _blocks_behind(b: np.ndarray, step: np.ndarray, centres: np.ndarray) -> int | None:
    """How many blocks stand in line behind *b* for a place at ``b + step``; None if the place leaves b's row.

    *b*'s row neighbours are the blocks within a row's separation (8 cm) of it.
    With none, the place begins a row (0 behind). Otherwise it must continue the
    line from one of them through *b* (its centre within :data:`ROW_LINE_TOLERANCE`
    of that line, beyond *b*); the blocks behind are counted along that line.
    """
    gaps = np.linalg.norm(centres - b, axis=1)
    neighbours = centres[(gaps > 1.0) & (gaps <= ROW_SEPARATION / PIXEL_SIZE)]
    if not len(neighbours):
        return 0
    for n in neighbours:
        spacing = b - n
        direction = spacing / float(np.linalg.norm(spacing))
        along = float(step @ direction)
        if along <= 0 or float(np.linalg.norm(step - direction * along)) > ROW_LINE_TOLERANCE / PIXEL_SIZE:
            continue
        behind, last = 1, n
        while behind < len(centres):
            further = np.linalg.norm(centres - (last - spacing), axis=1)
            if further.min() > ROW_DISTANCE / PIXEL_SIZE:
                break
            last, behind = centres[int(np.argmin(further))], behind + 1
        return behind
    return None


def roomy_row_place(predicted: np.ndarray, color: np.ndarray, depth: np.ndarray, allowed: np.ndarray,
                    segments: np.ndarray, row_goal: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """M (224 x 224) and its action grid for a row place that leaves room for a row of ``row_goal``.

    The first of :func:`row_place_candidates` with a place that :func:`row_room` keeps, narrowed to
    those places; when none has one, the first non-empty candidate as it is (the row cannot be
    finished from any of them). So a confident place mask on a side without room gives way to the
    band beside the block it points at.
    """
    fallback = None
    for candidate in row_place_candidates(predicted, color, depth, allowed, segments):
        grid = to_action_grid(candidate)
        if not grid.any():
            continue
        roomy = row_room(grid, segments, row_goal)
        if roomy.any():
            return candidate & upsample(roomy, DOWNSAMPLE), roomy
        if fallback is None:
            fallback = (candidate, grid)
    if fallback is None:
        h, w = allowed.shape
        return np.zeros((h, w), dtype=bool), np.zeros((h // DOWNSAMPLE, w // DOWNSAMPLE), dtype=bool)
    return fallback
