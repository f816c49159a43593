"""The one orientation of grids and mask outlines (lgm_lite/viz/grids.py): an outline lands on its cells.

A known mask, a 3 x 4 block of cells at rows 2-4 and columns 10-13 of a 64 x 64 grid, is drawn through the
helpers and its outline's vertices must lie on that block's cell edges. The same check applied to notebook
07's old ``show_move`` (``imshow`` with ``extent=(0, 64, 64, 0)`` beside ``contour`` with ``extent=(0, 64, 0,
64)`` and ``origin="upper"``) finds the outline mirrored top to bottom, which is how the flip was caught.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from lgm_lite.viz.grids import grid_extent, outline_bounds, outline_mask, show_grid

SIZE = 64
ROWS, COLS = (2, 5), (10, 14)  # the mask's cells: rows 2, 3, 4 and columns 10 .. 13


def known_mask() -> np.ndarray:
    mask = np.zeros((SIZE, SIZE), dtype=bool)
    mask[ROWS[0]:ROWS[1], COLS[0]:COLS[1]] = True
    return mask


def lands_on_its_cells(bounds: tuple[float, float, float, float]) -> bool:
    """Whether an outline's (x_min, x_max, y_min, y_max) runs along the known mask's cell edges (±0.5 cell)."""
    x0, x1, y0, y1 = bounds
    return bool(np.allclose([x0, x1, y0, y1], [COLS[0], COLS[1], ROWS[0], ROWS[1]], atol=0.5))


def test_grid_extent_puts_row_zero_at_the_top():
    assert grid_extent((64, 32)) == (0.0, 32.0, 64.0, 0.0)


def test_an_outline_lands_on_the_cells_of_its_mask():
    ax = Figure().subplots()
    show_grid(ax, np.random.default_rng(0).random((SIZE, SIZE, 3)))
    contours = outline_mask(ax, known_mask())
    assert lands_on_its_cells(outline_bounds(contours)), outline_bounds(contours)
    # and it is drawn where the image shows those cells: y grows downwards, row 0 at the top
    assert ax.get_ylim()[0] > ax.get_ylim()[1]


def test_an_outline_at_the_border_is_closed_and_stays_on_the_grid():
    mask = np.zeros((8, 8), dtype=bool)
    mask[0:2, 6:8] = True
    bounds = outline_bounds(outline_mask(Figure().subplots(), mask))
    assert np.allclose(bounds, (6, 8, 0, 2), atol=0.5), bounds


def test_the_check_catches_the_old_show_move_flip():
    """Notebook 07's old drawing, outline by hand: the same check finds it mirrored (rows 59-62, not 2-4)."""
    ax = Figure().subplots()
    ax.imshow(np.zeros((SIZE, SIZE, 3)), extent=(0, SIZE, SIZE, 0))
    old = ax.contour(known_mask(), levels=[0.5], extent=(0, SIZE, 0, SIZE), origin="upper")
    bounds = outline_bounds(old)
    assert not lands_on_its_cells(bounds)
    assert bounds[2] > SIZE / 2  # drawn in the bottom half of the picture, on empty table


def test_an_empty_mask_has_no_outline_and_bad_shapes_are_refused():
    ax = Figure().subplots()
    assert outline_mask(ax, np.zeros((4, 4), dtype=bool)) is None
    with pytest.raises(ValueError, match="expected \\(rows, cols\\)"):
        outline_mask(ax, np.zeros((4, 4, 2)))
    with pytest.raises(ValueError, match="no colour bar"):
        show_grid(ax, np.zeros((4, 4, 3)), colorbar="height (mm)")


def test_show_grid_labels_its_axes_and_colour_bar():
    fig = Figure()
    ax = fig.subplots()
    show_grid(ax, np.arange(16.0).reshape(4, 4), colorbar="height (mm)")
    assert ax.get_xlabel() == "column (pixel)" and ax.get_ylabel() == "row (pixel)"
    assert any(a.get_ylabel() == "height (mm)" for a in fig.axes if a is not ax)
