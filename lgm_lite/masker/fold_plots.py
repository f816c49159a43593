"""Table 3's folds one by one (§4.3, §5.1): how far apart the folds are, a live fold against them, and plots.

Table 3 averages TFMR's block accuracy over four folds per task, each holding out the colour pairs of one group
of four colours, against a random control of the same sizes. One fold is one short training run tested on about
a hundred examples, so its numbers move with the fold (which colours are held out) and with the seed. Before
reading a gap between *unseen* and *random* as a failure (or a success) of compositional generalisation, set it
against that spread:

* :func:`fold_gap`: the per-fold gaps ``d_k = unseen_k - random_k``, their mean, standard deviation and the
  standard error of the mean ``s / sqrt(K)``; the designs *differ beyond the fold-to-fold spread* when
  ``|mean| > 2 SE`` (a rough rule with four folds, no more);
* :func:`sampling_se`: the part of the spread that the test set's size alone explains, the standard error of a
  difference of two accuracies, ``sqrt(p1 (1 - p1) / n1 + p2 (1 - p2) / n2)``;
* :func:`live_against_shipped` and :func:`live_reading`: a live fold's gap set against the shipped folds' gaps;
* :func:`live_fold`: the live run itself (a bounded number of whole epochs, a time cap, progress bars);
* :func:`show_fold_accuracies`: each fold's unseen and random block accuracy per task, the live fold marked.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

DESIGNS = ("unseen", "random")
FAR_BELOW = 0.25
"""A live accuracy this far below the shipped fold's means the short run has hardly learned yet."""
TASKS = ("stacks", "rows")


def fold_gap(unseen: Sequence[float], random: Sequence[float]) -> dict:
    """The per-fold gaps ``unseen_k - random_k``; their mean, standard deviation (ddof 1) and standard error;
    and ``beyond``: whether ``|mean| > 2 SE``, i.e. the designs differ by more than the folds' spread."""
    unseen, random = np.asarray(unseen, dtype=float), np.asarray(random, dtype=float)
    if unseen.shape != random.shape or unseen.ndim != 1 or len(unseen) < 2:
        raise ValueError(f"got {unseen.shape} unseen and {random.shape} random folds; expected two equal lists "
                         "of at least 2 per-fold numbers")  # fmt: skip
    gaps = unseen - random
    sd = float(np.std(gaps, ddof=1))
    se = sd / math.sqrt(len(gaps))
    mean = float(gaps.mean())
    return {"gaps": gaps.tolist(), "mean": mean, "sd": sd, "se": se, "beyond": bool(abs(mean) > 2 * se)}


def table3_cells(table3: dict) -> dict[tuple[str, str], dict]:
    """Table 3's cells (``metrics.cells`` of ``masker_table3.json``) by ``(task, design)``."""
    return {(c["task"], c["design"]): c for c in table3["metrics"]["cells"]}


def shipped_gaps(table3: dict, metric: str = "block_accuracy") -> dict[str, dict]:
    """:func:`fold_gap` per task of the shipped table, for ``metric`` (``block_accuracy`` or ``ies``)."""
    cells = table3_cells(table3)
    key = f"{metric}_per_fold"
    return {task: fold_gap(cells[(task, "unseen")][key], cells[(task, "random")][key])
            for task in TASKS if (task, "unseen") in cells and (task, "random") in cells}  # fmt: skip


def sampling_se(p1: float, n1: int, p2: float, n2: int) -> float:
    """Standard error of ``p1 - p2`` for two accuracies on ``n1`` and ``n2`` independent test examples."""
    if n1 <= 0 or n2 <= 0:
        raise ValueError(f"test sizes {n1} and {n2}; expected positive counts")
    return math.sqrt(p1 * (1 - p1) / n1 + p2 * (1 - p2) / n2)


