"""Figures of the masker for notebooks 04 and 06 (§3, App. A.1; §5.1's metrics; Tables 1 and 3).

Every function returns a matplotlib figure and never calls ``plt.show``. Images and masks are drawn
with :func:`lgm_lite.viz.grids.show_grid` and outlined with :func:`lgm_lite.viz.grids.outline_mask`;
every value shown as colour has a labelled colour bar. A few helpers compute what a figure shows
(:func:`example_metrics`, :func:`efficiency_reading`) with the metrics of :mod:`lgm_lite.masker.metrics`.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import numpy as np
import torch
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from lgm_lite.masker.metrics import argmax_location, chosen_block, ies_at_input
from lgm_lite.viz import pyplot
from lgm_lite.viz.grids import outline_mask, show_grid

MODEL_NAMES = {"transformer": "TFMR", "unet": "UNet"}
MODEL_COLORS = {"transformer": "tab:blue", "unet": "tab:orange"}


def side_colorbar(ax: Axes, image: AxesImage, label: str) -> None:
    """A colour bar for ``image`` just right of ``ax``, as an inset of ``ax`` (so ``fig.axes`` keeps one per panel)."""
    cax = ax.inset_axes((1.04, 0.0, 0.05, 1.0))
    ax.figure.colorbar(image, cax=cax, label=label)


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
    fig, axes = pyplot().subplots(1, 3, figsize=(13, 3.8), layout="constrained")
    image = axes[0].imshow(encoding.numpy(), aspect="auto", cmap="RdBu", vmin=-1, vmax=1, interpolation="nearest")
    axes[0].set(xlabel="dimension of the code", ylabel="position (patch index)", title=title)
    for ax, dim in zip(axes[1:], dims):
        show_grid(ax, encoding[: grid * grid, dim].reshape(grid, grid).numpy(),
                  f"dimension {dim} over the {grid} x {grid} patch grid", axis_labels=("patch column", "patch row"),
                  cmap="RdBu", vmin=-1, vmax=1)  # fmt: skip
    fig.colorbar(image, ax=list(axes), shrink=0.9, label="encoding value (added to the embedding)")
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
    fig, axes = pyplot().subplots(1, heads, figsize=(3.2 * heads + 0.8, 3.4), layout="constrained", squeeze=False)
    limit = float(bias.abs().max()) or 1.0
    reach = (span - 1) / 2
    extent = (-reach - 0.5, reach + 0.5, reach + 0.5, -reach - 0.5)  # pixel (dr, dc) centred on its offset
    image = None
    for head, ax in enumerate(axes[0]):
        image = ax.imshow(bias[head].reshape(span, span).numpy(), cmap="RdBu_r", vmin=-limit, vmax=limit,
                          extent=extent, interpolation="nearest")  # fmt: skip
        ax.set_title(f"{encoder} layer {layer}, head {head}", fontsize=10)
        ax.set_xlabel("column offset d_c (patches)", fontsize=8)
        ax.set_ylabel("row offset d_r (patches)", fontsize=8)
        ax.tick_params(labelsize=7)
    side_colorbar(axes[0, -1], image, "bias added to the attention logit")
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
    fig, axes = pyplot().subplots(count, 3, figsize=(10, 3.2 * count), layout="constrained", squeeze=False)
    for i in range(count):
        image = np.asarray(images[i])
        side = image.shape[:2]
        show_grid(axes[i, 0], image, "\n".join(textwrap.wrap(commands[i], wrap)), axis_labels=None)
        for j, kind in enumerate(("grasp", "place"), start=1):
            prob = _probabilities(outputs[f"{kind}_mask"][i])
            ax = axes[i, j]
            show_grid(ax, image, axis_labels=None)
            heat = ax.imshow(prob, cmap="magma", alpha=0.6, vmin=0, vmax=1, extent=(0, side[1], side[0], 0),
                             interpolation="nearest")  # fmt: skip
            row, col = argmax_location(prob)
            ax.plot((col + 0.5) * side[1] / prob.shape[1], (row + 0.5) * side[0] / prob.shape[0], "c+",
                    markersize=12, markeredgewidth=2)  # fmt: skip
            if targets is not None:
                outline_mask(ax, resample(np.asarray(targets[i][f"{kind}_mask"]) > 0.5, side), color="cyan",
                             linewidth=1.2)  # fmt: skip
            ax.set_title(f"{kind} mask (+ argmax, outline: reference)", fontsize=9)
        side_colorbar(axes[i, 2], heat, "mask probability")
    return fig


def resample(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``mask`` at ``shape`` by nearest neighbour (a reference mask drawn on an image of another size)."""
    mask = np.asarray(mask)
    rows = (np.arange(shape[0]) * mask.shape[0]) // shape[0]
    cols = (np.arange(shape[1]) * mask.shape[1]) // shape[1]
    return mask[rows[:, None], cols[None, :]]


