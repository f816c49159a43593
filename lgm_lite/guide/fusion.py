"""Combining the masker's masks with SPOT-Q's Q maps: Q' = M ⊙ Q (§5.1, App. B.1).

The masker says *where* to act, SPOT-Q *how*. App. B.1 turns a predicted mask
into a binary mask M in one of two ways:

* **block selection** (grasps, and places when stacking): take the argmax of the
  mask, ``s* = argmax M``; a Transformer's mask is constant over a patch, so that
  is a whole patch of tied pixels. Intersect it with the common-sense mask (only
  pixels on a block) and keep the *single block* with the highest mask value,
  then fill M over that block's pixels. Blocks are segmented from the
  observation alone (:func:`~lgm_lite.spotq.segments.segment_blocks`), never from the simulator's ids.
  lgm_lite then keeps only the inner part of the chosen block's top face
  (:data:`BLOCK_MARGIN` from its edge). The gripper holds a block where it
  took it, so a grasp near an edge carries the block off-centre and the place
  sets it down off its target by as much; and a block set down near the edge
  of the one below falls off. SPOT-Q's own argmax lands about 1.2 cm from a
  block's centre, which a stack of four does not survive for long.
* **thresholding** (places when making rows): M = (mask > threshold) ∩ the
  common-sense mask (any empty location). lgm_lite reads "empty location" as a
  spot where a whole block fits beside its neighbours: the set-down block's
  centre at least 3.5 cm and at most 5 cm from the nearest block pixel, the band
  SPOT-Q's row policy was trained to place in (``ROW_GAP_BAND`` in
  :mod:`lgm_lite.spotq.policy`). A pixel that is merely off a block may lie a
  millimetre from a neighbour, and a block set down there lands on it. As for
  grasps, only the inner part of the thresholded mask is kept
  (:data:`ROW_PLACE_MARGIN` from its edge) when any of it lies in the band: a
  predicted place mask is a block's footprint, and its centre is where the
  block's centre should go; a place near the footprint's edge can leave the
  row's line by more than the 2 cm a row allows. When no
  pixel there passes the threshold, M is the part of that band nearest to the
  block the place mask points at (:func:`row_place_mask`).
* **room to finish the row** (lgm_lite's addition; guided trials, which know
  the row's length, and a masker, not RL only): a row place is kept only if
  it continues the line of *b*'s row and the blocks still to come fit beyond
  it, in view and on free table (:func:`row_room`). The commands name
  neighbours in goal order, so the first place fixes the direction in which
  the whole row grows; begun towards the image's edge, the row cannot be
  finished whatever the masks say. The row-place candidates above are tried
  in order and the first with such a place wins (:func:`roomy_row_place`), so a
  mask sure of a side without room gives way to the band beside its block.

M is then applied to every rotation of the chosen primitive's Q map and the
action is the argmax of Q'. Q-values can be negative, and a 0 outside M would
then beat every allowed action, so the product is taken as "-inf outside M"
(:func:`masked_q`): the same argmax as M ⊙ Q whenever Q > 0, and the only
reading of it that never acts outside M. "RL only" is the all-ones mask, which
leaves SPOT-Q with its own common-sense mask.

Everything is decided on SPOT-Q's 56 x 56 action grid: a cell is in M when its
centre pixel (the 224-pixel point the arm goes to, as :class:`SpotQPolicy` does)
is. The 224 x 224 masks are kept for plots.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from lgm_lite.spotq.masks import BLOCK_PRESENT_HEIGHT, action_mask
from lgm_lite.spotq.network import DOWNSAMPLE
from lgm_lite.spotq.policy import ROW_GAP_BAND, Action
from lgm_lite.spotq.revisits import without
from lgm_lite.spotq.segments import block_centres, segment_blocks
from lgm_lite.world.geometry import PIXEL_SIZE
from lgm_lite.world.tasks import ROW_DISTANCE, ROW_SEPARATION

ROW_PLACE_THRESHOLD = 0.5
"""Rows: a place pixel is allowed when the masker's probability of "act here" exceeds this (its argmax class)."""
BLOCK_MARGIN = 8
"""Grasps and stack places: pixels (1.6 cm) kept clear of the edge of the chosen block's top face (module notes)."""
EDGE_MARGIN = 0.03
"""Row places: a set-down block's centre stays this far (m) inside the image, so all of it stays in view."""
ROW_PLACE_MARGIN = 8
"""Row places: pixels kept clear of the thresholded place mask's edge (its inner part, where the centre goes)."""
ROW_LINE_TOLERANCE = 0.01
"""Rows (:func:`row_room`): a place that extends a row keeps its centre this close (m) to the row's line."""
ROW_SLOT_CLEARANCE = 0.8
"""Rows (:func:`row_room`): a slot still to be filled is blocked by a block centre nearer than this many spacings."""
PRIMITIVES = ("grasp", "place")


