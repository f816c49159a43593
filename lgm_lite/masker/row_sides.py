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
:func:`rule_place` is the other end: a place that follows the recording's rule exactly,
at the policy's mean distance from *b*, and misses only by how far the policy's own place
strays from the rule. Its IES is what a masker that had learned the rule perfectly would
score without the patches' coarseness; a masker beats it only where it reads more than the
rule from the image (the policy's habits, say).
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


def face_normals(footprint: np.ndarray) -> np.ndarray:
    """The unit (row, col) outward normals ``(4, 2)`` of the faces of a square block seen from above.

    ``footprint`` is the block's pixels (booleans). The block's yaw is the turn (whole degrees,
    0 to 89) whose box around those pixels, in the turned frame, has the least area.
    """
    points = np.argwhere(footprint).astype(np.float64)
    if len(points) < 3:
        raise ValueError(f"a footprint of {len(points)} pixels has no faces; expected a block's pixels")
    angles = np.deg2rad(np.arange(90))
    axes = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    across = np.stack([-axes[:, 1], axes[:, 0]], axis=1)
    extent = np.ptp(points @ axes.T, axis=0) * np.ptp(points @ across.T, axis=0)
    u, v = axes[int(np.argmin(extent))], across[int(np.argmin(extent))]
    return np.stack([u, v, -u, -v])


def rule_direction(
    state: np.ndarray, a: str, b: str, row_start: str, pixel_size: float = PIXEL_SIZE
) -> np.ndarray | None:
    """The unit (row, col) direction from *b* in which the recording's rule puts *a*, or None where no rule applies.

    * end of a row: away from *b*'s one neighbour;
    * alone, rows recorded with ``--row-start centre``: the normal of *b*'s face that looks most
      towards the image centre (:func:`lgm_lite.commands.row_start.centre_face`, in the image);
    * otherwise (alone under SPOT-Q's own start; two or more neighbours): None, no side is given.
    """
    cents = centroids(state)
    context = _context(cents, a, b, pixel_size)
    if context == "end of a row":
        radius = NEIGHBOUR_RADIUS / pixel_size
        (neighbour,) = [p for name, p in cents.items()
                        if name not in (a, b) and np.linalg.norm(p - cents[b]) <= radius]  # fmt: skip
        away = cents[b] - neighbour
        return away / np.linalg.norm(away)
    if context == "alone" and row_start == "centre":
        normals = face_normals(state == COLOR_NAMES.index(b) + 1)
        towards = (np.array(state.shape, dtype=np.float64) - 1) / 2 - cents[b]
        return normals[int(np.argmax(normals @ towards))]
    return None


def rule_place(state: np.ndarray, a: str, b: str, row_start: str, reach: float) -> np.ndarray:
    """Where the rule puts *a*: ``reach`` pixels from *b* along :func:`rule_direction`, or *b*'s own centre
    (the side-blind hedge of :func:`side_blind_ies`) where no rule applies."""
    b_centre = centroids(state)[b]
    direction = rule_direction(state, a, b, row_start)
    return b_centre if direction is None else b_centre + reach * direction


def rule_reach(dataset) -> float:
    """The policy's mean distance (pixels) from *b*'s centre to its place, over a split's base examples."""
    distances = []
    for i in range(dataset.base_size):
        t = dataset.targets(i)
        _, _, b_centre, reference = _row_example(t["command"], t["grasp_state"], t["place_pixel"])
        distances.append(np.linalg.norm(reference - b_centre))
    return float(np.mean(distances))


def row_start_of(dataset) -> str:
    """The row start that a rows split was recorded with (``policy`` for builds that predate the option)."""
    return getattr(dataset, "meta", {}).get("source", {}).get("row_start", "policy")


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
def ies_by_context(masker, dataset, reach: float | None = None) -> dict[str, dict]:
    """Per row context: examples, the masker's IES, how often its place is on the reference's side,
    the side-blind IES of :func:`side_blind_ies` and, given the policy's ``reach`` (pixels; see
    :func:`rule_reach`), the IES of :func:`rule_place` (every metric on the unaugmented split)."""
    masker.eval()
    block_pixels = BLOCK_SIZE / PIXEL_SIZE
    row_start = row_start_of(dataset)
    rows: dict[str, list[tuple[float, bool, float, float]]] = {c: [] for c in CONTEXTS}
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
        rule = np.nan
        if reach is not None:
            a, b = parse_command("rows", sample["command"])
            place_by_rule = rule_place(sample["grasp_state"].numpy(), a, b, row_start, reach)
            rule = float(np.linalg.norm(place_by_rule - reference) / block_pixels)
        rows[context].append((error, same_side, side_blind_ies(b_centre, reference, block_pixels), rule))
    out = {}
    for c, v in rows.items():
        if not v:
            continue
        errors, same, blind, rule = (np.array(x, dtype=np.float64) for x in zip(*v))
        out[c] = {"examples": len(v), "ies": float(errors.mean()), "same_side": float(same.mean()),
                  "side_blind_ies": float(blind.mean()), **({} if reach is None else {"rule_ies": float(rule.mean())})}
    return out


def row_sides_report(masker, train, test) -> dict:
    """``ies`` and ``contexts`` (from :func:`ies_by_context` on ``test``, the rule's reach measured on ``train``),
    the rule's IES over the whole split, and the policy's sides on both splits (:func:`policy_sides`,
    :func:`towards_centre`)."""
    reach = rule_reach(train)
    contexts = ies_by_context(masker, test, reach)
    total = sum(c["examples"] for c in contexts.values())
    ies = sum(c["ies"] * c["examples"] for c in contexts.values()) / total
    rule = sum(c["rule_ies"] * c["examples"] for c in contexts.values()) / total
    return {"examples": total, "ies": ies, "contexts": contexts, "row_start": row_start_of(test),
            "rule": {"ies": rule, "reach_blocks": reach / (BLOCK_SIZE / PIXEL_SIZE)},
            "policy_sides": {"train": policy_sides(train), "test": policy_sides(test)},
            "towards_centre": {"train": towards_centre(train), "test": towards_centre(test)}}  # fmt: skip