def show_training_history(history: list[dict], losses: Sequence[float] | None = None) -> Figure:
    """Dev block accuracy and IES after each epoch of a training run (one point per epoch, per task too
    when the run trained on several), and, when given, the training loss of Eq. (2) at every step."""
    panels = 3 if losses is not None else 2
    fig, axes = pyplot().subplots(1, panels, figsize=(4.6 * panels, 3.3), layout="constrained")
    a, b = axes[-2], axes[-1]
    steps = [h["step"] for h in history]
    tasks = sorted({t for h in history for t in h.get("per_task", {})})
    for task in tasks if len(tasks) > 1 else []:
        a.plot(steps, [h["per_task"][task]["block_accuracy"] for h in history], ".--", alpha=0.6, label=task)
        b.plot(steps, [h["per_task"][task]["ies"] for h in history], ".--", alpha=0.6, label=task)
    a.plot(steps, [h["block_accuracy"] for h in history], "o-", color="black", label="mean")
    a.set(xlabel="training step", ylabel="dev block accuracy", ylim=(0, 1.02), title="after each epoch")
    b.plot(steps, [h["ies"] for h in history], "o-", color="black", label="mean")
    b.set(xlabel="training step", ylabel="dev IES (block lengths)", ylim=(0, None), title="after each epoch")
    if len(tasks) > 1:
        a.legend(fontsize=8)
        b.legend(fontsize=8)
    if losses is not None:
        axes[0].plot(np.arange(1, len(losses) + 1), losses, linewidth=0.8)
        axes[0].set(xlabel="training step", ylabel="Eq. (2) loss of the batch", title="training loss")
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


# -- the metrics of §5.1, one example at a time ---------------------------------------------
def show_metric_example(image: np.ndarray, ids: np.ndarray, grasp: np.ndarray, place: np.ndarray,
                        place_pixel: Sequence[int], command: str = "") -> Figure:  # fmt: skip
    """Block accuracy and IES (§5.1) worked on one example: a grasp and a place map over the image.

    Left: ``grasp`` (scores >= 0, H x W; zeros are left transparent) with its argmax over block pixels
    (``ids >= 0``) and the outline of the block under it. Right: ``place`` with its argmax, the reference
    place pixel and the line between them, whose length in block lengths is the IES.
    """
    image, ids = np.asarray(image), np.asarray(ids)
    fig, axes = pyplot().subplots(1, 2, figsize=(10.5, 4.6), layout="constrained")
    for ax, scores, title in ((axes[0], grasp, "grasp scores"), (axes[1], place, "place scores")):
        show_grid(ax, image, title)
        shown = np.ma.masked_where(np.asarray(scores) <= 0, np.asarray(scores, dtype=float))  # 0: see the image
        heat = ax.imshow(shown, cmap="magma", alpha=0.8, vmin=0, extent=(0, ids.shape[1], ids.shape[0], 0),
                         interpolation="nearest")  # fmt: skip
        side_colorbar(ax, heat, "made-up score")
    row, col = argmax_location(grasp, ids >= 0)
    picked = chosen_block(np.asarray(grasp), ids)
    outline_mask(axes[0], ids == picked, color="cyan", label="block under the argmax")
    axes[0].plot(col + 0.5, row + 0.5, "c+", markersize=14, markeredgewidth=2, label="argmax over block pixels")
    axes[0].legend(fontsize=7, loc="lower left")
    row, col = argmax_location(place)
    ref = np.asarray(place_pixel, dtype=float)
    axes[1].plot([col + 0.5, ref[1] + 0.5], [row + 0.5, ref[0] + 0.5], "w--", linewidth=1.5)
    axes[1].plot(col + 0.5, row + 0.5, "c+", markersize=14, markeredgewidth=2, label="argmax")
    axes[1].plot(ref[1] + 0.5, ref[0] + 0.5, "wx", markersize=10, markeredgewidth=2, label="reference place")
    axes[1].legend(fontsize=7, loc="lower left")
    if command:
        fig.suptitle(command)
    return fig


