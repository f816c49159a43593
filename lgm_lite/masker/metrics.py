"""The VGP metrics of §5.1: block accuracy and the Idealized Error Score (IES).

* **Block accuracy**: the argmax of the predicted grasp mask, taken only over
  pixels where a block is present, lands on the block the command names.
* **IES**: the chosen block is teleported to the argmax of the predicted place
  mask; IES is the Euclidean distance from there to the reference place
  location, in block lengths (5 cm). Lower is better.

A split's IES is a mean over few examples (46 for the rows test split), so
:func:`bootstrap_interval` gives its 95% interval, resampling the examples.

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


def ies_at_input(place_scores: np.ndarray, place_pixel: np.ndarray, factor: float, block_pixels: float) -> float:
    """IES of a place map ``factor`` times coarser than the input whose reference pixel is ``place_pixel``.

    The reference is moved to the map's pixel grid (pixel centres aligned), and the distance is measured
    in input pixels and divided by ``block_pixels``, a block's side at the input's resolution.
    """
    row, col = argmax_location(place_scores)
    ref = (np.asarray(place_pixel) + 0.5) / factor - 0.5
    return float(np.hypot(row - ref[0], col - ref[1]) * factor / block_pixels)


def ies(place_scores: np.ndarray, reference: tuple[float, float], pixel_size: float = PIXEL_SIZE) -> float:
    """Distance, in block lengths, from the place mask's argmax to the reference location (row, col).

    ``pixel_size`` is the metres per pixel of the maps passed in.
    """
    row, col = argmax_location(place_scores)
    distance = np.hypot(row - reference[0], col - reference[1]) * pixel_size
    return float(distance / BLOCK_SIZE)


def bootstrap_interval(values, level: float = 0.95, resamples: int = 2000, seed: int = 0) -> tuple[float, float]:
    """The percentile bootstrap interval of the mean of ``values``: the examples resampled with replacement.

    Seeded, so the same values give the same interval.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        raise ValueError("no values to resample; expected at least one example")
    draws = np.random.default_rng(seed).integers(0, values.size, size=(resamples, values.size))
    means = values[draws].mean(axis=1)
    tail = (1.0 - level) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)
