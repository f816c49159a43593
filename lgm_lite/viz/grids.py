"""Grids and masks drawn in one orientation: row 0 at the top, column 0 at the left, one unit per cell.

Every picture of an image-like array in the notebooks (a colour image, a heightmap, a 56 x 56 Q map, a
224 x 224 mask, a Bisk 64 x 64 grid) goes through :func:`show_grid`, and every outline of a mask through
:func:`outline_mask`, so that cell ``(row, col)`` of each lands on the same spot of the axes: the square
``col <= x <= col + 1``, ``row <= y <= row + 1``, with y growing downwards as in the image.

Mixing ``imshow`` and ``contour`` by hand is where the flip comes from: ``contour`` puts its first row at
the bottom unless told otherwise, so an outline drawn beside an image with a different ``extent`` or
``origin`` lands mirrored top to bottom, on empty table (notebook 07's old ``show_move`` did exactly
that). :func:`outline_mask` gives ``contour`` the cell centres explicitly, which no ``origin`` can flip;
``tests/test_viz.py`` draws a known mask through both and checks where the outline lands.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.contour import QuadContourSet
from matplotlib.image import AxesImage


def grid_extent(shape: tuple[int, ...]) -> tuple[float, float, float, float]:
    """The ``imshow`` extent that puts cell ``(row, col)`` of a ``shape`` grid on ``[col, col+1] x [row, row+1]``,
    row 0 at the top: ``(0, cols, rows, 0)``."""
    rows, cols = int(shape[0]), int(shape[1])
    return (0.0, float(cols), float(rows), 0.0)


def show_grid(
    ax: Axes,
    grid: np.ndarray,
    title: str = "",
    colorbar: str | None = None,
    axis_labels: tuple[str, str] | None = ("column (pixel)", "row (pixel)"),
    **imshow: Any,
) -> AxesImage:
    """Draw ``grid`` (rows x cols, or rows x cols x 3 for colour) on ``ax`` in image orientation.

    ``colorbar``, when given, is the colour bar's label (the quantity and its unit, e.g. ``"height (mm)"``);
    a colour image takes none. ``axis_labels`` are (x, y) labels, or None to hide the axes. Other keywords
    go to ``imshow`` (``cmap``, ``vmin``, ``vmax``, ``alpha``).
    """
    grid = np.asarray(grid)
    if grid.ndim not in (2, 3):
        raise ValueError(f"a grid has shape {grid.shape}; expected (rows, cols) or (rows, cols, 3)")
    imshow.setdefault("interpolation", "nearest")
    image = ax.imshow(grid, origin="upper", extent=grid_extent(grid.shape), **imshow)
    if title:
        ax.set_title(title, fontsize=9)
    if axis_labels is None:
        ax.set_xticks([])
        ax.set_yticks([])
    else:
        ax.set_xlabel(axis_labels[0], fontsize=8)
        ax.set_ylabel(axis_labels[1], fontsize=8)
        ax.tick_params(labelsize=7)
    if colorbar is not None:
        if grid.ndim == 3:
            raise ValueError("a colour image has no colour bar; expected a 2-D grid of values for colorbar=")
        ax.figure.colorbar(image, ax=ax, shrink=0.8, label=colorbar)
    return image


def outline_mask(ax: Axes, mask: np.ndarray, color: Any = "cyan", linewidth: float = 1.5,
                 label: str | None = None) -> QuadContourSet | None:  # fmt: skip
    """Outline the true cells of the boolean ``mask`` on ``ax``, on the cells :func:`show_grid` draws them in.

    The contour runs half way between a cell inside and its neighbour outside, i.e. along the cell edges.
    Returns the contour set (None when the mask is empty or full, which has no outline). ``label`` adds a
    legend entry.
    """
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"a mask has shape {mask.shape}; expected (rows, cols)")
    values = mask.astype(float)
    if values.min() == values.max():
        return None
    padded = np.pad(values, 1)  # a mask touching the border still gets a closed outline
    rows, cols = padded.shape
    x = np.arange(cols) - 0.5  # padded column j is grid column j - 1, whose centre is at x = j - 0.5
    y = np.arange(rows) - 0.5
    contours = ax.contour(x, y, padded, levels=[0.5], colors=[color], linewidths=linewidth)
    if label is not None:
        ax.plot([], [], color=color, linewidth=linewidth, label=label)
    return contours


def outline_bounds(contours: QuadContourSet) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` of every vertex of an outline, in the axes' data units (cells)."""
    vertices = np.concatenate([path.vertices for path in contours.get_paths() if len(path.vertices)])
    return (float(vertices[:, 0].min()), float(vertices[:, 0].max()),
            float(vertices[:, 1].min()), float(vertices[:, 1].max()))  # fmt: skip