def example_metrics(masker: torch.nn.Module, dataset, batch: int = 32) -> list[dict]:
    """Per example of ``dataset``: whether the grasp argmax picks the named block, and its IES (§5.1).

    :func:`lgm_lite.masker.train.example_outcomes` as a list, whose means :func:`~lgm_lite.masker.train.evaluate_masker`
    reports: ``index``, ``command``, ``correct``, ``chosen`` and ``named`` (block ids), ``ies``.
    """
    from lgm_lite.masker.train import example_outcomes

    return list(example_outcomes(masker, dataset, batch))


@torch.no_grad()
def show_examples(masker: torch.nn.Module, dataset, indices: Sequence[int], labels: Sequence[str] | None = None,
                  wrap: int = 40) -> Figure:  # fmt: skip
    """The masker's grasp and place masks on the examples ``indices`` of ``dataset``, references outlined
    (:func:`show_predictions`); ``labels`` go before each command (e.g. the example's IES)."""
    samples = [dataset[int(i)] for i in indices]
    outputs = masker(torch.stack([s["input"] for s in samples]), [s["command"] for s in samples])
    images = [(s["input"][:3].permute(1, 2, 0).numpy().clip(0, 1) * 255).astype("uint8") for s in samples]
    names = [f"{labels[k]}: {s['command']}" if labels else s["command"] for k, s in enumerate(samples)]
    return show_predictions(images, names, outputs, samples, wrap=wrap)


# -- the data-efficiency curve (lgm_lite's addition, after §5.1) -----------------------------
def _efficiency_cells(record: dict) -> list[dict]:
    cells = record.get("metrics", record).get("cells")
    if not cells:
        raise ValueError("the record has no metrics['cells']; expected data/results/masker_efficiency.json")
    return cells


