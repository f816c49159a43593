"""Figures of the masker for notebooks 04 and 06 (§3, App. A.1; Tables 1 and 3).

Every function returns a matplotlib figure and never calls ``plt.show``.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import numpy as np
import torch
from matplotlib.figure import Figure

from lgm_lite.masker.metrics import argmax_location
from lgm_lite.viz import pyplot


def show_patches(image: np.ndarray, patch: int, title: str = "") -> Figure:
    """The colour image with the k x k patch grid drawn over it, and patch 0, 1, ... numbered along the first row."""
    fig, ax = pyplot().subplots(figsize=(4.5, 4.5), layout="constrained")
    ax.imshow(image, interpolation="nearest")
    side = image.shape[0]
    for edge in range(0, side + 1, patch):
        ax.axhline(edge - 0.5, color="white", linewidth=0.4)
        ax.axvline(edge - 0.5, color="white", linewidth=0.4)
    for i in range(min(4, side // patch)):
        ax.text(i * patch + patch / 2, patch / 2, str(i), color="white", ha="center", va="center", fontsize=7)
    ax.set_title(title or f"{(side // patch) ** 2} patches of {patch} x {patch} pixels", fontsize=10)
    ax.axis("off")
    return fig


def show_positional_encoding(encoding: torch.Tensor, grid: int, dims: Sequence[int] = (0, 8),
                             title: str = "sinusoidal encoding") -> Figure:  # fmt: skip
    """The sinusoidal encoding as a (position x dimension) heatmap, and two dimensions laid out over the patch grid."""
    fig, axes = pyplot().subplots(1, 3, figsize=(12, 3.6), layout="constrained")
    axes[0].imshow(encoding.numpy(), aspect="auto", cmap="RdBu", vmin=-1, vmax=1, interpolation="nearest")
    axes[0].set(xlabel="dimension", ylabel="position", title=title)
    for ax, dim in zip(axes[1:], dims):
        ax.imshow(encoding[: grid * grid, dim].reshape(grid, grid).numpy(), cmap="RdBu", vmin=-1, vmax=1)
        ax.set_title(f"dimension {dim} over the {grid} x {grid} patch grid", fontsize=10)
        ax.axis("off")
    return fig


def show_relative_bias(model: torch.nn.Module, encoder: str = "place", layer: int = 0) -> Figure:
    """A Transformer masker's learned attention bias per patch offset, one panel per head.

    Panel centre: a patch attending to itself; a pixel ``(dr, dc)`` from the centre: the bias added
    when the patch ``dr`` rows and ``dc`` columns away is attended to. ``encoder``: ``"shared"``,
    ``"grasp"`` or ``"place"``.
    """
    if not model.config.relative_bias:
        raise ValueError("this Transformer has no relative-offset bias; expected one with relative_bias=True")
    stack = model.shared if encoder == "shared" else model.split[encoder]
    bias = stack.layers[layer].attn.rel_bias.detach()
    heads, span = bias.shape[0], int(round(bias.shape[1] ** 0.5))
    fig, axes = pyplot().subplots(1, heads, figsize=(3 * heads, 3.2), layout="constrained", squeeze=False)
    limit = float(bias.abs().max()) or 1.0
    for head, ax in enumerate(axes[0]):
        ax.imshow(bias[head].reshape(span, span).numpy(), cmap="RdBu_r", vmin=-limit, vmax=limit)
        ax.set_title(f"{encoder} layer {layer}, head {head}", fontsize=10)
        ax.axis("off")
    return fig


def _probabilities(logits: torch.Tensor) -> np.ndarray:
    return torch.softmax(logits, 0)[1].numpy()


def show_predictions(images: np.ndarray, commands: Sequence[str], outputs: dict[str, torch.Tensor],
                     targets: Sequence[dict] | None = None, wrap: int = 34) -> Figure:  # fmt: skip
    """One row per example: the image and command, the grasp mask, the place mask (probabilities, argmax marked).

    ``images``: (B, H, W, 3) uint8 colour images; ``outputs``: a masker's logits (B, 2, n, n).
    ``targets`` (optional, one dict per example with ``grasp_mask`` and ``place_mask`` at H x W)
    outline the reference masks.
    """
    count = len(commands)
    fig, axes = pyplot().subplots(count, 3, figsize=(9, 3.1 * count), layout="constrained", squeeze=False)
    for i in range(count):
        axes[i, 0].imshow(images[i], interpolation="nearest")
        axes[i, 0].set_title("\n".join(textwrap.wrap(commands[i], wrap)), fontsize=9)
        for j, kind in enumerate(("grasp", "place"), start=1):
            prob = _probabilities(outputs[f"{kind}_mask"][i])
            ax = axes[i, j]
            ax.imshow(images[i], interpolation="nearest", extent=(0, prob.shape[1], prob.shape[0], 0))
            ax.imshow(prob, cmap="magma", alpha=0.6, vmin=0, vmax=1, extent=(0, prob.shape[1], prob.shape[0], 0))
            row, col = argmax_location(prob)
            ax.plot(col + 0.5, row + 0.5, "c+", markersize=12, markeredgewidth=2)
            if targets is not None:
                ref = np.asarray(targets[i][f"{kind}_mask"], dtype=float)
                scale = prob.shape[0] / ref.shape[0]
                extent = (0, ref.shape[1] * scale, ref.shape[0] * scale, 0)
                ax.contour(ref, levels=[0.5], colors=["cyan"], linewidths=1.2, extent=extent, origin="upper")
            ax.set_title(f"{kind} mask (+ argmax, outline: reference)", fontsize=9)
    for ax in axes.ravel():
        ax.axis("off")
    return fig


def show_training_history(history: list[dict]) -> Figure:
    """Dev block accuracy and IES after each epoch of a training run."""
    fig, (a, b) = pyplot().subplots(1, 2, figsize=(9, 3.2), layout="constrained")
    steps = [h["step"] for h in history]
    a.plot(steps, [h["block_accuracy"] for h in history], "o-")
    a.set(xlabel="training step", ylabel="dev block accuracy", ylim=(0, 1.02))
    b.plot(steps, [h["ies"] for h in history], "o-", color="tab:orange")
    b.set(xlabel="training step", ylabel="dev IES (block lengths)")
    return fig


def show_table(cells: list[dict], paper: dict, key: Sequence[str], label: str) -> Figure:
    """Ours against the paper's block accuracy as paired bars, one pair per table row."""
    names = [" / ".join(str(c[k]) for k in key) for c in cells]
    ours = [c["block_accuracy"] for c in cells]
    theirs = [paper[tuple(c[k] for k in key)][0] for c in cells]
    x = np.arange(len(cells))
    fig, ax = pyplot().subplots(figsize=(max(6, 1.1 * len(cells)), 3.4), layout="constrained")
    ax.bar(x - 0.2, ours, 0.4, label="lgm_lite")
    ax.bar(x + 0.2, theirs, 0.4, label="paper")
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set(ylabel="block accuracy", ylim=(0, 1.05), title=label)
    ax.legend(loc="lower right")
    return fig