# -- M from a predicted mask ------------------------------------------------------------------------
def argmax_patch(mask: np.ndarray, allowed: np.ndarray | None = None, atol: float = 1e-6) -> np.ndarray:
    """``s* = argmax M``: every pixel tied with the maximum (a whole patch for a Transformer), over ``allowed``."""
    scores = np.asarray(mask, dtype=np.float64)
    if allowed is not None:
        scores = np.where(allowed, scores, -np.inf)
    best = scores.max()
    if not np.isfinite(best):
        return np.zeros(scores.shape, dtype=bool)
    return scores >= best - atol


def select_block(mask: np.ndarray, segments: np.ndarray, allowed: np.ndarray) -> int | None:
    """App. B.1's block selection: the one block under ``argmax M`` ∩ common-sense with the highest mask value.

    The argmax patch is taken over the whole image; when it covers no allowed
    pixel (the model pointed at empty table), over the allowed pixels instead.
    Within a patch every pixel ties, so a block's value is the mask's *total*
    over the block's own pixels (its mean would favour a sliver of a lower
    block that peeks out from under a stack's top and lies wholly inside the
    patch); ties go to the block with most pixels in the patch. Returns the
    segment label, or None when no allowed block pixel exists.
    """
    candidates_at = allowed & (segments >= 0)
    if not candidates_at.any():
        return None
    patch = argmax_patch(mask) & candidates_at
    if not patch.any():
        patch = argmax_patch(mask, candidates_at)
    labels = np.unique(segments[patch])
    flat_mask = np.asarray(mask, dtype=np.float64).ravel()
    flat_seg = segments.ravel()
    sums = np.bincount(flat_seg[flat_seg >= 0], weights=flat_mask[flat_seg >= 0], minlength=segments.max() + 1)
    in_patch = np.bincount(segments[patch], minlength=segments.max() + 1)
    key = [(sums[k], in_patch[k]) for k in labels]
    return int(labels[max(range(len(labels)), key=lambda i: key[i])])


