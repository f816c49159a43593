"""Matplotlib views of what the policy sees: the top-down RGB-D observation (paper App. B.2, Fig. 5).

The fixed overhead camera gives a 224 x 224 colour image, a heightmap in metres
above the table and, from the simulator, the index of the block at each pixel.
:func:`show_observation` draws the three side by side; :func:`save_observation_png`
writes the same figure to a PNG without touching pyplot; :func:`overlay_mask` tints
a boolean mask over an image (for example a predicted target region).

Nothing here calls ``plt.show``; figures are returned. Without a display (and
outside a notebook), pyplot is switched to the Agg backend before first use.
"""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from lgm_lite.provenance import atomic_write_bytes
from lgm_lite.world.camera import Observation
from lgm_lite.world.colors import COLORS

FIGSIZE = (12.0, 4.0)
"""Inches of the three-panel observation figure."""
DPI = 100
BACKGROUND_ID_COLOR = (0.92, 0.92, 0.92)
"""Pixels that show no block (id -1) in the id map."""
MASK_COLOR = (1.0, 0.15, 0.15)


def _has_display() -> bool:
    return sys.platform in ("win32", "darwin") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def pyplot() -> Any:
    """``matplotlib.pyplot``, on the Agg backend when there is no display, no notebook and no ``MPLBACKEND``."""
    headless = not _has_display() and "MPLBACKEND" not in os.environ and "ipykernel" not in sys.modules
    if headless and "matplotlib.pyplot" not in sys.modules:
        import matplotlib

        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# -- the id map ------------------------------------------------------------------------
def _block_names(obs: Observation, colors: Sequence[str] | None) -> list[str]:
    if colors is not None:
        return list(colors)
    count = int(obs.ids.max()) + 1 if obs.ids.size and obs.ids.max() >= 0 else 0
    return [f"block {i}" for i in range(count)]


def _block_rgb(index: int, name: str) -> tuple[float, float, float]:
    if name in COLORS:
        return tuple(float(v) for v in COLORS[name])
    import matplotlib

    return tuple(float(v) for v in matplotlib.colormaps["tab10"](index % 10)[:3])


def id_map_rgb(ids: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """An RGB image of a block-id map: each block in its colour, everything else light gray."""
    ids = np.asarray(ids)
    out = np.empty((*ids.shape, 3))
    out[...] = BACKGROUND_ID_COLOR
    for index in np.unique(ids[ids >= 0]):
        name = names[index] if index < len(names) else f"block {index}"
        out[ids == index] = _block_rgb(int(index), name)
    return out


def _id_legend(ax: Axes, ids: np.ndarray, names: Sequence[str]) -> None:
    present = set(np.unique(ids[ids >= 0]).tolist())
    handles = [
        Patch(
            facecolor=_block_rgb(i, name),
            edgecolor="black",
            label=f"{i}: {name}" + ("" if i in present else " (not seen)"),
        )
        for i, name in enumerate(names)
    ]
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)


# -- the three panels -------------------------------------------------------------------
def _pixel_axes(ax: Axes, title: str) -> None:
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("col (x)", fontsize=8)
    ax.set_ylabel("row (-y)", fontsize=8)
    ax.tick_params(labelsize=7)


