"""Figures and small tables of notebook 07: the Bisk et al. data, its grids, its port and its filter (§4.4, App. C),
and the masker's dev curves and masks on it (Tables 7-8, App. C.4).

Every grid, image and mask goes through :func:`lgm_lite.viz.grids.show_grid` and every outline through
:func:`lgm_lite.viz.grids.outline_mask`, so an outline lands on the cells it names (row 0 at the top).
Blocks are drawn in the port's colours (:data:`lgm_lite.bisk.port.BLOCK_COLORS`), the ones the renders use.
"""

from __future__ import annotations

import textwrap
from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from lgm_lite.bisk.examples import Move
from lgm_lite.bisk.grid import move_masks, state_grid
from lgm_lite.bisk.loader import BLOCK_NAMES, Configuration
from lgm_lite.bisk.port import BLOCK_COLORS
from lgm_lite.bisk.seeds import cell_seed
from lgm_lite.viz.grids import outline_mask, show_grid

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

TABLE_RGB = (0.82, 0.80, 0.76)
GRASP_COLOR, PLACE_COLOR = "cyan", "magenta"
CELL_AXES = ("column (cell, ¼ block side)", "row (cell)")
PIXEL_AXES = ("column (pixel, 2 mm)", "row (pixel)")
SEED_STYLES = ("-", "--", ":", "-.")
"""Line style of a dev curve by seed (0, 1, 2, 3)."""


def _pyplot():
    from lgm_lite.viz import pyplot

    return pyplot()


def grid_rgb(grid: np.ndarray) -> np.ndarray:
    """A state grid drawn in the port's block colours (the table where it is empty)."""
    palette = np.array([TABLE_RGB, *BLOCK_COLORS])
    return palette[np.asarray(grid, dtype=np.int64) + 1]


def logo_agreement(moves: Sequence[Move]) -> dict[str, float]:
    """For each block id, the share of its moves with an instruction naming its logo (checks :data:`BLOCK_NAMES`)."""
    hits, totals = Counter(), Counter()
    for m in moves:
        name = BLOCK_NAMES[m.moved_block]
        first_word = name.split()[0]
        totals[name] += 1
        hits[name] += any(first_word in text.lower() for text in m.instructions)
    return {name: round(hits[name] / totals[name], 3) for name in BLOCK_NAMES if totals[name]}


def show_move(config: Configuration, move: Move, ax: Sequence[Axes] | None = None) -> Sequence[Axes]:
    """The grid before and after a move (§4.4), the grasp mask outlined in cyan and the place mask in magenta
    on both frames (App. C.1: the moved block's cells before and after)."""
    if ax is None:
        _, ax = _pyplot().subplots(1, 2, figsize=(8, 4.2), layout="constrained")
    before, after = config.states[move.start], config.states[move.finish]
    grasp, place = move_masks(before, after, move.moved_block, config.side_length)
    panels = ((ax[0], before, "before", move.start), (ax[1], after, "after", move.finish))
    for a, state, title, index in panels:
        show_grid(a, grid_rgb(state_grid(state, config.side_length)), f"{title}: state {index}", axis_labels=CELL_AXES)
        outline_mask(a, grasp, GRASP_COLOR, label="grasp mask")
        outline_mask(a, place, PLACE_COLOR, label="place mask")
    ax[1].legend(loc="lower right", fontsize=7)
    name = BLOCK_NAMES[move.moved_block]
    ax[0].figure.suptitle(f"{config.filename}: move {name}\n“{move.instructions[0][:90]}”", fontsize=9)
    return ax


