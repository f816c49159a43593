"""Figures of the template-command dataset for notebook 03 (§4.1, §4.3).

Each function takes a :class:`~lgm_lite.commands.dataset.CommandDataset` (or the
dict of :func:`~lgm_lite.commands.build.dataset_stats`) and returns a matplotlib
figure; none calls ``plt.show``. Masks are tinted over the colour image with
:func:`lgm_lite.viz.overlay_mask` and outlined: ``M^grasp`` in cyan, ``M^place`` in magenta;
the grasp pixel is an x and the place pixel a +.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from lgm_lite.commands.augment import DEPTH_RANGE, VARIANTS, flip_array
from lgm_lite.viz import overlay_mask, pyplot
from lgm_lite.viz.plots import id_map_rgb
from lgm_lite.world.colors import COLOR_NAMES

GRASP_COLOR = "cyan"
PLACE_COLOR = "magenta"


def state_rgb(state: np.ndarray) -> np.ndarray:
    """An RGB picture of a state map ``S^t``: each block in its colour, background light gray."""
    return id_map_rgb(np.asarray(state) - 1, COLOR_NAMES)


def draw_sample(ax: Axes, dataset, row: int, flip: str = "identity", wrap: int = 28) -> Axes:
    """The colour image of example ``row`` under ``flip``, both masks, both action pixels and the command."""
    t = dataset.targets(row, flip)
    image = flip_array(dataset.examples["color"][row], flip)
    overlay_mask(ax, image, t["grasp_mask"], color=GRASP_COLOR, alpha=0.25)
    overlay_mask(ax, None, t["place_mask"], color=PLACE_COLOR, alpha=0.25)
    for mask, color in ((t["grasp_mask"], GRASP_COLOR), (t["place_mask"], PLACE_COLOR)):
        if mask.any():
            ax.contour(mask.astype(float), levels=[0.5], colors=[color], linewidths=1.5)
    (gr, gc), (pr, pc) = t["grasp_pixel"], t["place_pixel"]
    ax.plot(gc, gr, "x", color="black", markersize=8, markeredgewidth=2)
    ax.plot(pc, pr, "+", color="black", markersize=10, markeredgewidth=2)
    ax.set_title("\n".join(textwrap.wrap(t["command"], wrap)), fontsize=9)
    ax.axis("off")
    return ax


def _grid(count: int, ncols: int, size: float = 3.0) -> tuple[Figure, np.ndarray]:
    nrows = max(1, int(np.ceil(count / ncols)))
    fig, axes = pyplot().subplots(nrows, ncols, figsize=(size * ncols, size * nrows + 0.3), layout="constrained")
    axes = np.atleast_1d(axes).ravel()
    for ax in axes[count:]:
        ax.axis("off")
    return fig, axes


def show_pairs(dataset, rows: Sequence[int], ncols: int = 4) -> Figure:
    """Several pairs with their commands, masks overlaid (cyan grasp, magenta place)."""
    fig, axes = _grid(len(rows), ncols)
    for ax, row in zip(axes, rows):
        draw_sample(ax, dataset, int(row))
    fig.suptitle(f"{dataset.task}: M^grasp (cyan, x = grasp pixel), M^place (magenta, + = place pixel)")
    return fig


def show_targets(dataset, row: int, flip: str = "identity") -> Figure:
    """Everything one example holds: the inputs, M^grasp, M^place, S^grasp and S^place."""
    t = dataset.targets(row, flip)
    depth = flip_array(dataset.examples["depth"][row], flip)
    panels = [
        ("colour input", flip_array(dataset.examples["color"][row], flip), {}),
        ("height input (m)", depth, {"cmap": "viridis", "vmin": 0.0, "vmax": max(float(depth.max()), 0.05)}),
        ("M^grasp", t["grasp_mask"], {"cmap": "gray"}),
        ("M^place", t["place_mask"], {"cmap": "gray"}),
        ("S^grasp (before the grasp)", state_rgb(t["grasp_state"]), {}),
        ("S^place (after the place)", state_rgb(t["place_state"]), {}),
    ]
    fig, axes = _grid(len(panels), 3)
    for ax, (title, image, style) in zip(axes, panels):
        ax.imshow(image, interpolation="nearest", **style)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    fig.suptitle(t["command"])
    return fig


def show_flips(dataset, row: int) -> Figure:
    """Example ``row`` under the identity and the four flips: the masks and pixels move with the image."""
    fig, axes = _grid(len(VARIANTS), len(VARIANTS))
    for ax, flip in zip(axes, VARIANTS):
        draw_sample(ax, dataset, row, flip)
        ax.set_title(f"{flip}\n" + ax.get_title(), fontsize=9)
    return fig


def show_noise(dataset, row: int) -> Figure:
    """The clean input of example ``row`` and its noisy copies (colour clipped to [0, 1] for display; height too)."""
    copies = max(dataset.copies, 1)
    fig, axes = pyplot().subplots(2, copies, figsize=(3.2 * copies, 6.4), layout="constrained", squeeze=False)
    for copy in range(copies):
        x = dataset.inputs(row, "identity", copy)
        axes[0, copy].imshow(np.clip(x[:3].transpose(1, 2, 0), 0, 1), interpolation="nearest")
        axes[0, copy].set_title("clean" if copy == 0 else f"noisy copy {copy}", fontsize=10)
        axes[1, copy].imshow(x[3] * DEPTH_RANGE, cmap="viridis", interpolation="nearest", vmin=-0.05, vmax=0.25)
        axes[1, copy].set_title("height channel (m)", fontsize=10)
        for ax in axes[:, copy]:
            ax.axis("off")
    fig.suptitle(f"N(0, {dataset.sigma}) pixelwise noise on inputs scaled to [0, 1]")
    return fig


def show_split_sizes(stats: dict) -> Figure:
    """Base and augmented sample counts of every split, from :func:`~lgm_lite.commands.build.dataset_stats`."""
    names = list(stats["splits"])
    base = [stats["splits"][n]["base"] for n in names]
    augmented = [stats["splits"][n]["augmented"] for n in names]
    fig, ax = pyplot().subplots(figsize=(max(6.0, 0.45 * len(names)), 3.5), layout="constrained")
    x = np.arange(len(names))
    ax.bar(x - 0.2, base, 0.4, label="base examples")
    ax.bar(x + 0.2, augmented, 0.4, label="samples after augmentation")
    ax.set_yscale("log")
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=8)
    ax.legend()
    ax.set_title(f"{stats['task']}: split sizes")
    return fig


def pair_matrix(stats: dict) -> np.ndarray:
    """Counts of each order-invariant colour pair as a symmetric 8 x 8 matrix (in the world's colour order)."""
    n = len(COLOR_NAMES)
    matrix = np.zeros((n, n), dtype=int)
    for key, count in stats.get("colour_pairs", {}).items():
        a, b = (COLOR_NAMES.index(c) for c in key.split("+"))
        matrix[a, b] = matrix[b, a] = count
    return matrix


def show_heldout_pairs(stats: dict) -> Figure:
    """For each compositional fold, the colour-pair counts with the held-out pairs outlined in red."""
    folds = stats["folds"]
    matrix = pair_matrix(stats)
    fig, axes = _grid(max(len(folds), 1), max(len(folds), 1), size=3.4)
    n = len(COLOR_NAMES)
    for ax, (index, fold) in zip(axes, folds.items()):
        ax.imshow(matrix, cmap="Blues", interpolation="nearest")
        for key in fold["heldout_pairs"]:
            a, b = (COLOR_NAMES.index(c) for c in key.split("+"))
            for r, c in ((a, b), (b, a)):
                ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=2))
        ax.set_xticks(range(n), COLOR_NAMES, rotation=90, fontsize=7)
        ax.set_yticks(range(n), COLOR_NAMES, fontsize=7)
        ax.set_title(f"fold {index}: {fold['heldout_fraction']:.0%} held out", fontsize=10)
    fig.suptitle(f"{stats['task']}: colour-pair counts; red = held out from training, tested")
    return fig