def show_efficiency(record: dict) -> Figure:
    """TFMR against UNet as the share of training pairs grows: block accuracy and IES per test task.

    ``record``: ``data/results/masker_efficiency.json`` (or its ``metrics``), whose ``cells`` hold per
    model, share and test task the mean and standard deviation over seeds (``masker efficiency``).
    One panel per metric and test task; x is the share of the recorded training pairs (log scale),
    error bars are ± one standard deviation over the seeds. §5.1 claims the Transformer learns from
    few examples; this is the figure that tests it on our data.
    """
    cells = _efficiency_cells(record)
    tests = [t for t in ("stacks", "rows") if any(c["test"] == t for c in cells)]
    metrics = (("block_accuracy", "block accuracy (higher is better)"), ("ies", "IES, block lengths (lower is better)"))
    fig, axes = pyplot().subplots(len(metrics), len(tests), figsize=(5.2 * len(tests), 7.0), layout="constrained",
                                  squeeze=False)  # fmt: skip
    for j, test in enumerate(tests):
        for i, (key, label) in enumerate(metrics):
            ax = axes[i, j]
            for model in ("unet", "transformer"):
                rows = sorted((c for c in cells if c["model"] == model and c["test"] == test),
                              key=lambda c: c["fraction"])  # fmt: skip
                if not rows:
                    continue
                x = [100 * c["fraction"] for c in rows]
                seeds = len(rows[0]["seeds"])
                ax.errorbar(x, [c[key] for c in rows], yerr=[c[f"{key}_std"] for c in rows], marker="o", capsize=3,
                            color=MODEL_COLORS[model],
                            label=f"{MODEL_NAMES[model]} (mean ± std, {seeds} seeds)")  # fmt: skip
            shares = sorted({c["fraction"] for c in cells if c["test"] == test})
            pairs = {c["fraction"]: c["pairs"].get(test) for c in cells if c["test"] == test}
            ax.set_xscale("log")
            ax.set_xticks([100 * f for f in shares], [f"{100 * f:g}%\n{pairs[f]} pairs" for f in shares], fontsize=7)
            ax.minorticks_off()
            ax.set(xlabel=f"training pairs used (% of the recorded train pairs; {test} pairs below)", ylabel=label,
                   title=f"{test} test split")  # fmt: skip
            if key == "block_accuracy":
                ax.set_ylim(0, 1.02)
            else:
                ax.set_ylim(0, None)
            ax.legend(fontsize=7)
    fig.suptitle("Data efficiency: both-task models trained on a share of the pairs (same steps for every share)")
    return fig


def efficiency_reading(record: dict) -> str:
    """A few lines read off the data-efficiency cells: at the smallest and the largest share, per test task,
    which model is better in block accuracy and in IES, by how much, and whether by more than the seeds' spread."""
    cells = _efficiency_cells(record)
    index = {(c["model"], c["fraction"], c["test"]): c for c in cells}
    shares = sorted({c["fraction"] for c in cells})
    lines = []
    for share in dict.fromkeys((shares[0], shares[-1])):
        for test in ("stacks", "rows"):
            t, u = index.get(("transformer", share, test)), index.get(("unet", share, test))
            if t is None or u is None:
                continue
            parts = []
            for key, name, higher in (("block_accuracy", "block accuracy", True), ("ies", "IES", False)):
                diff = t[key] - u[key]
                better = "TFMR" if (diff > 0) == higher else "UNet"
                spread = t[f"{key}_std"] + u[f"{key}_std"]
                size = "more" if abs(diff) > spread else "less"
                verdict = ("equal to two decimals" if round(abs(diff), 2) == 0 else
                           f"{better} better by {abs(diff):.2f}, {size} than the two spreads together ({spread:.2f})")
                parts.append(f"{name} TFMR {t[key]:.2f} ± {t[f'{key}_std']:.2f} vs UNet {u[key]:.2f} ± "
                             f"{u[f'{key}_std']:.2f}: {verdict}")  # fmt: skip
            lines.append(f"{100 * share:g}% of the pairs ({t['pairs'].get(test)} {test} pairs), {test} test: "
                         + "; ".join(parts))  # fmt: skip
    return "\n".join(lines)


