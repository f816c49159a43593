"""The VGP metrics of §5.1: block accuracy and the Idealized Error Score (IES).

* **Block accuracy**: the argmax of the predicted grasp mask, taken only over
  pixels where a block is present, lands on the block the command names.
* **IES**: the chosen block is teleported to the argmax of the predicted place
  mask; IES is the Euclidean distance from there to the reference place
  location, in block lengths (5 cm). Lower is better.

A Transformer's mask is constant over each patch (R copies patch values), so
its argmax is a tie over a whole patch: :func:`argmax_location` returns the
centroid of all tied maxima, i.e. the patch centre.
"""

from __future__ import annotations

import numpy as np

from lgm_lite.world.geometry import BLOCK_SIZE, PIXEL_SIZE


def argmax_location(scores: np.ndarray, allowed: np.ndarray | None = None) -> tuple[float, float]:
    """(row, col) of the maximum of ``scores`` over ``allowed`` pixels; ties give their centroid."""
    scores = np.asarray(scores, dtype=np.float64)
    if allowed is not None:
        if not np.asarray(allowed).any():
            raise ValueError("no allowed pixel: the block-present mask is empty")
        scores = np.where(allowed, scores, -np.inf)
    best = scores.max()
    rows, cols = np.nonzero(np.isclose(scores, best, rtol=0, atol=1e-6))
    return float(rows.mean()), float(cols.mean())


def chosen_block(grasp_scores: np.ndarray, ids: np.ndarray) -> int:
    """The block id under the argmax of the grasp mask over block pixels (ids >= 0)."""
    present = ids >= 0
    masked = np.where(present, grasp_scores, -np.inf)
    best = masked.max()
    rows, cols = np.nonzero(np.isclose(masked, best, rtol=0, atol=1e-6))
    # within a tie (a patch), the block covering most of the tied pixels wins
    votes = np.bincount(ids[rows, cols].astype(np.int64))
    return int(np.argmax(votes))


def block_accuracy(grasp_scores: np.ndarray, ids: np.ndarray, target_id: int) -> bool:
    """Whether the grasp mask's argmax over block pixels lands on block ``target_id``."""
    return chosen_block(grasp_scores, ids) == int(target_id)


def ies(place_scores: np.ndarray, reference: tuple[float, float], pixel_size: float = PIXEL_SIZE) -> float:
    """Distance, in block lengths, from the place mask's argmax to the reference location (row, col).

    ``pixel_size`` is the metres per pixel of the maps passed in.
    """
    row, col = argmax_location(place_scores)
    distance = np.hypot(row - reference[0], col - reference[1]) * pixel_size
    return float(distance / BLOCK_SIZE)
