"""Checks of notebook 01's exercises (the block world, App. B.2): each tries a student's function against
the library's own on fresh seeded cases and says what is wrong.

* 1.1 :func:`pixel_to_table`: a heightmap pixel ``(row, col)`` -> the table coordinates ``(x, y)`` in metres
  of its centre (:meth:`lgm_lite.world.geometry.Workspace.pixel_to_world`; 224 x 224 pixels, 2 mm each).
* 1.2 :func:`stack_height`: a heightmap -> the height of its tallest stack, in blocks
  (:func:`lgm_lite.world.tasks.stack_height`, which reads the simulator's block poses instead).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np

from lgm_lite.exercises import close, open_first, verdict
from lgm_lite.world.geometry import BLOCK_SIZE, IMAGE_SIZE, Workspace

PIXEL_CASES = 12
"""Pixels 1.1 tries: the four corners, the centre, and a seeded sample."""
STACK_SEED = 7
"""The scene 1.2 builds its stacks in (four blocks, stacked 1, 2, 3 and 4 high by the oracle)."""


def _pixels(count: int = PIXEL_CASES, seed: int = 0) -> list[tuple[int, int]]:
    last = IMAGE_SIZE - 1
    fixed = [(0, 0), (0, last), (last, 0), (last, last), (IMAGE_SIZE // 2, IMAGE_SIZE // 2)]
    rng = np.random.default_rng(seed)
    sample = [(int(r), int(c)) for r, c in rng.integers(0, IMAGE_SIZE, size=(count - len(fixed), 2))]
    return fixed + sample


def _why_pixel(pixel: tuple[int, int], got: tuple[float, float], want: tuple[float, float]) -> str:
    ws = Workspace()
    row, col = pixel
    corner = (ws.x_min + col * ws.resolution, ws.y_max - row * ws.resolution)
    text = f"pixel {pixel}: you gave (x, y) = ({got[0]:.4f}, {got[1]:.4f}) m, expected ({want[0]:.4f}, {want[1]:.4f})"
    if close(got[0], corner[0]) and close(got[1], corner[1]):
        return text + " (that is the pixel's corner: add half a pixel, 1 mm, to reach its centre)"
    if close(got[0], want[0]) and close(got[1], ws.y_min + (row + 0.5) * ws.resolution):
        return text + " (y is upside down: row 0 is the far edge, the largest y; y falls as the row grows)"
    transposed = ws.pixel_to_world(col, row)
    if close(got[0], transposed[0]) and close(got[1], transposed[1]):
        return text + " (row and column swapped: x follows the column, y the row)"
    if close(got[0], want[1]) or close(got[1], want[0]):
        return text + " (x and y swapped? x follows the column, y the row)"
    return text + f" (the workspace spans x in [{ws.x_min:.3f}, {ws.x_max:.3f}], y in [{ws.y_min:.3f}, {ws.y_max:.3f}])"


def _try_pixel_to_table(answer: Callable[[int, int], tuple[float, float]]) -> tuple[bool, str]:
    ws = Workspace()
    for pixel in _pixels():
        got = answer(*pixel)
        if len(got) != 2:
            return False, f"pixel {pixel}: you returned {got!r}; expected a pair (x, y) in metres"
        got = (float(got[0]), float(got[1]))
        want = ws.pixel_to_world(*pixel)
        if not (close(got[0], want[0]) and close(got[1], want[1])):
            return False, _why_pixel(pixel, got, want)
    return True, f"all {PIXEL_CASES} pixels (corners, centre and a random sample) land where Workspace puts them."


def pixel_to_table(answer: Callable[[int, int], tuple[float, float]]) -> bool:
    """Exercise 1.1: ``answer(row, col)`` must give the table ``(x, y)`` (m) of the pixel's centre."""
    return verdict("1.1", lambda: _try_pixel_to_table(answer))


@cache
def stack_cases(seed: int = STACK_SEED) -> tuple[tuple[np.ndarray, int], ...]:
    """``(heightmap, stack height)`` for stacks of 1 to 4 blocks built by the oracle in scene ``seed``.

    The height is :func:`lgm_lite.world.tasks.stack_height` of the simulator's poses; the heightmap is
    what the camera saw. Built once per session (a few seconds of physics) and kept.
    """
    from lgm_lite.world import BlockWorld, tasks
    from lgm_lite.world.oracle import Oracle

    cases = []
    with BlockWorld(seed=seed, num_blocks=4) as world:
        for size in range(1, 5):
            world.reset(seed, 4)
            if size > 1:
                Oracle(world).build_stack(world.colors[:size])
            cases.append((world.observe().depth.copy(), tasks.stack_height(world.block_states())))
    return tuple(cases)


def _try_stack_height(answer: Callable[[np.ndarray], int]) -> tuple[bool, str]:
    open_first(lambda: answer(np.zeros((IMAGE_SIZE, IMAGE_SIZE), dtype=np.float32)))
    cases = stack_cases()
    for depth, want in cases:
        got = answer(depth.copy())
        if isinstance(got, (bool, np.bool_)) or not float(got).is_integer():
            return False, f"you returned {got!r}; expected a whole number of blocks"
        if int(got) != want:
            top = float(depth.max())
            return False, (f"for a {want}-block stack you returned {int(got)}; the heightmap's top is {top:.5f} m "
                           f"= {top / BLOCK_SIZE:.4f} blocks of {BLOCK_SIZE} m (the renderer's heights fall a "
                           "little short: round to the nearest block, do not cut the fraction off)")  # fmt: skip
    return True, (f"your heights agree with tasks.stack_height on all {len(cases)} stacks "
                  f"({', '.join(str(w) for _, w in cases)} blocks).")  # fmt: skip


def stack_height(answer: Callable[[np.ndarray], int]) -> bool:
    """Exercise 1.2: ``answer(depth)`` must give the tallest stack's height in blocks, from the heightmap."""
    return verdict("1.2", lambda: _try_stack_height(answer))
