"""Blocks segmented from an observation alone: connected components of the heightmap's block pixels.

The robot sees a colour image and a heightmap, never the simulator's ids. Two
neighbouring pixels belong to one block when both are on a block (SPOT-Q's
common-sense test, :data:`~lgm_lite.spotq.masks.BLOCK_PRESENT_HEIGHT`) and look
alike, so two touching blocks of different colours stay apart. Used by the
guided agent's block selection (App. B.1) and by :mod:`lgm_lite.spotq.revisits`.
"""

from __future__ import annotations

import numpy as np

from lgm_lite.spotq.masks import BLOCK_PRESENT_HEIGHT

SEGMENT_COLOR_TOLERANCE = 24
"""Neighbouring block pixels belong to one block when no RGB channel differs by more than this (of 255) ..."""
SEGMENT_HEIGHT_TOLERANCE = 0.01
"""... and their heights differ by less than this (m): a top face is flat and of one colour."""


def _neighbour_links(color: np.ndarray, depth: np.ndarray, present: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which pixels join their right and lower neighbour: both on a block, similar colour and height."""
    c = color.astype(np.int16)
    right = present[:, :-1] & present[:, 1:]
    right &= np.abs(c[:, :-1] - c[:, 1:]).max(axis=-1) <= SEGMENT_COLOR_TOLERANCE
    right &= np.abs(depth[:, :-1] - depth[:, 1:]) < SEGMENT_HEIGHT_TOLERANCE
    down = present[:-1] & present[1:]
    down &= np.abs(c[:-1] - c[1:]).max(axis=-1) <= SEGMENT_COLOR_TOLERANCE
    down &= np.abs(depth[:-1] - depth[1:]) < SEGMENT_HEIGHT_TOLERANCE
    return right, down


def segment_blocks(color: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Label the visible blocks of an observation: ``(H, W)`` int, -1 off blocks, 0..K-1 per block.

    Connected components (4-neighbour) of the block-present pixels (height above
    :data:`BLOCK_PRESENT_HEIGHT`, SPOT-Q's common-sense test), where two
    neighbours connect only if they look alike (:data:`SEGMENT_COLOR_TOLERANCE`,
    :data:`SEGMENT_HEIGHT_TOLERANCE`), so two touching blocks of different colours
    stay apart. Seen from above a stack shows only its top block. Computed by
    min-label propagation with pointer jumping, in numpy.
    """
    present = np.asarray(depth) > BLOCK_PRESENT_HEIGHT
    h, w = present.shape
    right, down = _neighbour_links(np.asarray(color), np.asarray(depth, dtype=np.float32), present)
    big = h * w
    labels = np.where(present, np.arange(big).reshape(h, w), big)
    while True:
        new = labels.copy()
        np.minimum(new[:, :-1], np.where(right, labels[:, 1:], big), out=new[:, :-1])
        np.minimum(new[:, 1:], np.where(right, labels[:, :-1], big), out=new[:, 1:])
        np.minimum(new[:-1], np.where(down, labels[1:], big), out=new[:-1])
        np.minimum(new[1:], np.where(down, labels[:-1], big), out=new[1:])
        flat = new.ravel()
        on = flat < big
        flat[on] = flat[flat[on]]  # pointer jumping: a label is a pixel index, follow it once
        if np.array_equal(new, labels):
            break
        labels = new
    out = np.full((h, w), -1, dtype=np.int32)
    roots = np.unique(labels[present])
    out[present] = np.searchsorted(roots, labels[present])
    return out


def segment_means(segments: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The mean of per-pixel ``values`` (H, W) or (H, W, C) over each segmented block: ``(K,)`` or ``(K, C)``."""
    labels = segments[segments >= 0]
    on = np.asarray(values)[segments >= 0].astype(np.float64)
    if not labels.size:
        return np.zeros((0, *on.shape[1:]))
    counts = np.bincount(labels)
    if on.ndim == 1:
        return np.bincount(labels, on) / counts
    return np.stack([np.bincount(labels, on[:, k]) / counts for k in range(on.shape[1])], axis=1)


def block_centres(segments: np.ndarray) -> np.ndarray:
    """The pixel centroid (row, col) of every segmented block, ``(K, 2)``."""
    return segment_means(segments, np.stack(np.indices(segments.shape), axis=-1))
