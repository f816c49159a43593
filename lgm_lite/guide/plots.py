"""Pictures of the fusion of App. B.1: the mask, the common-sense mask, M, Q, Q' and the action, at 224 x 224;
and the blocks segmented from an observation, each in its block's real colour.

Every panel goes through :func:`~lgm_lite.viz.grids.show_grid` (one orientation: cell ``(row, col)`` is the
square ``[col, col + 1] x [row, row + 1]``) and masks are outlined by :func:`~lgm_lite.viz.grids.outline_mask`,
so the action's cross sits at its pixel's centre, ``(col + 0.5, row + 0.5)``.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lgm_lite.guide.fusion import Fusion, upsample
from lgm_lite.provenance import atomic_write_bytes
from lgm_lite.spotq.network import DOWNSAMPLE
from lgm_lite.viz import pyplot
from lgm_lite.viz.grids import outline_mask, show_grid

MASK_COLOUR = "cyan"


def _best_over_rotations(q: np.ndarray) -> np.ndarray:
    """The best value over rotations at each cell, upsampled to the image (R: copy to the pixels)."""
    return upsample(q.max(axis=0), DOWNSAMPLE)


def _tint(ax, mask: np.ndarray, colour: str = MASK_COLOUR, alpha: float = 0.45) -> None:
    """A translucent fill and an outline of ``mask`` (nothing when it is empty)."""
    from matplotlib.colors import ListedColormap

    mask = np.asarray(mask, dtype=bool)
    if mask.any():
        show_grid(ax, np.where(mask, 1.0, np.nan), cmap=ListedColormap([colour]), alpha=alpha, axis_labels=None)
        outline_mask(ax, mask, color=colour, linewidth=1.0)


def fusion_figure(color: np.ndarray, fusion: Fusion, title: str = ""):
    """Five panels over the image: predicted mask, common-sense mask, binary M, Q and Q' (with the action).

    The panel titles name the fusion's primitive (``Q grasp`` or ``Q place``); the red cross is the action,
    the argmax of Q' over every rotation.
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.8), dpi=80, layout="constrained")
    grey = color.mean(axis=2)
    action = fusion.action
    row, col = action.pixel
    predicted = fusion.predicted if fusion.predicted is not None else np.ones(grey.shape)
    q_fused = np.where(np.isfinite(fusion.q_fused), fusion.q_fused, np.nan)
    panels = [
        ("masker: P(act here)" if fusion.predicted is not None else "RL only: all ones", predicted, "magma",
         "P(act here) (probability)"),
        ("common-sense mask", fusion.common_sense, None, None),
        (f"M ({fusion.method})", fusion.mask, None, None),
        (f"Q {fusion.primitive} (best rotation)", _best_over_rotations(fusion.q), "viridis",
         f"Q {fusion.primitive} (discounted return)"),
        (f"Q' = M ⊙ Q ({fusion.primitive})", _best_over_rotations(q_fused), "viridis",
         f"Q' {fusion.primitive} (discounted return)"),
    ]  # fmt: skip
    for ax, (name, values, cmap, unit) in zip(axes, panels):
        show_grid(ax, grey, name, cmap="gray", vmin=0, vmax=255, axis_labels=None)
        if cmap is None:
            _tint(ax, values)
        else:
            scale = {"vmin": 0.0, "vmax": 1.0} if cmap == "magma" else {}  # a probability spans [0, 1]
            show_grid(ax, values, name, colorbar=unit, cmap=cmap, alpha=0.75, axis_labels=None, **scale)
    axes[-1].plot(col + 0.5, row + 0.5, "rx", markersize=14, markeredgewidth=3)
    show_grid(axes[0], color, alpha=0.35, axis_labels=None)  # the scene in colour, faintly, under the mask
    degrees = np.degrees(action.angle)
    fig.suptitle(title or f"{fusion.primitive} at pixel ({row}, {col}), {degrees:.1f} deg, Q = {action.q_value:.3f}")
    return fig


def save_fusion_png(color: np.ndarray, fusion: Fusion, path: str | Path, title: str = "") -> Path:
    """Write :func:`fusion_figure` as a PNG, atomically."""
    fig = fusion_figure(color, fusion, title)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    pyplot().close(fig)
    return atomic_write_bytes(path, buffer.getvalue())


# -- segments in the blocks' colours --------------------------------------------------------------------
def segment_names(segments: np.ndarray, ids: np.ndarray, colors: Sequence[str]) -> list[str]:
    """The colour name of each segment (label 0..K-1): the block the simulator shows under most of its pixels.

    A check of the segmentation for the picture only; the agent never reads the simulator's ids. A segment
    over no block is ``"?"``.
    """
    segments, ids = np.asarray(segments), np.asarray(ids)
    if segments.shape != ids.shape:
        raise ValueError(f"segments have shape {segments.shape} but the ids {ids.shape}; expected them to agree")
    names = []
    for label in range(int(segments.max()) + 1 if segments.size else 0):
        under = ids[(segments == label) & (ids >= 0)]
        names.append(str(colors[int(np.bincount(under).argmax())]) if under.size else "?")
    return names


def segments_figure(obs, colors: Sequence[str], segments: np.ndarray | None = None):
    """The colour image beside the blocks segmented from colour and height, each drawn in its block's real
    colour (:func:`~lgm_lite.viz.plots.id_map_rgb`, :data:`~lgm_lite.world.colors.COLORS`), with a legend."""
    from matplotlib.patches import Patch

    from lgm_lite.spotq.segments import segment_blocks
    from lgm_lite.viz.plots import id_map_rgb
    from lgm_lite.world.colors import COLORS

    if segments is None:
        segments = segment_blocks(obs.color, obs.depth)
    names = segment_names(segments, obs.ids, colors)
    fig, axes = pyplot().subplots(1, 2, figsize=(9.5, 4), dpi=90, layout="constrained")
    show_grid(axes[0], obs.color, f"scene: {', '.join(colors)}")
    show_grid(axes[1], id_map_rgb(segments, names), f"{len(names)} blocks segmented from colour + height")
    for label in range(len(names)):
        outline_mask(axes[1], segments == label, color="black", linewidth=0.6)
    handles = [Patch(facecolor=COLORS.get(n, (0.5, 0.5, 0.5)), edgecolor="black", label=f"segment {k}: {n}")
               for k, n in enumerate(names)]  # fmt: skip
    axes[1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return fig
