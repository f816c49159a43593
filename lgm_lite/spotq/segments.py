"""Blocks segmented from an observation alone: connected components of the heightmap's block pixels.

The robot sees a colour image and a heightmap, never the simulator's ids. Two
neighbouring pixels belong to one block when both are on a block (SPOT-Q's
common-sense test, :data:`~lgm_lite.spotq.masks.BLOCK_PRESENT_HEIGHT`) and look
alike, so two touching blocks of different colours stay apart. Used by the
guided agent's block selection (App. B.1) and by :mod:`lgm_lite.spotq.revisits`.
"""

from __future__ import annotations

import numpy as np

from lgm_lite.spotq.masks import block_mask

SEGMENT_COLOR_TOLERANCE = 24
"""Neighbouring block pixels belong to one block when no RGB channel differs by more than this (of 255) ..."""
SEGMENT_HEIGHT_TOLERANCE = 0.01
"""... and their heights differ by less than this (m): a top face is flat and of one colour."""
FRINGE_PIXELS = 30
"""A segment smaller than this (a block's top is about 625 pixels) that lies at the height of a neighbouring
larger segment (:data:`FRINGE_HEIGHT_TOLERANCE`) is a fringe, not a block: the band of blended colours that a
camera's blur leaves along a block's edge (the shifted camera's ``blur``, lgm_lite/world/domain.py).
:func:`segment_blocks` merges it into that neighbour. A sliver of a lower block under a stack is at another height
and stays a segment of its own."""
FRINGE_HEIGHT_TOLERANCE = 0.025
"""A fringe and the segment it joins differ in height by less than this (m): half a block, so that a sensor's
range noise at an edge does not keep a fringe apart, while a block under a stack (a block's side lower) stays
apart."""
FRINGE_PASSES = 4
"""Merge passes: a fringe two or three pixels wide reaches its block through the fringe pixels inside it."""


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
    :data:`BLOCK_PRESENT_HEIGHT` and not the robot, SPOT-Q's common-sense test,
    :func:`~lgm_lite.spotq.masks.block_mask`), where two
    neighbours connect only if they look alike (:data:`SEGMENT_COLOR_TOLERANCE`,
    :data:`SEGMENT_HEIGHT_TOLERANCE`), so two touching blocks of different colours
    stay apart. Seen from above a stack shows only its top block. Computed by
    min-label propagation with pointer jumping, in numpy.
    """
    present = block_mask(np.asarray(depth))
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
    labels = _merge_fringes(labels, present, np.asarray(depth, dtype=np.float32))
    present = present & ~_specks(labels, present)
    out = np.full((h, w), -1, dtype=np.int32)
    roots = np.unique(labels[present])
    out[present] = np.searchsorted(roots, labels[present])
    return out


def _merge_fringes(labels: np.ndarray, present: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """``labels`` with each fringe (:data:`FRINGE_PIXELS`) relabelled as the larger neighbouring segment at its
    height with which it shares the most pixel borders; without a fringe (a sharp image), ``labels`` unchanged."""
    big = labels.size + 1
    for _ in range(FRINGE_PASSES):
        sizes = np.bincount(labels[present], minlength=big)
        if not ((sizes > 0) & (sizes < FRINGE_PIXELS)).any():
            break
        a, b = _borders(labels, present, depth)
        a, b = np.concatenate([a, b]), np.concatenate([b, a])  # each border, seen from both sides
        into = (sizes[a] < FRINGE_PIXELS) & (sizes[b] > sizes[a])
        if not into.any():
            break
        pairs, counts = np.unique(a[into].astype(np.int64) * big + b[into], return_counts=True)
        source, target = pairs // big, pairs % big
        order = np.lexsort((sizes[target], counts, source))  # per source, the most borders (then the larger) last
        last = np.r_[source[order][1:] != source[order][:-1], True]
        keys, values = source[order][last], target[order][last]
        flat = labels.ravel()
        hit = np.isin(flat, keys)
        flat[hit] = values[np.searchsorted(keys, flat[hit])]
    return labels


def _specks(labels: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Pixels of segments smaller than :data:`FRINGE_PIXELS` that touch no other block pixel: range noise left
    alone by the sensor's holes around it (the shifted camera), not a block. A sharp render has none."""
    sizes = np.bincount(labels[present], minlength=labels.size + 1)
    small = present & (sizes[np.where(present, labels, 0)] < FRINGE_PIXELS)
    if not small.any():
        return small
    touches = np.zeros(labels.shape, bool)
    for first, second in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                          ((slice(None, -1), slice(None)), (slice(1, None), slice(None)))):  # fmt: skip
        other = present[first] & present[second] & (labels[first] != labels[second])
        touches[first] |= other
        touches[second] |= other
    touched = np.zeros(labels.size + 1, bool)
    touched[labels[touches]] = True
    return small & ~touched[np.where(present, labels, 0)]


def _borders(labels: np.ndarray, present: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The labels on either side of every 4-neighbour border between two segments at one height (within
    :data:`FRINGE_HEIGHT_TOLERANCE`): right neighbours, then lower ones."""
    sides = []
    for first, second in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                          ((slice(None, -1), slice(None)), (slice(1, None), slice(None)))):  # fmt: skip
        la, lb = labels[first], labels[second]
        pair = present[first] & present[second] & (la != lb)
        pair &= np.abs(depth[first] - depth[second]) < FRINGE_HEIGHT_TOLERANCE
        sides.append((la[pair], lb[pair]))
    return np.concatenate([s[0] for s in sides]), np.concatenate([s[1] for s in sides])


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
