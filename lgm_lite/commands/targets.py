"""Reference masks and state maps, built from the simulator's state (§4.1; the targets of Eq. (1)-(2)).

For each grasp-and-place pair, with *a* the grasped block and *b* the block the
command names second:

* ``M^grasp``: the footprint of *a*, where it stood in the image before the grasp;
* ``M^place``: for stacks, the footprint of *b* (the block *a* now rests on);
  for rows, a block-sized square (25 x 25 pixels, image-aligned) centred on the place pixel;
* ``S^grasp`` and ``S^place``: the per-pixel block class, or background, for the
  reconstruction term of Eq. (2): the scene the grasp acts on (before it) and the
  scene the place leaves (after it). A block's class is its colour, ``1 + COLOR_NAMES.index``;
  0 is background. Colours are unique within a scene, so a colour names one block,
  and unlike a block index it means the same thing in every scene.

A footprint is the top-down projection of the whole cube at its simulated pose:
the pixels whose centres fall inside the convex hull of its eight corners. For
an upright cube that is its rotated top face, which is what the orthographic
camera sees of it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lgm_lite.world.colors import COLOR_NAMES
from lgm_lite.world.geometry import BLOCK_SIZE, Workspace

BACKGROUND = 0
NUM_STATE_CLASSES = 1 + len(COLOR_NAMES)
"""Classes of ``S^t``: background, then one per colour (C in Eq. (1))."""
STATE_CLASS_NAMES: tuple[str, ...] = ("background", *COLOR_NAMES)
PLACE_SQUARE = 25
"""Side, in pixels, of the rows task's place square: one block (5 cm at 2 mm per pixel)."""


def quaternion_matrix(q: Sequence[float]) -> np.ndarray:
    """The 3 x 3 rotation matrix of a unit quaternion ``(x, y, z, w)`` (PyBullet's order)."""
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def block_corners(pose: Sequence[float], size: float = BLOCK_SIZE) -> np.ndarray:
    """The eight corners ``(8, 3)`` of a cube at ``pose`` = ``(x, y, z, qx, qy, qz, qw)``."""
    pose = np.asarray(pose, dtype=float)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return pose[:3] + (signs * size / 2) @ quaternion_matrix(pose[3:7]).T


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D ``points``, counter-clockwise, by Andrew's monotone chain."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points)[:, :2]})
    if len(pts) < 3:
        return np.asarray(pts)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        chain: list[tuple[float, float]] = []
        for p in seq:
            while len(chain) >= 2 and _cross(chain[-2], chain[-1], p) <= 0:
                chain.pop()
            chain.append(p)
        return chain

    lower, upper = half(pts), half(pts[::-1])
    return np.asarray(lower[:-1] + upper[:-1])


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def polygon_mask(polygon_xy: np.ndarray, workspace: Workspace | None = None) -> np.ndarray:
    """Pixels of ``workspace`` whose centres lie inside a convex counter-clockwise polygon in world x-y."""
    ws = workspace or Workspace()
    mask = np.zeros((ws.pixels, ws.pixels), dtype=bool)
    poly = np.asarray(polygon_xy, dtype=float)
    if len(poly) < 3:
        return mask
    # only the pixels under the polygon's bounding box need testing
    rows = [ws.world_to_pixel(0.0, y)[0] for y in (poly[:, 1].max(), poly[:, 1].min())]
    cols = [ws.world_to_pixel(x, 0.0)[1] for x in (poly[:, 0].min(), poly[:, 0].max())]
    r0, r1 = max(rows[0], 0), min(rows[1] + 1, ws.pixels)
    c0, c1 = max(cols[0], 0), min(cols[1] + 1, ws.pixels)
    if r0 >= r1 or c0 >= c1:
        return mask
    xs = ws.x_min + (np.arange(c0, c1) + 0.5) * ws.resolution
    ys = ws.y_max - (np.arange(r0, r1) + 0.5) * ws.resolution
    gx, gy = np.meshgrid(xs, ys)
    inside = np.ones(gx.shape, dtype=bool)
    for (ax, ay), (bx, by) in zip(poly, np.roll(poly, -1, axis=0)):
        inside &= (bx - ax) * (gy - ay) - (by - ay) * (gx - ax) >= 0
    mask[r0:r1, c0:c1] = inside
    return mask


def footprint(pose: Sequence[float], workspace: Workspace | None = None) -> np.ndarray:
    """The cube's top-down footprint: a boolean ``(224, 224)`` mask of the pixels it covers."""
    return polygon_mask(convex_hull(block_corners(pose)[:, :2]), workspace)


def square_mask(pixel: Sequence[int], side: int = PLACE_SQUARE, pixels: int = 224) -> np.ndarray:
    """An image-aligned ``side`` x ``side`` square centred on ``pixel`` (clipped at the image's edges)."""
    row, col = (int(v) for v in pixel)
    half = side // 2
    mask = np.zeros((pixels, pixels), dtype=bool)
    mask[max(row - half, 0) : row + side - half, max(col - half, 0) : col + side - half] = True
    return mask


def grasp_target(poses: np.ndarray, grasped: int, workspace: Workspace | None = None) -> np.ndarray:
    """``M^grasp``: the footprint of the grasped block at its pose before the grasp."""
    return footprint(poses[grasped], workspace)


def place_target(
    task: str, poses: np.ndarray, target: int, place_pixel: Sequence[int], workspace: Workspace | None = None
) -> np.ndarray:
    """``M^place``: for stacks the footprint of the block placed on, for rows the square at the place pixel."""
    if task == "stacks":
        return footprint(poses[target], workspace)
    if task == "rows":
        return square_mask(place_pixel, pixels=(workspace or Workspace()).pixels)
    raise ValueError(f"unknown task {task!r}; expected 'rows' or 'stacks'")


def color_class(color: str) -> int:
    """The state class of a colour: ``1 + COLOR_NAMES.index(color)``."""
    return 1 + COLOR_NAMES.index(color)


def state_map(ids: np.ndarray, scene_colors: Sequence[str]) -> np.ndarray:
    """``S^t`` from a block-index map (-1 for no block): each pixel's colour class, or 0 for background."""
    lookup = np.zeros(len(scene_colors) + 1, dtype=np.int64)
    for index, color in enumerate(scene_colors):
        if color:
            lookup[index + 1] = color_class(color)
    return lookup[np.asarray(ids, dtype=np.int64) + 1]
