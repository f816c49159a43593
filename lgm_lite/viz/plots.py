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
from lgm_lite.world.geometry import BLOCK_SIZE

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
    colorbar: str = "Q",
) -> Figure:
    """Pixel-wise Q maps, one panel per gripper rotation, as heatmaps over the (greyed) colour image.

    ``q`` is ``(R, h, w)`` at any resolution that divides the image's (it is
    upsampled by repetition); ``angles`` are the finger directions in radians.
    Pixels outside ``mask`` (the common-sense mask) are left uncoloured. The
    best action over all panels is marked with a cross. ``colorbar`` labels the
    shared colour bar (the quantity and its unit). Panels are drawn with
    :func:`lgm_lite.viz.grids.show_grid`, in heightmap pixels.
    """
    from lgm_lite.viz.grids import show_grid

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
        if k >= rotations:
            ax.axis("off")
            continue
        labels = ("column (pixel)" if k // cols == rows - 1 else "", "row (pixel)" if k % cols == 0 else "")
        show_grid(ax, color.mean(axis=2), cmap="gray", vmin=0, vmax=255, axis_labels=labels)
        image = show_grid(ax, shown[k], title=f"{np.degrees(angles[k]):.1f} deg", cmap="viridis", alpha=alpha,
                          vmin=vmin, vmax=vmax, axis_labels=labels)  # fmt: skip
        if k == best[0]:
            ax.plot(best[2] + 0.5, best[1] + 0.5, "rx", markersize=12, markeredgewidth=2)
    if image is not None:
        fig.colorbar(image, ax=axes.tolist(), shrink=0.8, label=colorbar)
    fig.suptitle(title)
    return fig


def plot_curves(
    x: np.ndarray, series: dict[str, np.ndarray], xlabel: str, title: str = "", ylabel: str | None = None
) -> Figure:
    """Line plot of several named series against ``x`` (for example training curves), on [0, 1].

    ``ylabel`` names the y axis with its unit (e.g. ``"share of trials (0-1)"``).
    """
    fig, ax = pyplot().subplots(figsize=(7, 3.5), dpi=DPI, layout="constrained")
    for name, values in series.items():
        ax.plot(x, values, label=name)
    ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    return fig


# -- seeing a stack: heights, a profile and an oblique view -------------------------------------
OBLIQUE_SIZE = (320, 240)
"""Width and height, in pixels, of :func:`oblique_render`'s image."""
BLOCK_MM = BLOCK_SIZE * 1000.0
"""A cube's edge in millimetres, for the height profile's guide lines."""


def oblique_render(
    world: Any,
    target: tuple[float, float, float] | None = None,
    yaw: float = 60.0,
    pitch: float = -20.0,
    distance: float = 0.55,
    size: tuple[int, int] = OBLIQUE_SIZE,
) -> np.ndarray:
    """An RGB picture of ``world`` (a :class:`~lgm_lite.world.BlockWorld`) from above and to the side.

    The policy never sees this view: its camera looks straight down (App. B.2), so a stack shows only
    its top block. This renders the same PyBullet scene with a perspective camera ``distance`` metres
    from ``target`` (default: the workspace centre, 5 cm up), turned ``yaw`` degrees about the vertical
    and tilted ``pitch`` degrees (negative: looking down), with PyBullet's TinyRenderer. Nothing in the
    world changes. Returns ``(height, width, 3)`` uint8.
    """
    import pybullet as p

    width, height = int(size[0]), int(size[1])
    if width < 16 or height < 16:
        raise ValueError(f"size {size!r} is too small; expected (width, height) of at least 16 pixels each")
    if target is None:
        ws = world.workspace
        target = (ws.center_x, ws.center_y, 0.05)
    view = p.computeViewMatrixFromYawPitchRoll(cameraTargetPosition=list(target), distance=distance, yaw=yaw,
                                               pitch=pitch, roll=0.0, upAxisIndex=2)  # fmt: skip
    projection = p.computeProjectionMatrixFOV(fov=40.0, aspect=width / height, nearVal=0.05, farVal=3.0)
    _, _, rgba, _, _ = p.getCameraImage(width, height, view, projection, renderer=p.ER_TINY_RENDERER,
                                        physicsClientId=world.client)  # fmt: skip
    return np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3])


