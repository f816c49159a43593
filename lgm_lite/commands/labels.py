"""Checking the labels against the simulator's state: are the masks where the commands say?

Two independent checks of every example, under every flip its split uses:

* **masks against the render**: the targets come from block *poses* (geometry), the
  state maps from the renderer's *segmentation*. Parsing the command's two colours,
  the grasp mask must cover the first block as the camera saw it before the grasp
  (at least :data:`COVERAGE` of its visible pixels, and at least :data:`PRECISION`
  of the mask on it). For stacks the place mask must cover the second block in the
  same way, and after the place the first block must be seen centred on it (within
  :data:`ON_TOP_PIXELS`, the world's test for resting on a block).
  For rows the place mask must hold the place pixel and the first block's centre
  after the place, and the second block must be the one seen nearest the place pixel.
* **commands against the poses**: the block grasped has the first colour, and the
  stored poses before and after the pair give the second block by the rules of
  :mod:`~lgm_lite.commands.recording`.

A flip moves masks, maps and pixels together, so a flipped sample passes only if
:mod:`~lgm_lite.commands.augment` flips everything consistently.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lgm_lite.commands.recording import second_block
from lgm_lite.commands.targets import color_class
from lgm_lite.commands.templates import CommandError, parse_command
from lgm_lite.world import tasks
from lgm_lite.world.geometry import PIXEL_SIZE, Workspace
from lgm_lite.world.scene import BlockState

COVERAGE = 0.9
"""A mask covers a block when it holds at least this share of the block's visible pixels ..."""
PRECISION = 0.8
"""... and at least this share of the mask shows that block."""
ON_TOP_PIXELS = tasks.ON_TOP_XY / PIXEL_SIZE
"""Stacks: after the place, the first block is seen centred within this of the place mask's centre (15 px),
the image form of the world's own test for one block resting on another."""


def covers(mask: np.ndarray, block: np.ndarray) -> bool:
    """Whether ``mask`` covers the (visible) ``block`` pixels: :data:`COVERAGE` and :data:`PRECISION`."""
    seen, overlap = int(block.sum()), int((mask & block).sum())
    return seen > 0 and overlap >= COVERAGE * seen and overlap >= PRECISION * int(mask.sum())


def centroid(pixels: np.ndarray) -> np.ndarray | None:
    """(row, col) mean of a boolean mask's pixels, or None when it has none."""
    rows, cols = np.nonzero(pixels)
    return np.array([rows.mean(), cols.mean()]) if len(rows) else None


def _nearest_seen(state: np.ndarray, pixel: Sequence[int], exclude: int) -> int | None:
    best, best_distance = None, np.inf
    for cls in np.unique(state):
        if cls in (0, exclude):
            continue
        centre = centroid(state == cls)
        distance = float(np.hypot(*(centre - np.asarray(pixel, dtype=float))))
        if distance < best_distance:
            best, best_distance = int(cls), distance
    return best


def check_sample(task: str, t: dict) -> dict[str, bool]:
    """The mask-against-render check of one sample's targets ``t`` (see :meth:`CommandDataset.targets`)."""
    try:
        a, b = parse_command(task, t["command"])
    except CommandError:
        return {"grasp": False, "place": False}
    ca, cb = color_class(a), color_class(b)
    before, after = t["grasp_state"], t["place_state"]
    grasp_ok = covers(t["grasp_mask"], before == ca)
    place = t["place_mask"]
    if task == "stacks":
        placed, target = centroid(after == ca), centroid(place)
        on_it = placed is not None and target is not None and float(np.hypot(*(placed - target))) <= ON_TOP_PIXELS
        place_ok = covers(place, before == cb) and on_it
    else:
        centre = centroid(after == ca)
        row, col = t["place_pixel"]
        inside = centre is not None and bool(place[int(round(centre[0])), int(round(centre[1]))])
        place_ok = bool(place[row, col]) and inside and _nearest_seen(before, t["place_pixel"], ca) == cb
    return {"grasp": bool(grasp_ok), "place": bool(place_ok)}


def _states(poses: np.ndarray, colors: Sequence[str]) -> list[BlockState]:
    return [BlockState(str(c), tuple(map(float, p[:3])), tuple(map(float, p[3:7]))) for c, p in zip(colors, poses)]


def check_poses(task: str, ex: dict) -> bool:
    """The command-against-poses check of one base example (a row of an examples file)."""
    try:
        a, b = parse_command(task, str(ex["command"]))
    except CommandError:
        return False
    colors = [str(c) for c in ex["colors"]]
    grasped = int(ex["grasped"])
    if colors[grasped] != a:
        return False
    place_xy = Workspace().pixel_to_world(*(int(v) for v in ex["place_pixel"]))
    before, after = _states(ex["poses"], colors), _states(ex["poses_after"], colors)
    found = second_block(task, before, after, grasped, place_xy, place_success=True)
    return found is not None and colors[found] == b


def check_labels(dataset, flips: Sequence[str] | None = None) -> dict:
    """Both checks over every base example of ``dataset`` (a :class:`CommandDataset`) and every flip it uses.

    Noise copies are skipped: noise touches only the inputs. Returns the share of
    samples whose grasp and place labels both pass (``label_accuracy``), each part,
    the pose check's share over base examples, and the first failures.
    """
    flips = tuple(flips or dataset.variants)
    task = dataset.task
    grasp = place = both = 0
    failures: list[dict] = []
    for row in range(dataset.base_size):
        for flip in flips:
            result = check_sample(task, dataset.targets(row, flip))
            grasp += result["grasp"]
            place += result["place"]
            both += result["grasp"] and result["place"]
            if not (result["grasp"] and result["place"]) and len(failures) < 10:
                failures.append({"uid": int(dataset.examples["uid"][row]), "flip": flip, **result})
    poses = sum(check_poses(task, {k: v[row] for k, v in dataset.examples.items()}) for row in range(dataset.base_size))
    checked = dataset.base_size * len(flips)
    return {
        "samples_checked": checked,
        "label_accuracy": both / max(checked, 1),
        "grasp_label_accuracy": grasp / max(checked, 1),
        "place_label_accuracy": place / max(checked, 1),
        "pose_check_accuracy": poses / max(dataset.base_size, 1),
        "failures": failures,
    }
