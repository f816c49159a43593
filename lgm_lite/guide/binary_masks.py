"""App. B.1's binary mask M from a predicted mask, and M on SPOT-Q's action grid.

The masker says *where* to act, SPOT-Q *how*. App. B.1 turns a predicted mask
into a binary mask M in one of two ways:

* **block selection** (grasps, and places when stacking): take the argmax of the
  mask, ``s* = argmax M``; a Transformer's mask is constant over a patch, so that
  is a whole patch of tied pixels (:func:`argmax_patch`). Intersect it with the
  common-sense mask (only pixels on a block) and keep the *single block* with the
  highest mask value (:func:`select_block`), then fill M over that block's pixels
  (:func:`block_mask`). Blocks are segmented from the observation alone
  (:func:`~lgm_lite.spotq.segments.segment_blocks`), never from the simulator's ids.
  lgm_lite then keeps only the inner part of the chosen block's top face
  (:data:`BLOCK_MARGIN` from its edge, by :func:`erode`); why: :mod:`lgm_lite.guide.fusion`.
* **thresholding** (places when making rows): M = (mask > threshold) ∩ the
  common-sense mask (:func:`threshold_mask`). How lgm_lite reads the common-sense
  mask's "empty location" for a row place is its own rule: :mod:`lgm_lite.guide.row_rules`.

Everything is decided on SPOT-Q's 56 x 56 action grid: a cell is in M when its
centre pixel (the 224-pixel point the arm goes to, as :class:`SpotQPolicy` does)
is (:func:`to_action_grid`). The 224 x 224 masks are kept for plots.
"""

from __future__ import annotations

import numpy as np

from lgm_lite.spotq.network import DOWNSAMPLE

ROW_PLACE_THRESHOLD = 0.5
"""Rows: a place pixel is allowed when the masker's probability of "act here" exceeds this (its argmax class)."""
BLOCK_MARGIN = 8
"""Grasps and stack places: pixels (1.6 cm) kept clear of the edge of the chosen block's top face (module notes)."""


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


def select_block(mask: np.ndarray, segments: np.ndarray, allowed: np.ndarray, fallback: str = "peak") -> int | None:
    """App. B.1's block selection: the one block under ``argmax M`` ∩ common-sense with the highest mask value.

    Within the argmax patch every pixel ties, so a block's value is the mask's
    *total* over the block's own pixels (its mean would favour a sliver of a lower
    block that peeks out from under a stack's top and lies wholly inside the
    patch); ties go to the block with most pixels in the patch. When the patch,
    taken over the whole image, covers no allowed block pixel (the model pointed
    at the table, or at the robot), ``fallback`` says which block it meant:

    * ``"peak"``: the block under the argmax over the allowed pixels, the one
      nearest to where it pointed (a row place, which points at the table beside
      its reference block);
    * ``"total"``: the block with the largest total of the mask, for a mask that
      marks the block itself (grasps and stack places): a blob the model put on
      the robot spills onto its neighbour's edge, but most of the mask that is on
      a block lies on the block it means.

    Returns the segment label, or None when no allowed block pixel exists.
    """
    if fallback not in ("peak", "total"):
        raise ValueError(f"block-selection fallback {fallback!r} is unknown; expected 'peak' or 'total'")
    candidates_at = allowed & (segments >= 0)
    if not candidates_at.any():
        return None
    patch = argmax_patch(mask) & candidates_at
    flat_mask = np.asarray(mask, dtype=np.float64).ravel()
    flat_seg = segments.ravel()
    sums = np.bincount(flat_seg[flat_seg >= 0], weights=flat_mask[flat_seg >= 0], minlength=segments.max() + 1)
    if not patch.any() and fallback == "total":
        labels = np.unique(segments[candidates_at])
        return int(labels[int(np.argmax(sums[labels]))])
    if not patch.any():
        patch = argmax_patch(mask, candidates_at)
    labels = np.unique(segments[patch])
    in_patch = np.bincount(segments[patch], minlength=segments.max() + 1)
    key = [(sums[k], in_patch[k]) for k in labels]
    return int(labels[max(range(len(labels)), key=lambda i: key[i])])


def block_mask(mask: np.ndarray, segments: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Binary M filled over the selected block's pixels (all false if there is no block); the mask marks the
    block itself, so a patch on no block falls back to the block with most of the mask (:func:`select_block`)."""
    label = select_block(mask, segments, allowed, fallback="total")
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


# -- the action grid ---------------------------------------------------------------------------------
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