def draw_observation(
    obs: Observation,
    axes: Sequence[Axes],
    title: str | None = None,
    colors: Sequence[str] | None = None,
) -> Figure:
    """Draw colour, heightmap (colour bar in metres) and id map (legend of block names) on three axes."""
    if len(axes) != 3:
        raise ValueError(f"got {len(axes)} axes; expected 3 (colour, heightmap, ids)")
    ax_color, ax_depth, ax_ids = axes
    fig = ax_color.figure
    ax_color.imshow(obs.color, interpolation="nearest")
    _pixel_axes(ax_color, "colour")
    depth = np.asarray(obs.depth, dtype=float)
    top = max(float(depth.max()) if depth.size else 0.0, 0.05)
    image = ax_depth.imshow(depth, cmap="viridis", vmin=0.0, vmax=top, interpolation="nearest")
    _pixel_axes(ax_depth, "heightmap")
    bar = fig.colorbar(image, ax=ax_depth, fraction=0.046, pad=0.04)
    bar.set_label("height above table (m)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    names = _block_names(obs, colors)
    ax_ids.imshow(id_map_rgb(obs.ids, names), interpolation="nearest")
    _pixel_axes(ax_ids, "block ids")
    _id_legend(ax_ids, np.asarray(obs.ids), names)
    if title:
        fig.suptitle(title)
    return fig


def show_observation(
    obs: Observation,
    axes: Sequence[Axes] | None = None,
    title: str | None = None,
    colors: Sequence[str] | None = None,
) -> Figure:
    """The observation as a figure: colour image, heightmap in metres and block-id map.

    ``axes`` are three axes to draw on; without them a new pyplot figure is made
    (shown by a notebook at the end of the cell; end the cell with ``;`` if it also
    returns the figure). ``colors`` (for example ``world.colors``) names blocks by colour
    in the id legend. Returns the figure; never calls ``plt.show``.
    """
    if axes is None:
        fig, axes = pyplot().subplots(1, 3, figsize=FIGSIZE, dpi=DPI, layout="constrained")
    return draw_observation(obs, list(axes), title=title, colors=colors)


def observation_figure(
    obs: Observation, title: str | None = None, colors: Sequence[str] | None = None, dpi: int = DPI
) -> Figure:
    """A pyplot-free figure of the observation (nothing kept alive by pyplot)."""
    fig = Figure(figsize=FIGSIZE, dpi=dpi, layout="constrained")
    axes = fig.subplots(1, 3)
    return draw_observation(obs, list(axes), title=title, colors=colors)


def save_observation_png(
    obs: Observation,
    path: str | os.PathLike[str],
    colors: Sequence[str] | None = None,
    title: str | None = None,
    dpi: int = DPI,
) -> Path:
    """Write the observation figure to a PNG at ``path`` (``FIGSIZE`` x ``dpi`` pixels), atomically.

    The image is rendered with the Agg canvas into memory, then written to a temporary
    file beside ``path`` and moved into place with ``os.replace``. Returns the path.
    """
    fig = observation_figure(obs, title=title, colors=colors, dpi=dpi)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return atomic_write_bytes(path, buffer.getvalue())


def overlay_mask(
    ax: Axes,
    image: np.ndarray | None,
    mask: np.ndarray,
    color: Any = MASK_COLOR,
    alpha: float = 0.5,
) -> Axes:
    """Draw ``image`` (if given) on ``ax`` and tint the pixels where ``mask`` is true with ``color``.

    ``mask`` is a 2-D boolean array of the image's height and width; ``alpha`` is the
    tint's opacity. Returns ``ax``.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask has shape {mask.shape}; expected a 2-D (rows, cols) array")
    if image is not None:
        image = np.asarray(image)
        if image.shape[:2] != mask.shape:
            raise ValueError(f"mask has shape {mask.shape} but the image is {image.shape[:2]}; expected them to agree")
        ax.imshow(image, interpolation="nearest", cmap="gray" if image.ndim == 2 else None)
    tint = np.zeros((*mask.shape, 4))
    tint[..., :3] = to_rgb(color)
    tint[..., 3] = np.where(mask, float(alpha), 0.0)
    ax.imshow(tint, interpolation="nearest")
    return ax


def show_top_views(views: dict[str, Observation], size: float = 4.0) -> Figure:
    """Colour images of several observations side by side, titled by the dict's keys."""
    fig, axes = pyplot().subplots(1, len(views), figsize=(size * len(views), size), dpi=DPI, layout="constrained")
    for ax, (name, obs) in zip(np.atleast_1d(axes), views.items()):
        ax.imshow(obs.color, interpolation="nearest")
        ax.set_title(name)
        ax.axis("off")
    return fig


def show_q_maps(
    color: np.ndarray,
    q: np.ndarray,
    angles: Sequence[float],
    mask: np.ndarray | None = None,
    title: str = "Q per rotation",
    alpha: float = 0.85,
) -> Figure:
    """Pixel-wise Q maps, one panel per gripper rotation, as heatmaps over the (greyed) colour image.

    ``q`` is ``(R, h, w)`` at any resolution that divides the image's (it is
    upsampled by repetition); ``angles`` are the finger directions in radians.
    Pixels outside ``mask`` (the common-sense mask) are left uncoloured. The
    best action over all panels is marked with a cross.
    """
    rotations, h, w = q.shape
    factor = color.shape[0] // h
    up = np.repeat(np.repeat(q, factor, axis=1), factor, axis=2)
    shown = np.where(mask[None], up, np.nan) if mask is not None else up
    vmin, vmax = np.nanmin(shown), np.nanmax(shown)
    cols = min(rotations, 4)
    rows = int(np.ceil(rotations / cols))
    fig, axes = pyplot().subplots(rows, cols, figsize=(3.0 * cols, 3.0 * rows), dpi=DPI, layout="constrained")
    axes = np.atleast_1d(axes).ravel()
    best = np.unravel_index(int(np.nanargmax(shown)), shown.shape)
    image = None
    for k, ax in enumerate(axes):
        ax.axis("off")
        if k >= rotations:
            continue
        ax.imshow(color.mean(axis=2), cmap="gray", vmin=0, vmax=255, interpolation="nearest")
        image = ax.imshow(shown[k], cmap="viridis", alpha=alpha, vmin=vmin, vmax=vmax, interpolation="nearest")
        ax.set_title(f"{np.degrees(angles[k]):.1f} deg", fontsize=9)
        if k == best[0]:
            ax.plot(best[2], best[1], "rx", markersize=12, markeredgewidth=2)
    if image is not None:
        fig.colorbar(image, ax=axes.tolist(), shrink=0.8, label="Q")
    fig.suptitle(title)
    return fig


def plot_curves(x: np.ndarray, series: dict[str, np.ndarray], xlabel: str, title: str = "") -> Figure:
    """Line plot of several named series against ``x`` (for example training curves), on [0, 1]."""
    fig, ax = pyplot().subplots(figsize=(7, 3.5), dpi=DPI, layout="constrained")
    for name, values in series.items():
        ax.plot(x, values, label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    return fig
