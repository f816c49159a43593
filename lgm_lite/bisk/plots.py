"""Figures and small tables of notebook 07: the Bisk et al. data, its grids, its port and its filter (§4.4, App. C),
and the masker's dev curves on it (Tables 7-8)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from lgm_lite.bisk.examples import Move
from lgm_lite.bisk.grid import GRID_SIZE, move_masks, state_grid
from lgm_lite.bisk.loader import BLOCK_NAMES, Configuration
from lgm_lite.bisk.port import BLOCK_COLORS
from lgm_lite.bisk.seeds import cell_seed

if TYPE_CHECKING:
    from matplotlib.figure import Figure

TABLE_RGB = (0.82, 0.80, 0.76)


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


def show_move(config: Configuration, move: Move, ax=None):
    """The grid before and after a move, the grasp mask outlined in cyan and the place mask in magenta."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(1, 2, figsize=(7, 3.6))
    before, after = config.states[move.start], config.states[move.finish]
    grasp, place = move_masks(before, after, move.moved_block, config.side_length)
    panels = ((ax[0], before, "before", move.start), (ax[1], after, "after", move.finish))
    for a, state, title, index in panels:
        a.imshow(grid_rgb(state_grid(state, config.side_length)), extent=(0, GRID_SIZE, GRID_SIZE, 0))
        a.contour(grasp, levels=[0.5], colors="cyan", linewidths=1.5, extent=(0, GRID_SIZE, 0, GRID_SIZE),
                  origin="upper")  # fmt: skip
        a.contour(place, levels=[0.5], colors="magenta", linewidths=1.5, extent=(0, GRID_SIZE, 0, GRID_SIZE),
                  origin="upper")  # fmt: skip
        a.set_title(f"{title}: state {index}", fontsize=9)
        a.set_xticks([])
        a.set_yticks([])
    name = BLOCK_NAMES[move.moved_block]
    ax[0].figure.suptitle(f"{config.filename}: move {name}\n“{move.instructions[0][:90]}”", fontsize=9)
    return ax


def show_port(config: Configuration, renders, config_index: int, states: Sequence[int]):
    """For each state: its grid, the rendered colour image and the heightmap, side by side."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(states), 3, figsize=(9, 3 * len(states)), squeeze=False)
    for row, s in zip(axes, states):
        r = renders.row(config_index, s)
        row[0].imshow(grid_rgb(state_grid(config.states[s], config.side_length)))
        row[0].set_title(f"{config.filename} state {s}: 64 x 64 grid", fontsize=8)
        row[1].imshow(renders.color[r])
        row[1].set_title("rendered colour, 224 x 224", fontsize=8)
        im = row[2].imshow(renders.depth[r], cmap="viridis")
        row[2].set_title("heightmap (m)", fontsize=8)
        fig.colorbar(im, ax=row[2], fraction=0.046)
        for a in row:
            a.set_xticks([])
            a.set_yticks([])
    fig.tight_layout()
    return fig


def show_verdicts(shots: Sequence[tuple[str, np.ndarray, np.ndarray]]):
    """Removed states: each as (title, the image as given, the image after physics)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(shots), 2, figsize=(6, 3 * len(shots)), squeeze=False)
    for row, (title, given, settled) in zip(axes, shots):
        row[0].imshow(given)
        row[0].set_title(f"{title}\nas annotated", fontsize=8)
        row[1].imshow(settled)
        row[1].set_title("after 1 s of physics", fontsize=8)
        for a in row:
            a.set_xticks([])
            a.set_yticks([])
    fig.tight_layout()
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
    A cell's recipe and seed, where not the paper's and 0, follow its label.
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