def show_port(config: Configuration, renders, config_index: int, states: Sequence[int]) -> Figure:
    """For each state: its 64 x 64 grid, the rendered 224 x 224 colour image and the heightmap (§4.4), which
    cover the same square of table."""
    fig, axes = _pyplot().subplots(len(states), 3, figsize=(12, 3.7 * len(states)), squeeze=False,
                                   layout="constrained")  # fmt: skip
    for row, s in zip(axes, states):
        r = renders.row(config_index, s)
        show_grid(row[0], grid_rgb(state_grid(config.states[s], config.side_length)),
                  f"{config.filename} state {s}: 64 x 64 grid", axis_labels=CELL_AXES)  # fmt: skip
        show_grid(row[1], renders.color[r], "rendered colour, 224 x 224", axis_labels=PIXEL_AXES)
        show_grid(row[2], 1000 * renders.depth[r], "heightmap", colorbar="height above the table (mm)",
                  axis_labels=PIXEL_AXES, cmap="viridis")  # fmt: skip
    return fig


def show_verdicts(shots: Sequence[tuple[str, np.ndarray, np.ndarray]]) -> Figure:
    """Removed states (App. C.2): each as (title, the colour image as annotated, the image after physics)."""
    fig, axes = _pyplot().subplots(len(shots), 2, figsize=(8, 4 * len(shots)), squeeze=False, layout="constrained")
    for row, (title, given, settled) in zip(axes, shots):
        show_grid(row[0], given, f"{title}\nas annotated", axis_labels=PIXEL_AXES)
        show_grid(row[1], settled, "after 1 s of physics", axis_labels=PIXEL_AXES)
    return fig


