"""Combining the masker's masks with SPOT-Q's Q maps: Q' = M ⊙ Q (§5.1, App. B.1).

The masker says *where* to act, SPOT-Q *how*. App. B.1 turns a predicted mask
into a binary mask M in one of two ways (:mod:`lgm_lite.guide.binary_masks`):

* **block selection** (grasps, and places when stacking): ``s* = argmax M``
  intersected with the common-sense mask (only pixels on a block); M is the
  *single block* under it with the highest mask value. Blocks are segmented
  from the observation alone, never from the simulator's ids.
  lgm_lite then keeps only the inner part of the chosen block's top face
  (:data:`BLOCK_MARGIN` from its edge). The gripper holds a block where it
  took it, so a grasp near an edge carries the block off-centre and the place
  sets it down off its target by as much; and a block set down near the edge
  of the one below falls off. SPOT-Q's own argmax lands about 1.2 cm from a
  block's centre, which a stack of four does not survive for long.
* **thresholding** (places when making rows): M = (mask > threshold) ∩ the
  common-sense mask (any empty location). lgm_lite reads "empty location" as a
  spot where a whole block fits beside its neighbours, and keeps the inner part
  of the thresholded mask there (:mod:`lgm_lite.guide.row_rules`, :func:`row_place_mask`).
* **room to finish the row** (lgm_lite's addition; guided trials, which know
  the row's length, and a masker, not RL only): a row place is kept only if
  it continues the line of *b*'s row and the blocks still to come fit beyond
  it, in view and on free table (:mod:`lgm_lite.guide.row_rules`, :func:`row_room`
  and :func:`roomy_row_place`).

M is then applied to every rotation of the chosen primitive's Q map and the
action is the argmax of Q' (this module: :func:`language_mask`, :func:`masked_q`,
:func:`fuse`). Q-values can be negative, and a 0 outside M would
then beat every allowed action, so the product is taken as "-inf outside M"
(:func:`masked_q`): the same argmax as M ⊙ Q whenever Q > 0, and the only
reading of it that never acts outside M. "RL only" is the all-ones mask, which
leaves SPOT-Q with its own common-sense mask.

Everything is decided on SPOT-Q's 56 x 56 action grid: a cell is in M when its
centre pixel (the 224-pixel point the arm goes to, as :class:`SpotQPolicy` does)
is. The 224 x 224 masks are kept for plots.

The functions and constants of :mod:`~lgm_lite.guide.binary_masks` and
:mod:`~lgm_lite.guide.row_rules` are re-exported here, so ``from lgm_lite.guide.fusion import ...``
works as before they moved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lgm_lite.guide.binary_masks import (
    BLOCK_MARGIN,
    ROW_PLACE_THRESHOLD,
    argmax_patch,
    block_mask,
    erode,
    select_block,
    threshold_mask,
    to_action_grid,
    upsample,
)
from lgm_lite.guide.row_rules import (
    EDGE_MARGIN,
    ROW_LINE_TOLERANCE,
    ROW_PLACE_MARGIN,
    ROW_SLOT_CLEARANCE,
    block_distance,
    roomy_row_place,
    row_place_band,
    row_place_candidates,
    row_place_mask,
    row_room,
)
from lgm_lite.spotq.masks import action_mask
from lgm_lite.spotq.policy import Action
from lgm_lite.spotq.revisits import without
from lgm_lite.spotq.segments import segment_blocks

__all__ = [
    "BLOCK_MARGIN",
    "EDGE_MARGIN",
    "PRIMITIVES",
    "RULES",
    "ROW_LINE_TOLERANCE",
    "ROW_PLACE_MARGIN",
    "ROW_PLACE_THRESHOLD",
    "ROW_SLOT_CLEARANCE",
    "Fusion",
    "argmax_patch",
    "block_distance",
    "block_mask",
    "check_rules",
    "erode",
    "fuse",
    "language_mask",
    "mask_method",
    "masked_q",
    "roomy_row_place",
    "row_place_band",
    "row_place_candidates",
    "row_place_mask",
    "row_room",
    "select_block",
    "threshold_mask",
    "to_action_grid",
    "upsample",
]

PRIMITIVES = ("grasp", "place")
RULES = ("revisit-memory", "inner-face", "row-room")
"""lgm_lite's three additions to App. B.1's fusion, each of which a run can turn off (``guide trials --without``)
to measure what it carries in Table 2:

* ``revisit-memory``: a choice is not repeated in a scene already seen
  (:class:`~lgm_lite.spotq.revisits.RevisitMemory`);
* ``inner-face``: block selection keeps only the inner part of the chosen block's top face (:data:`BLOCK_MARGIN`);
* ``row-room``: a row place must leave room to finish the row (:func:`row_room`).
"""


def check_rules(names) -> frozenset[str]:
    """``names`` as a set of :data:`RULES`; an unknown one raises ``ValueError`` naming it."""
    unknown = [n for n in names if n not in RULES]
    if unknown:
        raise ValueError(f"unknown fusion rule {unknown[0]!r}; expected one of {', '.join(RULES)}")
    return frozenset(names)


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
    inner_face: bool = True,
) -> np.ndarray:
    """Binary M at 224 x 224 for ``primitive`` from a predicted probability mask (None: RL only, all ones).

    ``task`` is SPOT-Q's (``"stack"`` or ``"row"``); M always lies inside the common-sense mask.
    ``inner_face`` False keeps the whole of the chosen block (App. B.1 as written; the ``inner-face`` ablation).
    """
    allowed = action_mask(depth, primitive, task)
    if mask is None:
        return allowed
    if mask_method(task, primitive) == "threshold":
        return row_place_mask(mask, color, depth, allowed, segments)
    if segments is None:
        segments = segment_blocks(color, depth)
    chosen = block_mask(mask, segments, allowed)
    if not inner_face:
        return chosen
    inner = erode(chosen, BLOCK_MARGIN)
    return inner if inner.any() else chosen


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
    inner_face: bool = True,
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
    ``inner_face`` is :func:`language_mask`'s.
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
        mask = language_mask(predicted, color, depth, primitive, task, segments, inner_face)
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
