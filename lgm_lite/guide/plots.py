"""Pictures of the fusion of App. B.1: the mask, the common-sense mask, M, Q, Q' and the action, at 224 x 224."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from lgm_lite.guide.fusion import Fusion, upsample
from lgm_lite.provenance import atomic_write_bytes
from lgm_lite.spotq.network import DOWNSAMPLE
from lgm_lite.viz import overlay_mask, pyplot


def _best_over_rotations(q: np.ndarray) -> np.ndarray:
    """The best value over rotations at each cell, upsampled to the image (R: copy to the pixels)."""
    return upsample(q.max(axis=0), DOWNSAMPLE)


def fusion_figure(color: np.ndarray, fusion: Fusion, title: str = ""):
    """Five panels over the image: predicted mask, common-sense mask, binary M, Q and Q' (with the action)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.8), dpi=80, layout="constrained")
    grey = color.mean(axis=2)
    action = fusion.action
    row, col = action.pixel
    predicted = fusion.predicted if fusion.predicted is not None else np.ones(grey.shape)
    panels = [
        ("masker: P(act here)" if fusion.predicted is not None else "RL only: all ones", predicted, "magma"),
        ("common-sense mask", fusion.common_sense.astype(float), None),
        (f"M ({fusion.method})", fusion.mask.astype(float), None),
        (f"Q {fusion.primitive} (best rotation)", _best_over_rotations(fusion.q), "viridis"),
        ("Q' = M ⊙ Q", _best_over_rotations(np.where(np.isfinite(fusion.q_fused), fusion.q_fused, np.nan)), "viridis"),
    ]
    for ax, (name, values, cmap) in zip(axes, panels):
        ax.axis("off")
        ax.set_title(name, fontsize=10)
        ax.imshow(grey, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
        if cmap is None:
            overlay_mask(ax, None, values > 0.5, color="cyan", alpha=0.6)
        else:
            image = ax.imshow(values, cmap=cmap, alpha=0.75, interpolation="nearest")
            fig.colorbar(image, ax=ax, shrink=0.7)
    axes[-1].plot(col, row, "rx", markersize=14, markeredgewidth=3)
    axes[0].imshow(color, alpha=0.35, interpolation="nearest")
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