def _nearest(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``mask`` resampled to ``shape`` by nearest cell (a reference mask at the input's side onto the output's)."""
    mask = np.asarray(mask)
    rows = (np.arange(shape[0]) * mask.shape[0]) // shape[0]
    cols = (np.arange(shape[1]) * mask.shape[1]) // shape[1]
    return mask[np.ix_(rows, cols)]


def show_bisk_predictions(images: Sequence[np.ndarray], commands: Sequence[str], outputs: dict,
                          targets: Sequence[dict], wrap: int = 48) -> Figure:  # fmt: skip
    """One row per example: the grid before the move with its command, then the predicted grasp and place
    probabilities (colour, with a colour bar), their argmax (+) and the reference mask outlined (App. C.4).

    ``images``: (rows, cols, 3) pictures of the input; ``outputs``: a masker's logits, ``grasp_mask`` and
    ``place_mask`` of shape (B, 2, n, n); ``targets``: one dict per example with the reference masks.
    """
    import torch

    from lgm_lite.masker.metrics import argmax_location

    count = len(commands)
    if not (len(images) == count == len(targets)):
        raise ValueError(f"got {len(images)} images, {count} commands and {len(targets)} targets; expected as many")
    fig, axes = _pyplot().subplots(count, 3, figsize=(12, 3.9 * count), squeeze=False, layout="constrained")
    for i in range(count):
        show_grid(axes[i, 0], images[i], "\n".join(textwrap.wrap(commands[i], wrap)), axis_labels=CELL_AXES)
        for j, (kind, colour) in enumerate((("grasp", GRASP_COLOR), ("place", PLACE_COLOR)), start=1):
            prob = torch.softmax(outputs[f"{kind}_mask"][i].float(), 0)[1].numpy()
            ax = axes[i, j]
            show_grid(ax, prob, f"{kind}: p({kind} here), + argmax", colorbar=f"p({kind})", axis_labels=CELL_AXES,
                      cmap="magma", vmin=0, vmax=1)  # fmt: skip
            reference = _nearest(np.asarray(targets[i][f"{kind}_mask"], dtype=bool), prob.shape)
            outline_mask(ax, reference, colour, label=f"reference {kind} mask")
            row, col = argmax_location(prob)
            ax.plot(col + 0.5, row + 0.5, "+", color="white", markersize=12, markeredgewidth=2)
            ax.legend(loc="lower right", fontsize=7)
    return fig


def _variant(cell: dict) -> str:
    """What tells apart the cells of one panel of :func:`show_dev_curves`: k, the reconstruction loss, the recipe."""
    recipe = cell.get("recipe", "paper")
    k = f"k{cell['patch']} " if cell["model"] == "transformer" else ""
    return f"{k}{'recon' if cell['reconstruction'] else 'no recon'}" + ("" if recipe == "paper" else f", {recipe}")


def _panel(cell: dict) -> str:
    model = {"unet": "UNet", "transformer": "TFMR"}[cell["model"]]
    return f"{model} {cell['embed']}, {cell['input']} input"


def show_dev_panels(cells: list[dict], title: str = "", metric: str = "block_accuracy") -> Figure:
    """A grid file's dev curves as small multiples (Tables 7-8): one panel per model, embedding and input,
    ``metric`` (``block_accuracy`` or ``ies``) on dev against wall-clock minutes of training.

    Within a panel a colour is one variant (k, the reconstruction loss, the recipe where not the paper's),
    and the line style its seed (solid 0, dashed 1, dotted 2), so every seed of a cell shares its colour.
    """
    if metric not in ("block_accuracy", "ies"):
        raise ValueError(f"metric {metric!r}; expected 'block_accuracy' or 'ies'")
    runs = [c for c in cells if c.get("dev_history")]
    panels = list(dict.fromkeys(_panel(c) for c in runs))
    if not panels:
        raise ValueError("no cell of this grid has a dev history; expected rows of a `bisk grid` results file")
    columns = min(3, len(panels))
    rows = -(-len(panels) // columns)
    plt = _pyplot()
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.2 * rows), squeeze=False, sharex=True,
                             sharey=True, layout="constrained")  # fmt: skip
    colours = plt.get_cmap("tab10").colors
    label = "dev block accuracy" if metric == "block_accuracy" else "dev IES (block lengths)"
    for ax, panel in zip(axes.ravel(), panels):
        mine = [c for c in runs if _panel(c) == panel]
        variants = list(dict.fromkeys(_variant(c) for c in mine))
        for c in mine:
            colour = colours[variants.index(_variant(c)) % len(colours)]
            history = c["dev_history"]
            seed = cell_seed(c)
            ax.plot([h["seconds"] / 60 for h in history], [h[metric] for h in history],
                    SEED_STYLES[seed % len(SEED_STYLES)], marker=".", color=colour,
                    label=_variant(c) if seed == min(cell_seed(o) for o in mine if _variant(o) == _variant(c))
                    else None)  # fmt: skip
        ax.set_title(panel, fontsize=9)
        ax.legend(fontsize=7, loc="lower right" if metric == "block_accuracy" else "upper right")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("minutes of training")
    for ax in axes[:, 0]:
        ax.set_ylabel(label)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(f"{title}{': ' if title else ''}{label} per cell (line style: seed, solid 0, dashed 1, dotted 2)",
                 fontsize=10)  # fmt: skip
    return fig


def _run_suffix(cell: dict) -> str:
    """What tells apart the lines of one grid cell in :func:`show_dev_curves`: a recipe other than the
    paper's, and a seed other than 0."""
    recipe = cell.get("recipe", "paper")
    return ("" if recipe == "paper" else f" {recipe}") + (f" seed {cell_seed(cell)}" if cell_seed(cell) else "")


def show_dev_curves(cells: list[dict], title: str = "") -> Figure:
    """Dev block accuracy and IES against wall-clock minutes, one line per grid cell (Tables 7-8).

    ``cells`` are the rows of a ``bisk grid`` results file, each with its ``dev_history``; UNet cells
    are dashed and TFMR cells solid, so the two models' learning within the time cap can be compared.
    A cell's recipe and seed, where not the paper's and 0, follow its label. With many cells the legend
    grows long and colours repeat: :func:`show_dev_panels` draws the same curves as small multiples.
    """
    from lgm_lite.viz import pyplot

    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
    colours = plt.get_cmap("tab20").colors
    for i, c in enumerate(cell for cell in cells if cell.get("dev_history")):
        history = c["dev_history"]
        minutes = [h["seconds"] / 60 for h in history]
        style = "--" if c["model"] == "unet" else "-"
        recon = "recon" if c["reconstruction"] else "no recon"
        label = f"{c['model']} {c['embed']} {c['input']} k{c['patch']} {recon}{_run_suffix(c)}"
        colour = colours[i % len(colours)]
        a.plot(minutes, [h["block_accuracy"] for h in history], style, marker=".", color=colour, label=label)
        b.plot(minutes, [h["ies"] for h in history], style, marker=".", color=colour)
    a.set(xlabel="minutes of training", ylabel="dev block accuracy", title=title)
    b.set(xlabel="minutes of training", ylabel="dev IES (block lengths)")
    if a.lines:
        fig.legend(*a.get_legend_handles_labels(), loc="outside right center", fontsize=7)
    return fig


def _bin_labels(edges: Sequence[float]) -> list[str]:
    """Bin labels: ``a–b``, or whole numbers for edges half-way between them (counts)."""
    if all(float(e) % 1 == 0.5 for e in edges):
        pairs = zip(edges[:-1], edges[1:])
        return [f"{int(a + 0.5)}" if b - a == 1 else f"{int(a + 0.5)}–{int(b - 0.5)}" for a, b in pairs]
    return [f"{a:g}–{b:g}" for a, b in zip(edges[:-1], edges[1:])]


def show_stacked_by_convention(histograms: dict, limits: dict[str, int] | None = None) -> Figure:
    """The share of train moves the authors kept at each stacked count (the larger of a move's two states'), one line
    for the configurations whose heights are block tops and one for those whose heights are centres (issue 30,
    :func:`lgm_lite.bisk.calibration.stacked_by_convention`); ``limits`` marks each convention's fitted stack limit.
    A point's size is its move count; bins without moves are left out."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    labels = _bin_labels(histograms["edges"])
    x = np.arange(len(labels))
    for name, colour in (("tops", "tab:blue"), ("centres", "tab:orange")):
        kept, removed = (np.asarray(histograms[name][k], float) for k in ("paper_kept", "paper_removed"))
        total = kept + removed
        seen = total > 0
        share = np.divide(kept, total, out=np.zeros_like(kept), where=seen)
        ax.plot(x[seen], share[seen], "-", color=colour, label=f"heights as block {name} ({int(total.sum())} moves)")
        ax.scatter(x[seen], share[seen], s=8 + 2 * total[seen], color=colour, alpha=0.7)
        if limits and name in limits:
            edge = int(np.searchsorted(histograms["edges"], limits[name] + 0.5))  # the bin edge above the limit
            ax.axvline(edge - 0.5, color=colour, linestyle="--", linewidth=1)
    ax.set_xticks(x, labels)
    ax.set_xlabel(f"{histograms['label']} (dashed: the fitted limit of each convention)")
    ax.set_ylabel("share kept by the authors")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=8)
    ax.set_title("train moves: where the authors' cuts fall, by height convention")
    fig.tight_layout()
    return fig


def show_calibration_features(features: dict, title: str = "") -> Figure:
    """The physical figures of the train moves the authors kept against those they removed (App. C.2, issue 30):
    one panel per figure of :data:`lgm_lite.bisk.calibration.FEATURES`, the share of each group's moves per bin."""
    plt = _pyplot()
    names = list(features)
    cols = 3
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names):
        f = features[name]
        x = np.arange(len(f["paper_kept"]))
        for offset, key, colour, label in ((-0.2, "paper_kept", "tab:green", "kept by the authors"),
                                           (0.2, "paper_removed", "tab:red", "removed by the authors")):  # fmt: skip
            counts = np.asarray(f[key], float)
            ax.bar(x + offset, counts / max(counts.sum(), 1), width=0.4, color=colour, label=label)
        ax.set_xticks(x, _bin_labels(f["edges"]), rotation=45, ha="right", fontsize=7)
        ax.set_xlabel(f["label"], fontsize=8)
        ax.set_ylabel("share of moves", fontsize=8)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(title or "train moves: the figures of a move's two states (the worse), kept against removed")
    fig.tight_layout()
    return fig