def highest_spot(depth: np.ndarray, within: float = 0.005) -> tuple[float, float]:
    """``(row, col)`` of the centre of the highest surface: the mean of the pixels within ``within`` metres
    of the heightmap's maximum (the middle of the tallest stack's top face, not one of its corners)."""
    depth = np.asarray(depth, dtype=float)
    if depth.ndim != 2:
        raise ValueError(f"a heightmap has shape {depth.shape}; expected (rows, cols)")
    rows, cols = np.nonzero(depth >= depth.max() - within)
    return float(rows.mean()), float(cols.mean())


def height_profile(depth: np.ndarray, row: int | None = None) -> tuple[int, np.ndarray]:
    """The heightmap's row through the middle of its highest surface (or ``row``), and that row's heights
    in millimetres."""
    depth = np.asarray(depth, dtype=float)
    if depth.ndim != 2:
        raise ValueError(f"a heightmap has shape {depth.shape}; expected (rows, cols)")
    if row is None:
        row = int(round(highest_spot(depth)[0]))
    if not 0 <= row < depth.shape[0]:
        raise ValueError(f"row {row} is off the heightmap; expected 0 <= row < {depth.shape[0]}")
    return row, depth[row] * 1000.0


def show_stack_views(obs: Observation, world: Any = None, title: str = "", workspace: Any = None) -> Figure:
    """What a stack looks like to the camera and from the side (App. B.2).

    Panels: the colour top view (only each stack's top block shows), the heightmap in millimetres
    with a colour bar, the height profile along the image row through the highest pixel (dashed on
    the heightmap), against table x in metres, with a guide line at each whole block (50 mm), and,
    when ``world`` is given, an :func:`oblique_render` of the scene. ``workspace`` (default:
    ``world.workspace``, else the standard one) converts columns to table x.
    """
    from lgm_lite.viz.grids import show_grid
    from lgm_lite.world.geometry import Workspace

    workspace = workspace or (world.workspace if world is not None else Workspace())
    panels = 4 if world is not None else 3
    fig, axes = pyplot().subplots(1, panels, figsize=(4.0 * panels, 3.8), dpi=DPI, layout="constrained")
    show_grid(axes[0], obs.color, title="colour, from above")
    heights_mm = np.asarray(obs.depth, dtype=float) * 1000.0
    top = max(float(heights_mm.max()), BLOCK_MM)
    show_grid(axes[1], heights_mm, title="heightmap", colorbar="height above table (mm)", cmap="viridis",
              vmin=0.0, vmax=top)  # fmt: skip
    row, profile = height_profile(obs.depth)
    axes[1].axhline(row + 0.5, color="white", linestyle="--", linewidth=1)
    xs = np.array([workspace.pixel_to_world(row, col)[0] for col in range(profile.size)])
    ax = axes[2]
    ax.plot(xs, profile, color="black", linewidth=1.2)
    for level in np.arange(BLOCK_MM, top + 1.0, BLOCK_MM):
        ax.axhline(level, color="grey", linestyle=":", linewidth=0.8)
        ax.text(xs[0], level, f" {level / BLOCK_MM:.0f} block{'s' if level > BLOCK_MM else ''}", fontsize=7,
                va="bottom", color="grey")  # fmt: skip
    ax.set_xlabel("table x (m)", fontsize=8)
    ax.set_ylabel("height above table (mm)", fontsize=8)
    ax.set_ylim(0, top * 1.12)
    ax.set_title(f"height profile along row {row}", fontsize=9)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    if world is not None:
        spot_row, spot_col = highest_spot(obs.depth)
        x, y = workspace.pixel_to_world(spot_row, spot_col)
        axes[3].imshow(oblique_render(world, target=(x, y, float(obs.depth.max()) / 2)), interpolation="bilinear")
        axes[3].set_title("the same scene from the side (not the policy's view)", fontsize=9)
        axes[3].axis("off")
    if title:
        fig.suptitle(title)
    return fig
