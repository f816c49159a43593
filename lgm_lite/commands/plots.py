"""Figures of the template-command dataset for notebook 03 (§4.1, §4.3).

Each function takes a :class:`~lgm_lite.commands.dataset.CommandDataset` (or the
dict of :func:`~lgm_lite.commands.build.dataset_stats`) and returns a matplotlib
figure; none calls ``plt.show``. Images and maps are drawn with
:func:`lgm_lite.viz.grids.show_grid`; masks are tinted (:func:`tint`) and outlined with
:func:`lgm_lite.viz.grids.outline_mask`: ``M^grasp`` in cyan, ``M^place`` in magenta; the grasp
pixel is an x and the place pixel a +. Anything coloured by block uses the blocks' own colours
(:data:`lgm_lite.world.colors.COLORS`).
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from lgm_lite.commands.augment import DEPTH_RANGE, VARIANTS, flip_array
from lgm_lite.viz import pyplot
from lgm_lite.viz.grids import outline_mask, show_grid
from lgm_lite.viz.plots import id_map_rgb
from lgm_lite.world.colors import COLOR_NAMES, COLORS

GRASP_COLOR = "cyan"
PLACE_COLOR = "magenta"


def state_rgb(state: np.ndarray) -> np.ndarray:
    """An RGB picture of a state map ``S^t``: each block in its colour, background light gray."""
    return id_map_rgb(np.asarray(state) - 1, COLOR_NAMES)


def tint(mask: np.ndarray, color: str, alpha: float) -> np.ndarray:
    """An RGBA layer that tints the true pixels of ``mask`` with ``color`` (for :func:`show_grid` over an image)."""
    mask = np.asarray(mask, dtype=bool)
    layer = np.zeros((*mask.shape, 4))
    layer[..., :3] = to_rgb(color)
    layer[..., 3] = np.where(mask, alpha, 0.0)
    return layer


def draw_sample(ax: Axes, dataset, row: int, flip: str = "identity", wrap: int = 28) -> Axes:
    """The colour image of example ``row`` under ``flip``, both masks, both action pixels and the command."""
    t = dataset.targets(row, flip)
    image = flip_array(dataset.examples["color"][row], flip)
    show_grid(ax, image, axis_labels=None)
    for mask, color in ((t["grasp_mask"], GRASP_COLOR), (t["place_mask"], PLACE_COLOR)):
        show_grid(ax, tint(mask, color, 0.25), axis_labels=None)
        outline_mask(ax, mask, color=color)
    (gr, gc), (pr, pc) = t["grasp_pixel"], t["place_pixel"]
    ax.plot(gc + 0.5, gr + 0.5, "x", color="black", markersize=8, markeredgewidth=2)
    ax.plot(pc + 0.5, pr + 0.5, "+", color="black", markersize=10, markeredgewidth=2)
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
    mask_style = {"cmap": "gray", "vmin": 0, "vmax": 1, "colorbar": "in the mask (1) or not (0)"}
    panels = [
        ("colour input", flip_array(dataset.examples["color"][row], flip), {}),
        ("height input", depth, {"cmap": "viridis", "vmin": 0.0, "vmax": max(float(depth.max()), 0.05),
                                 "colorbar": "height above the table (m)"}),
        ("M^grasp", t["grasp_mask"].astype(float), mask_style),
        ("M^place", t["place_mask"].astype(float), mask_style),
        ("S^grasp (before the grasp)", state_rgb(t["grasp_state"]), {}),
        ("S^place (after the place)", state_rgb(t["place_state"]), {}),
    ]
    fig, axes = _grid(len(panels), 3, size=3.4)
    for ax, (title, image, style) in zip(axes, panels):
        show_grid(ax, image, title, **style)
    present = sorted((set(np.unique(t["grasp_state"])) | set(np.unique(t["place_state"]))) - {0})
    handles = [Patch(facecolor=COLORS[COLOR_NAMES[int(k) - 1]], label=COLOR_NAMES[int(k) - 1]) for k in present]
    fig.legend(handles=handles, loc="lower center", ncols=max(len(handles), 1), fontsize=8, title="S^t classes")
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
        show_grid(axes[0, copy], np.clip(x[:3].transpose(1, 2, 0), 0, 1), "clean" if copy == 0 else
                  f"noisy copy {copy}")  # fmt: skip
        show_grid(axes[1, copy], x[3] * DEPTH_RANGE, "height channel", cmap="viridis", vmin=-0.05, vmax=0.25,
                  colorbar="height (m)")  # fmt: skip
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
    ax.set_ylabel("samples (log scale)")
    ax.set_xlabel("split")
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
    image = None
    for ax, (index, fold) in zip(axes, folds.items()):
        image = ax.imshow(matrix, cmap="Blues", interpolation="nearest", vmin=0)
        for key in fold["heldout_pairs"]:
            a, b = (COLOR_NAMES.index(c) for c in key.split("+"))
            for r, c in ((a, b), (b, a)):
                ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=2))
        ax.set_xticks(range(n), COLOR_NAMES, rotation=90, fontsize=7)
        ax.set_yticks(range(n), COLOR_NAMES, fontsize=7)
        ax.set_xlabel("colour of one block", fontsize=8)
        ax.set_ylabel("colour of the other block", fontsize=8)
        ax.set_title(f"fold {index}: {fold['heldout_fraction']:.0%} held out", fontsize=10)
    if image is not None:
        fig.colorbar(image, ax=list(axes[: len(folds)]), shrink=0.8, label="recorded pairs (all splits)")
    fig.suptitle(f"{stats['task']}: colour-pair counts (order-invariant); red = held out from training, tested")
    return fig


def colour_roles(dataset) -> dict[str, dict[str, int]]:
    """Per colour, how the pairs of ``dataset`` (one split, base examples) use it (§4.1, §4.3).

    ``grasped``: pairs whose command names it first (*a*, the block moved); ``target``: pairs naming it
    second (*b*); ``pairs``: both together (a command never names one colour twice); ``scenes``: pairs
    whose scene held a block of that colour at all; ``uniform``: the pairs expected to name it if *a* and
    *b* were any two blocks of the scene, whatever their colour (2 / blocks in the scene, summed over the
    scenes that hold it). The roles come from the examples' ``grasped`` and ``target`` block indices, as
    :func:`~lgm_lite.commands.build.dataset_stats` counts its colour pairs.
    """
    examples = dataset.examples
    roles: dict[str, dict] = {c: {"grasped": 0, "target": 0, "pairs": 0, "scenes": 0, "uniform": 0.0}
                              for c in COLOR_NAMES}  # fmt: skip
    for row in range(len(examples["uid"])):
        colors = {str(c) for c in examples["colors"][row] if str(c)} & set(COLOR_NAMES)
        for c in colors:
            roles[c]["scenes"] += 1
            roles[c]["uniform"] += 2 / len(colors)
        for role in ("grasped", "target"):
            name = str(examples["colors"][row][int(examples[role][row])])
            roles[name][role] += 1
            roles[name]["pairs"] += 1
    return roles


def show_colour_counts(roles: dict[str, dict[str, dict[str, int]]]) -> Figure:
    """For each task, how many pairs name each colour, as *a* (solid) and as *b* (hatched), in the blocks' colours.

    ``roles``: task -> :func:`colour_roles` of that task's split. A black tick marks the count expected
    if the two blocks were drawn regardless of colour from those in the scene, so a bar far below its
    tick is a colour the recording policy seldom chose, not one that was seldom there.
    """
    if not roles:
        raise ValueError("no task to draw; expected {task: colour_roles(dataset)}")
    fig, axes = pyplot().subplots(1, len(roles), figsize=(5.2 * len(roles), 3.8), layout="constrained", squeeze=False)
    x = np.arange(len(COLOR_NAMES))
    for ax, (task, table) in zip(axes[0], roles.items()):
        grasped = [table[c]["grasped"] for c in COLOR_NAMES]
        target = [table[c]["target"] for c in COLOR_NAMES]
        face = [COLORS[c] for c in COLOR_NAMES]
        ax.bar(x, grasped, 0.7, color=face, edgecolor="black", linewidth=0.6, label="as a (the block moved)")
        ax.bar(x, target, 0.7, bottom=grasped, color=face, edgecolor="black", linewidth=0.6, hatch="//",
               alpha=0.75, label="as b (stacked on / placed next to)")  # fmt: skip
        ax.plot(x, [table[c]["uniform"] for c in COLOR_NAMES], "_", color="black", markersize=22, markeredgewidth=2,
                label="expected if colour played no part")  # fmt: skip
        ax.set_xticks(x, COLOR_NAMES, rotation=45, ha="right", fontsize=8)
        ax.set(xlabel="block colour", ylabel="pairs naming the colour", title=f"{task}: colours in the commands")
        ax.set_ylim(0, 1.35 * max(max(g + t for g, t in zip(grasped, target)), 1))
        ax.legend(fontsize=7, loc="upper right", ncols=2)
    return fig