def patch_floor(dataset, grid: int, block_pixels: float | None = None) -> float:
    """The IES of a place map on a ``grid`` x ``grid`` patch grid that always picks the patch holding the
    reference place pixel: the error the patches alone leave (the argmax of a patch is its centre, §5.1, App. A.1).

    A Transformer with that grid can do no better on average, whatever it has learned; a pixel-level model
    (the UNet) has no such floor.
    """
    from lgm_lite.masker.train import TEMPLATE_BLOCK_PIXELS

    block_pixels = float(TEMPLATE_BLOCK_PIXELS if block_pixels is None else block_pixels)
    errors = []
    for i in range(len(dataset)):
        sample = dataset[i]
        side = sample["input"].shape[-1]
        if side % grid:
            raise ValueError(f"a {grid} x {grid} patch grid does not tile a {side}-pixel input; expected a divisor")
        factor = side // grid
        pixel = np.asarray(sample["place_pixel"])
        best = np.zeros((grid, grid))
        best[int(pixel[0]) // factor, int(pixel[1]) // factor] = 1.0
        errors.append(ies_at_input(best, pixel, factor, block_pixels))
    return float(np.mean(errors))


# -- Figure 3: transfer to the shifted (simulated) camera -------------------------------------------------------
TRANSFER_STYLE = {"finetune": ("#1f77b4", "o", "pre-trained in simulation, fine-tuned"),
                  "scratch": ("#d62728", "s", "from scratch on the shifted data alone")}  # fmt: skip
PAPER_FIGURE_3 = ("paper (real robot): IES improves slightly with more real data, "
                  "with diminishing returns after 30% (1,794 examples)")
"""The paper's description of its Figure 3 (§5.1), which gives no numbers in its text."""


def show_transfer(record: dict) -> Figure:
    """Figure 3 on lgm_lite's shifted (simulated) camera: test IES and block accuracy against the share of the
    shifted train split, fine-tuned from the simulation-trained TFMR and from scratch, per task.

    ``record``: ``data/results/masker_transfer.json`` (``masker transfer``). Error bars are ± one standard
    deviation over the seeds; the dotted line is zero-shot (the simulation model on shifted images, share 0), the
    dashed one the same model on its own clean simulated test split, and the dash-dotted one the same model on the
    clean twin of the shifted test split (those very scenes through the training renderer). The paper's own
    figure, on real images, is described in the title, as its text gives no numbers.
    """
    metrics = record.get("metrics", record)
    cells, sim = metrics["cells"], metrics.get("pretrained_sim_test") or {}
    twin = metrics.get("pretrained_twin_test") or {}
    tasks = [t for t in ("rows", "stacks") if any(c["test"] == t for c in cells)]
    fig, axes = pyplot().subplots(2, len(tasks), figsize=(5.4 * len(tasks), 7.2), layout="constrained",
                                  squeeze=False)  # fmt: skip
    for j, task in enumerate(tasks):
        for i, (key, label) in enumerate((("ies", "test IES, blocks (lower is better)"),
                                          ("block_accuracy", "test block accuracy"))):  # fmt: skip
            ax = axes[i, j]
            for mode, (colour, marker, name) in TRANSFER_STYLE.items():
                rows = sorted((c for c in cells if c["mode"] == mode and c["test"] == task),
                              key=lambda c: c["fraction"])  # fmt: skip
                if rows:
                    ax.errorbar([100 * c["fraction"] for c in rows], [c[key] for c in rows],
                                yerr=[c[f"{key}_std"] for c in rows], color=colour, marker=marker, capsize=3,
                                label=f"{name} ({len(rows[0]['seeds'])} seeds)")  # fmt: skip
            zero = next((c for c in cells if c["mode"] == "zero-shot" and c["test"] == task), None)
            if zero is not None:
                ax.axhline(zero[key], color="grey", linestyle=":", label="zero-shot (simulation model)")
            if task in sim and key in sim[task]:
                ax.axhline(sim[task][key], color="black", linestyle="--", linewidth=1,
                           label="simulation model, its own clean test split")  # fmt: skip
            if task in twin and key in twin[task]:
                ax.axhline(twin[task][key], color="tab:green", linestyle="-.", linewidth=1,
                           label="simulation model, the same test scenes rendered clean")  # fmt: skip
            ax.set(xlabel="% of the shifted train split used", ylabel=label, title=f"{task}: shifted (simulated) test")
            ax.set_ylim(0, 1.02 if key == "block_accuracy" else None)
            ax.legend(fontsize=7)
    fig.suptitle("Figure 3 on a shifted, SIMULATED camera (not real images)\n" + PAPER_FIGURE_3, fontsize=10)
    return fig