def block_mask(mask: np.ndarray, segments: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Binary M filled over the selected block's pixels (all false if there is no block)."""
    label = select_block(mask, segments, allowed)
    if label is None:
        return np.zeros(segments.shape, dtype=bool)
    return (segments == label) & allowed


def erode(mask: np.ndarray, pixels: int) -> np.ndarray:
    """Binary erosion by ``pixels`` (4-neighbour steps): what stays at least that far inside ``mask``."""
    out = np.asarray(mask, dtype=bool).copy()
    for _ in range(pixels):
        inner = out.copy()
        inner[1:] &= out[:-1]
        inner[:-1] &= out[1:]
        inner[:, 1:] &= out[:, :-1]
        inner[:, :-1] &= out[:, 1:]
        inner[0], inner[-1], inner[:, 0], inner[:, -1] = False, False, False, False
        out = inner
    return out


def threshold_mask(mask: np.ndarray, allowed: np.ndarray, threshold: float = ROW_PLACE_THRESHOLD) -> np.ndarray:
    """Binary M = (mask > threshold) ∩ allowed; if that is empty, the argmax patch over ``allowed``."""
    binary = (np.asarray(mask) > threshold) & allowed
    if binary.any() or not allowed.any():
        return binary
    return argmax_patch(mask, allowed) & allowed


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
       (§4.1; :mod:`lgm_lite.commands.recording`);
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
    present = np.asarray(depth) > BLOCK_PRESENT_HEIGHT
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


def mask_method(task: str, primitive: str) -> str:
    """App. B.1: ``"threshold"`` for row places, ``"block"`` for everything else."""
    if primitive not in PRIMITIVES:
        raise ValueError(f"unknown primitive {primitive!r}; expected 'grasp' or 'place'")
    return "threshold" if (task == "row" and primitive == "place") else "block"


def language_mask(
    mask: np.ndarray | None,
    color: np.ndarray,
    depth: np.ndarray,
    primitive: str,
    task: str,
    segments: np.ndarray | None = None,
) -> np.ndarray:
    """Binary M at 224 x 224 for ``primitive`` from a predicted probability mask (None: RL only, all ones).

    ``task`` is SPOT-Q's (``"stack"`` or ``"row"``); M always lies inside the common-sense mask.
    """
    allowed = action_mask(depth, primitive, task)
    if mask is None:
        return allowed
    if mask_method(task, primitive) == "threshold":
        return row_place_mask(mask, color, depth, allowed, segments)
    if segments is None:
        segments = segment_blocks(color, depth)
    chosen = block_mask(mask, segments, allowed)
    inner = erode(chosen, BLOCK_MARGIN)
    return inner if inner.any() else chosen


# -- the action grid and Q' ---------------------------------------------------------------------------
def to_action_grid(mask: np.ndarray, factor: int = DOWNSAMPLE) -> np.ndarray:
    """A 224 x 224 mask on SPOT-Q's 56 x 56 grid: a cell is in when the pixel it acts at (its centre) is.

    A mask that covers pixels but no cell centre (a sliver) keeps every cell it overlaps instead.
    """
    mask = np.asarray(mask, dtype=bool)
    c = factor // 2
    small = mask[c::factor, c::factor]
    if small.any() or not mask.any():
        return small
    h, w = mask.shape
    return mask.reshape(h // factor, factor, w // factor, factor).any(axis=(1, 3))


def upsample(grid: np.ndarray, factor: int) -> np.ndarray:
    """Nearest-neighbour upsampling of the last two axes (R: each value copied to its pixels)."""
    return np.repeat(np.repeat(grid, factor, axis=-2), factor, axis=-1)


def masked_q(q: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Q' = M ⊙ Q over every rotation, with -inf (not 0) outside M: ``q`` (R, n, n), ``mask`` (n, n)."""
    return np.where(np.asarray(mask, dtype=bool)[None], q, -np.inf)


@dataclass
class Fusion:
    """One fused decision: the masks, the Q maps, Q' and the action, for one primitive."""

    primitive: str
    method: str
    """``"block"``, ``"threshold"`` or ``"rl-only"``."""
    predicted: np.ndarray | None
    """The masker's probability of "act here", 224 x 224 (None for RL only)."""
    common_sense: np.ndarray
    """SPOT-Q's common-sense mask, 224 x 224."""
    mask: np.ndarray
    """Binary M, 224 x 224 (inside the common-sense mask)."""
    grid_mask: np.ndarray
    """M on the 56 x 56 action grid."""
    q: np.ndarray
    """The primitive's Q maps, (R, 56, 56)."""
    q_fused: np.ndarray
    """Q' = M ⊙ Q, (R, 56, 56), -inf outside M."""
    action: Action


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


def fuse(
    q: np.ndarray,
    color: np.ndarray,
    depth: np.ndarray,
    primitive: str,
    task: str,
    predicted: np.ndarray | None,
    angles: np.ndarray,
    segments: np.ndarray | None = None,
    row_goal: int | None = None,
    avoid: np.ndarray | None = None,
) -> Fusion:
    """Q' = M ⊙ Q and its argmax for ``primitive``, from SPOT-Q's ``q`` (R, 2, 56, 56) and a predicted mask.

    ``predicted`` None is RL only (M = all ones, i.e. only SPOT-Q's common-sense mask).
    ``row_goal``, the length of the row being built when it is known (guided
    trials), keeps a masker's row places to those that leave room to finish it
    (:func:`row_room`); RL only is left as it is.
    If M holds no action cell at all, M falls back to the common-sense mask, and
    if that is empty too, to every cell (as :meth:`SpotQPolicy.choose` does).
    ``avoid`` (cells chosen before in the same scene, :class:`~lgm_lite.spotq.revisits.RevisitMemory`)
    is then removed from M, unless that would leave no cell. With block selection M is often
    one block's inner face, all of it inside the avoided square; the choice then stands.
    """
    channel = PRIMITIVES.index(primitive)
    maps = np.asarray(q)[:, channel]
    common = action_mask(depth, primitive, task)
    needs_room = row_goal is not None and predicted is not None and mask_method(task, primitive) == "threshold"
    if needs_room and segments is None:
        segments = segment_blocks(color, depth)
    if needs_room:
        mask, grid = roomy_row_place(predicted, color, depth, common, segments, row_goal)
    else:
        mask = language_mask(predicted, color, depth, primitive, task, segments)
        grid = to_action_grid(mask)
    if not grid.any():
        grid = to_action_grid(common)
    if not grid.any():
        grid = np.ones(maps.shape[1:], dtype=bool)
    grid = without(grid, avoid)
    fused = masked_q(maps, grid)
    k, r, c = (int(v) for v in np.unravel_index(int(np.argmax(fused)), fused.shape))
    method = "rl-only" if predicted is None else mask_method(task, primitive)
    action = Action(primitive, k, r, c, float(angles[k]), float(maps[k, r, c]), explored=False)
    return Fusion(primitive, method, predicted, common, mask, grid, maps, fused, action)
