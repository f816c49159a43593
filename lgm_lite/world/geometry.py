"""Workspace and heightmap geometry (paper App. B.2; Good Robot's 224x224 heightmaps).

The camera looks straight down on a square workspace of 0.448 m x 0.448 m and
projects it orthographically onto a 224 x 224 grid, 2 mm per pixel. Pixel
``(row, col)`` follows image conventions: ``col`` grows with world ``x`` and
``row`` grows as world ``y`` *falls*, so the image is an ordinary top view
(x to the right, y up) with the robot's base off its left edge.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from lgm_lite.cli_support import shorten
from lgm_lite.world.errors import WorldError

BLOCK_SIZE = 0.05
"""Edge length of every cube, in metres."""

IMAGE_SIZE = 224
"""Heightmap side, in pixels."""

PIXEL_SIZE = 0.002
"""Metres per heightmap pixel."""

WORKSPACE_SIZE = IMAGE_SIZE * PIXEL_SIZE  # 0.448 m
WORKSPACE_CENTER = (0.50, 0.0)
"""Centre of the workspace in the robot's base frame (the base sits at the origin)."""


@dataclass(frozen=True)
class Workspace:
    """The square region seen by the top-down camera, in world metres."""

    center_x: float = WORKSPACE_CENTER[0]
    center_y: float = WORKSPACE_CENTER[1]
    size: float = WORKSPACE_SIZE
    pixels: int = IMAGE_SIZE

    @property
    def x_min(self) -> float:
        return self.center_x - self.size / 2

    @property
    def x_max(self) -> float:
        return self.center_x + self.size / 2

    @property
    def y_min(self) -> float:
        return self.center_y - self.size / 2

    @property
    def y_max(self) -> float:
        return self.center_y + self.size / 2

    @property
    def resolution(self) -> float:
        """Metres per pixel."""
        return self.size / self.pixels

    def check_pixel(self, pixel: tuple[int, int] | np.ndarray) -> tuple[int, int]:
        """Return ``pixel`` as ``(row, col)`` ints, or raise a one-line error if it is off the image."""
        expected = f"expected a pair of integers (row, col) with 0 <= row, col < {self.pixels}"
        values = list(pixel) if isinstance(pixel, (tuple, list, np.ndarray)) else []
        if len(values) != 2 or not all(_is_whole_number(v) for v in values):
            raise WorldError(f"pixel {shorten(pixel)} is not a pixel; {expected}")
        row, col = (int(v) for v in values)
        if not (0 <= row < self.pixels and 0 <= col < self.pixels):
            raise WorldError(f"pixel (row={row}, col={col}) is off the image; {expected}")
        return row, col

    def pixel_to_world(self, row: float, col: float) -> tuple[float, float]:
        """World ``(x, y)`` of the centre of pixel ``(row, col)``."""
        x = self.x_min + (col + 0.5) * self.resolution
        y = self.y_max - (row + 0.5) * self.resolution
        return x, y

    def world_to_pixel(self, x: float, y: float) -> tuple[int, int]:
        """The pixel ``(row, col)`` that contains world point ``(x, y)`` (may lie off the image)."""
        col = math.floor((x - self.x_min) / self.resolution)
        row = math.floor((self.y_max - y) / self.resolution)
        return row, col

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether ``(x, y)`` lies inside the workspace, shrunk by ``margin`` on every side."""
        return (
            self.x_min + margin <= x <= self.x_max - margin
            and self.y_min + margin <= y <= self.y_max - margin
        )

    def pixel_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """World ``x`` and ``y`` of every pixel centre, each ``(pixels, pixels)``."""
        idx = np.arange(self.pixels) + 0.5
        xs = self.x_min + idx * self.resolution
        ys = self.y_max - idx * self.resolution
        return np.meshgrid(xs, ys, indexing="xy")


def _is_whole_number(value: object) -> bool:
    """An int-like value (Python or numpy), or a float with no fractional part; never a bool or string."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, numbers.Integral):
        return True
    return isinstance(value, numbers.Real) and math.isfinite(float(value)) and float(value).is_integer()


def check_angle(angle: float) -> float:
    """Return ``angle`` (radians) as a float, or raise a one-line error if it is not finite."""
    if isinstance(angle, (bool, np.bool_)) or not isinstance(angle, numbers.Real):
        raise WorldError(f"angle {shorten(angle)} is not a number; expected a finite angle in radians")
    value = float(angle)
    if not math.isfinite(value):
        raise WorldError(f"angle {shorten(angle)} is not finite; expected a finite angle in radians")
    return value