def live_against_shipped(live: dict[str, dict], table3: dict, task: str = "stacks", fold: int = 0) -> dict:
    """A live fold (``{"unseen": metrics, "random": metrics}`` from :func:`live_fold`) beside the shipped folds.

    Returns the live gap, its sampling standard error, the shipped folds' gaps (this fold's and all four), their
    range, and ``inside``: whether the live gap lies within the shipped folds' range widened by two sampling SEs.
    """
    cells = table3_cells(table3)
    shipped = fold_gap(cells[(task, "unseen")]["block_accuracy_per_fold"],
                       cells[(task, "random")]["block_accuracy_per_fold"])  # fmt: skip
    u, r = live["unseen"], live["random"]
    gap = float(u["block_accuracy"] - r["block_accuracy"])
    se = sampling_se(u["block_accuracy"], u["examples"], r["block_accuracy"], r["examples"])
    low, high = min(shipped["gaps"]), max(shipped["gaps"])
    return {"task": task, "fold": fold, "live_gap": gap, "live_se": se, "shipped_gaps": shipped["gaps"],
            "shipped_fold_gap": shipped["gaps"][fold], "shipped_low": low, "shipped_high": high,
            "shipped_sd": shipped["sd"], "inside": bool(low - 2 * se <= gap <= high + 2 * se),
            "live_accuracy": {d: float(live[d]["block_accuracy"]) for d in DESIGNS},
            "shipped_fold_accuracy": {d: float(cells[(task, d)]["block_accuracy_per_fold"][fold]) for d in DESIGNS},
            "live_steps": {d: live[d].get("steps") for d in DESIGNS},
            "shipped_steps": _shipped_steps(table3)}  # fmt: skip


def _shipped_steps(table3: dict) -> int | None:
    runs = table3["metrics"].get("runs") or []
    steps = {r.get("steps") for r in runs}
    return steps.pop() if len(steps) == 1 else None


def _pts(value: float) -> str:
    return f"{100 * value:+.1f}"


def live_reading(comparison: dict) -> str:
    """What the live gap means next to the shipped folds, in a few sentences built from the numbers."""
    c = comparison
    gaps = ", ".join(_pts(g) for g in c["shipped_gaps"])
    steps = c["live_steps"]["unseen"]
    shipped = c["shipped_steps"]
    lines = [
        f"Live fold {c['fold']} ({c['task']}): unseen minus random block accuracy is **{_pts(c['live_gap'])} points**. "
        f"With test sets of this size, the gap of two accuracies has a sampling standard error of "
        f"{100 * c['live_se']:.1f} points from the test examples alone (seeds add more).",
        f"The shipped folds ({shipped or '?'} steps each) have gaps of {gaps} points: from {_pts(c['shipped_low'])} "
        f"to {_pts(c['shipped_high'])}, a standard deviation of {100 * c['shipped_sd']:.1f} points over folds; "
        f"this fold's shipped gap is {_pts(c['shipped_fold_gap'])}.",
    ]
    if c["inside"]:
        lines.append("The live gap lies **inside** the shipped folds' range widened by two sampling SEs: one short "
                     "run cannot tell the designs apart, and it does not contradict the shipped table.")  # fmt: skip
    else:
        lines.append("The live gap lies **outside** the shipped folds' range widened by two sampling SEs: more "
                     "than fold-to-fold and test-set noise; look at how short the live run is before reading it.")
    live_acc, shipped_acc = c["live_accuracy"], c["shipped_fold_accuracy"]
    if max(live_acc.values()) < min(shipped_acc.values()) - FAR_BELOW:
        lines.append(f"Both live accuracies (unseen {live_acc['unseen']:.3f}, random {live_acc['random']:.3f}) are far "
                     f"below the shipped fold's ({shipped_acc['unseen']:.3f}, {shipped_acc['random']:.3f}): this run "
                     "has barely begun to learn, and its gap says little about compositionality yet.")  # fmt: skip
    if steps and shipped and steps < shipped:
        done = c["live_steps"]
        lines.append(f"The live runs trained {done['unseen']} (unseen) and {done['random']} (random) steps, the "
                     f"shipped ones {shipped}: a short run is further from "
                     "converged, and its accuracy moves more from seed to seed.")  # fmt: skip
    return "\n\n".join(lines)


