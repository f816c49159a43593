"""Which side of *b* a row place lies on, and how much of the rows IES that explains (§4.1, §5.1).

"Move *a* next to *b*" names no side. The reference place is the side the recording
policy chose, and IES (§5.1) scores the distance to that one place. How well a masker
can do depends on whether that side can be read from the image:

* **end of a row** (*b* has one neighbour within :data:`NEIGHBOUR_RADIUS`): the policy
  extends the row, on the side of *b* away from the neighbour, and the image shows it;
* **alone** (*b* has no neighbour): any side starts a row. Left to itself, SPOT-Q's side
  is a habit in the image frame, which the four flips of §4.1 spread over the four sides,
  so no image cue is left to learn. ``commands build --row-start centre``
  (:mod:`lgm_lite.commands.row_start`) records *b*'s face towards the workspace centre instead.

:func:`side_blind_ies` is the least IES that a masker blind to the side can reach (it
hedges towards *b*): the floor for the alone cases when the side cannot be read.
:func:`row_sides_report` gathers, for one checkpoint, the IES per row context, the
sides the policy chose in each, and how often they face the centre, as ``masker row-sides`` prints it.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

import numpy as np
import torch

from lgm_lite.commands.labels import centroid
from lgm_lite.commands.row_start import NEIGHBOUR_RADIUS
from lgm_lite.commands.templates import parse_command
from lgm_lite.masker.metrics import argmax_location, ies_at_input
from lgm_lite.world.colors import COLOR_NAMES
from lgm_lite.world.geometry import BLOCK_SIZE, PIXEL_SIZE

SIDES: dict[str, tuple[int, int]] = {"up": (-1, 0), "down": (1, 0), "left": (0, -1), "right": (0, 1)}
"""Image directions as (row, col) steps: up is towards row 0."""
CONTEXTS: tuple[str, ...] = ("alone", "end of a row", "two or more")
"""*b* with 0, 1 and at least 2 neighbours."""


def centroids(state: np.ndarray) -> dict[str, np.ndarray]:
    """Colour name -> (row, col) centre of that block's pixels, from a state map (0 background, k colour k-1)."""
    state = np.asarray(state)
    return {COLOR_NAMES[int(k) - 1]: centroid(state == k) for k in np.unique(state[state > 0])}


def row_context(state: np.ndarray, a: str, b: str, pixel_size: float = PIXEL_SIZE) -> str:
    """One of :data:`CONTEXTS`: how many blocks other than *a* lie in *b*'s row before the move."""
    return _context(centroids(state), a, b, pixel_size)


def _context(cents: dict[str, np.ndarray], a: str, b: str, pixel_size: float = PIXEL_SIZE) -> str:
    if b not in cents:
        raise ValueError(f"block {b!r} is not in the state; expected one of {sorted(cents)}")
    radius = NEIGHBOUR_RADIUS / pixel_size
    count = sum(np.linalg.norm(p - cents[b]) <= radius for name, p in cents.items() if name not in (a, b))
    return CONTEXTS[min(count, 2)]


def side_of(offset: Iterable[float]) -> str:
    """The image direction (a key of :data:`SIDES`) nearest to a (row, col) offset."""
    d_row, d_col = (float(v) for v in offset)
    if abs(d_row) >= abs(d_col):
        return "up" if d_row < 0 else "down"
    return "left" if d_col < 0 else "right"


def side_blind_ies(b_centre: np.ndarray, reference: np.ndarray, block_pixels: float) -> float:
    """The least mean IES of a place chosen without knowing the side: the distance from *b* to the reference.

    Were the reference equally likely on each of *b*'s four sides, at this distance, the place that
    minimises the mean distance to the four is, by symmetry, *b*'s own centre.
    """
    return float(np.linalg.norm(np.asarray(reference) - b_centre) / block_pixels)


def _row_example(command: str, state: np.ndarray, place_pixel: np.ndarray) -> tuple[str, str, np.ndarray, np.ndarray]:
    """(context, reference side, b's centre, reference pixel) of one rows example."""
    a, b = parse_command("rows", command)
    cents = centroids(state)
    context = _context(cents, a, b)
    reference = np.asarray(place_pixel, dtype=np.float64)
    return context, side_of(reference - cents[b]), cents[b], reference


def _base_examples(dataset) -> Iterable[tuple[str, str, bool]]:
    """(context, side, whether the place lies on the image centre's side of *b*) per base example (no flips)."""
    for i in range(dataset.base_size):
        t = dataset.targets(i)
        context, side, b_centre, reference = _row_example(t["command"], t["grasp_state"], t["place_pixel"])
        centre = (np.array(t["grasp_state"].shape, dtype=np.float64) - 1) / 2
        yield context, side, bool((reference - b_centre) @ (centre - b_centre) > 0)


def policy_sides(dataset) -> dict[str, dict[str, int]]:
    """Per row context, how often the recorded place lies on each side of *b* (base examples, no flips)."""
    counts: dict[str, Counter] = {c: Counter() for c in CONTEXTS}
    for context, side, _ in _base_examples(dataset):
        counts[context][side] += 1
    return {c: {s: counts[c][s] for s in SIDES} for c in CONTEXTS if counts[c]}


def towards_centre(dataset) -> dict[str, float]:
    """Per row context, the share of base examples whose place lies on the workspace centre's side of *b*:
    nearly all alone cases under ``--row-start centre`` (:mod:`lgm_lite.commands.row_start`)."""
    hits: dict[str, list[bool]] = {c: [] for c in CONTEXTS}
    for context, _, facing in _base_examples(dataset):
        hits[context].append(facing)
    return {c: float(np.mean(v)) for c, v in hits.items() if v}


@torch.no_grad()
def ies_by_context(masker, dataset) -> dict[str, dict]:
    """Per row context: examples, the masker's IES, how often its place is on the reference's side,
    and the side-blind IES of :func:`side_blind_ies` (every metric on the unaugmented split)."""
    masker.eval()
    block_pixels = BLOCK_SIZE / PIXEL_SIZE
    rows: dict[str, list[tuple[float, bool, float]]] = {c: [] for c in CONTEXTS}
    for i in range(len(dataset)):
        sample = dataset[i]
        context, side, b_centre, reference = _row_example(
            sample["command"], sample["grasp_state"].numpy(), sample["place_pixel"].numpy()
        )
        out = masker(sample["input"][None], [sample["command"]])
        place = torch.softmax(out["place_mask"], 1)[0, 1].numpy()
        factor = sample["input"].shape[-1] / place.shape[-1]
        predicted = (np.array(argmax_location(place)) + 0.5) * factor - 0.5
        error = ies_at_input(place, reference, factor, block_pixels)
        same_side = side_of(predicted - b_centre) == side
        rows[context].append((error, same_side, side_blind_ies(b_centre, reference, block_pixels)))
    return {
        c: {"examples": len(v), "ies": float(np.mean([e for e, _, _ in v])),
            "same_side": float(np.mean([s for _, s, _ in v])), "side_blind_ies": float(np.mean([f for _, _, f in v]))}
        for c, v in rows.items() if v
    }  # fmt: skip


def row_sides_report(masker, train, test) -> dict:
    """``ies`` and ``contexts`` (from :func:`ies_by_context` on ``test``), and the policy's sides on both splits
    (:func:`policy_sides`, :func:`towards_centre`)."""
    contexts = ies_by_context(masker, test)
    total = sum(c["examples"] for c in contexts.values())
    ies = sum(c["ies"] * c["examples"] for c in contexts.values()) / total
    return {"examples": total, "ies": ies, "contexts": contexts,
            "policy_sides": {"train": policy_sides(train), "test": policy_sides(test)},
            "towards_centre": {"train": towards_centre(train), "test": towards_centre(test)}}  # fmt: skip