def live_fold(folder: str | Path, out: str | Path, fold: int = 0, epochs: int = 1, minutes: float = 1.25,
              threads: int = 1, progress: bool = True) -> dict[str, dict]:  # fmt: skip
    """Train TFMR on fold ``fold``'s unseen split and on its random control (``epochs`` whole epochs each, at
    most ``minutes`` each), test each on its own test split; metrics per design, with ``steps`` (done),
    ``planned`` steps and ``capped`` (the time cap stopped it first), printed when it did.

    The training loop shows one progress bar per epoch (its total is the epoch's real number of steps).
    """
    from lgm_lite.commands.dataset import load_split
    from lgm_lite.masker.model import load_masker
    from lgm_lite.masker.train import MaskerConfig, evaluate_masker, train_masker

    results = {}
    for design in DESIGNS:
        config = MaskerConfig(epochs=epochs, minutes=minutes, threads=threads)
        planned = epochs * math.ceil(len(load_split(folder, f"{design}{fold}_train")) / config.batch)
        summary = train_masker(folder, Path(out) / f"{design}{fold}", config, f"{design}{fold}_train",
                               f"{design}{fold}_dev", progress=progress)  # fmt: skip
        model, _ = load_masker(Path(out) / f"{design}{fold}")
        metrics = evaluate_masker(model, load_split(folder, f"{design}{fold}_test", augment=False))
        capped = summary["steps"] < planned
        if capped:
            print(f"{design} fold {fold}: stopped at the {minutes:g}-minute cap after {summary['steps']} of "
                  f"{planned} steps", file=sys.stderr, flush=True)  # fmt: skip
        results[design] = {**metrics, "steps": summary["steps"], "planned": planned, "capped": capped,
                           "seconds": round(summary["wall_seconds"], 1)}  # fmt: skip
    return results


def show_fold_accuracies(table3: dict, live: dict[str, dict] | None = None, fold: int = 0, live_task: str = "stacks"):
    """Block accuracy of each fold, unseen beside random, one panel per task (the shipped table's per-fold
    numbers); a live fold's two accuracies as hollow markers on its fold."""
    from lgm_lite.viz import pyplot

    cells = table3_cells(table3)
    tasks = [t for t in TASKS if (t, "unseen") in cells]
    fig, axes = pyplot().subplots(1, len(tasks), figsize=(5 * len(tasks), 3.5), dpi=90, layout="constrained",
                                  squeeze=False)  # fmt: skip
    style = {"unseen": ("tab:red", "o"), "random": ("tab:blue", "s")}
    for ax, task in zip(axes[0], tasks):
        for k, design in enumerate(DESIGNS):
            values = cells[(task, design)]["block_accuracy_per_fold"]
            x = np.arange(len(values)) + (k - 0.5) * 0.18
            colour, marker = style[design]
            ax.plot(x, values, marker, color=colour, label=f"{design} (shipped)")
            ax.axhline(np.mean(values), color=colour, linestyle=":", linewidth=1, label=f"{design} fold mean")
            if live is not None and task == live_task:
                ax.plot(fold + (k - 0.5) * 0.18, live[design]["block_accuracy"], marker, color=colour,
                        markerfacecolor="none", markersize=10, label=f"{design} (live, fold {fold})")  # fmt: skip
        ax.set_xticks(range(len(values)), [f"fold {i}" for i in range(len(values))])
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("block accuracy (share of test examples)", fontsize=8)
        ax.set_xlabel("fold (held-out colour group)", fontsize=8)
        ax.set_title(f"{task}: unseen vs random, per fold", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    return fig
