"""The paper's tables, and SPOT-Q's trial success, as figures: ours beside the paper's (notebook 08).

One function per figure, each reading its results file(s) from ``data/results`` (the paper's numbers from
:mod:`lgm_lite.paper`) and returning a :class:`Shown`: the figure and a short reading of it, every number of
which is computed from the same records. Error bars: a 95% Wilson interval over the trials where a figure
is a share of trials (SPOT-Q, Table 2), the spread over folds (Table 3) and over seeds (the Bisk grid, where
a cell was run with several). :func:`provenance_html` lists the files with their commands, seeds, commits
and wall times, with no machine path in them.

The cells chosen for Tables 4-8 are those of :mod:`lgm_lite.tables` (best on dev, means over seeds), so a
figure and its table always agree.
"""

from __future__ import annotations

import html
import math
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from lgm_lite.bisk.subsets import DEFAULT_FEASIBLE_SET
from lgm_lite.paper import (
    BISK_REMOVED,
    BISK_TABLE6,
    GOOD_ROBOT_SPOTQ,
    PAPER_TABLE1,
    PAPER_TABLE2,
    PAPER_TABLE3,
    PAPER_TABLE4,
    PAPER_TABLE5,
    PAPER_TABLE7,
    PAPER_TABLE8,
)
from lgm_lite.provenance import RESULTS_DIR, read_results, short_commit
from lgm_lite.tables import EMBED_LABEL, _best, _bisk_cells, _cell_key, _recipe

OURS, PAPER = "tab:blue", "tab:gray"
MODEL_LABELS = {"rl-only": "RL only", "unet": "UNet", "transformer": "TFMR"}
TASK_LABELS = {"stacks": "Stacks", "rows": "Rows"}
"""As :mod:`lgm_lite.guide.report` names them (not imported here: it starts the simulator's modules)."""
Z95 = 1.959964
"""The normal quantile of a two-sided 95% interval."""


@dataclass
class Shown:
    """A figure and its reading (one or two sentences, numbers computed from the records it drew)."""

    figure: Figure | None
    reading: str


def wilson(successes: float, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a share ``successes / trials`` (95% by default).

    With p̂ = k/n: centre (p̂ + z²/2n) / (1 + z²/n), half-width z √(p̂(1-p̂)/n + z²/4n²) / (1 + z²/n); unlike
    p̂ ± z√(p̂(1-p̂)/n) it stays inside [0, 1] and does not shrink to nothing at 0 or 100%.
    """
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"{successes} successes in {trials} trials; expected 0 <= successes <= trials, trials >= 1")
    p, n = successes / trials, trials
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _read(name: str, results_dir: Path) -> dict | None:
    path = Path(results_dir) / f"{name}.json"
    return read_results(path) if path.is_file() else None


def _need(name: str, results_dir: Path) -> dict:
    record = _read(name, results_dir)
    if record is None:
        raise FileNotFoundError(f"data/results/{name}.json is missing; expected the shipped results file")
    return record


def _figure(panels: int, width: float = 5.2, height: float = 3.6) -> tuple[Figure, list[Axes]]:
    from lgm_lite.viz import pyplot

    fig, axes = pyplot().subplots(1, panels, figsize=(width * panels, height), squeeze=False, layout="constrained")
    return fig, list(axes[0])


def _paired_bars(ax: Axes, labels: Sequence[str], ours: Sequence[float | None], paper: Sequence[float | None],
                 errors: Sequence[tuple[float, float] | None] | None = None, ylabel: str = "",
                 ylim: tuple[float, float] | None = None) -> None:  # fmt: skip
    """Ours (blue, with ``errors`` as (low, high) where given) beside the paper's (grey), one pair per label."""
    x = np.arange(len(labels))
    mine = np.array([np.nan if v is None else v for v in ours], float)
    theirs = np.array([np.nan if v is None else v for v in paper], float)
    ax.bar(x - 0.2, mine, 0.4, color=OURS, label="lgm_lite")
    ax.bar(x + 0.2, theirs, 0.4, color=PAPER, label="paper")
    if errors is not None:
        for xi, value, err in zip(x, mine, errors):
            if err is not None and not np.isnan(value):
                low, high = max(0.0, value - err[0]), max(0.0, err[1] - value)  # rounding may cross the value
                ax.errorbar(xi - 0.2, value, yerr=[[low], [high]], color="black", capsize=3)
    ax.set_xticks(x, labels, fontsize=8, rotation=20 if max(map(len, labels)) > 12 else 0, ha="right"
                  if max(map(len, labels)) > 12 else "center")  # fmt: skip
    ax.set_ylabel(ylabel)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def _good_robot(task: str) -> float:
    return float(GOOD_ROBOT_SPOTQ[task].split()[0])


def spotq_figure(results_dir: Path = RESULTS_DIR) -> Shown:
    """SPOT-Q's trial success, 4 blocks (App. A.3; Good Robot's protocol), with and without the revisit
    memory that breaks greedy loops, beside Good Robot's figures; 95% Wilson intervals over the trials."""
    fig, (ax,) = _figure(1, 7)
    labels, ours, paper, errors, notes = [], [], [], [], []
    for task in ("stack", "row"):
        for suffix, greedy in (("", "loops broken"), ("_plain", "plain greedy")):
            rec = _read(f"spotq_{task}_eval{suffix}", results_dir)
            if rec is None:
                continue
            m = rec["metrics"]
            labels.append(f"{task}, {greedy}")
            ours.append(m["trial_success"])
            paper.append(_good_robot(task))
            errors.append(wilson(round(m["trial_success"] * m["trials"]), m["trials"]))
            inside = errors[-1][0] <= paper[-1] <= errors[-1][1]
            notes.append(f"{task} ({greedy}) {m['trial_success']:.2f} over {m['trials']} trials, Good Robot's "
                         f"{paper[-1]:.2f} {'inside' if inside else 'outside'} our interval")  # fmt: skip
    _paired_bars(ax, labels, ours, paper, errors, "trial success", (0, 1.05))
    ax.set_title("SPOT-Q, 4 blocks: ours (95% Wilson interval) and Good Robot's", fontsize=10)
    return Shown(fig, "SPOT-Q trial success: " + "; ".join(notes) + ".")


def table1_figure(results_dir: Path = RESULTS_DIR) -> Shown:
    """Table 1 (§5.1): block accuracy and IES of each model by training and test task, ours beside the paper's."""
    rec = _need("masker_table1", results_dir)
    cells = rec["metrics"]["cells"]
    labels = [f"{MODEL_LABELS[c['model']]} {c['train']}→{c['test']}" for c in cells]
    paper = [PAPER_TABLE1[(c["model"], c["train"], c["test"])] for c in cells]
    fig, (a, b) = _figure(2, 6.5)
    _paired_bars(a, labels, [c["block_accuracy"] for c in cells], [p[0] for p in paper], ylabel="block accuracy",
                 ylim=(0, 1.05))  # fmt: skip
    _paired_bars(b, labels, [c["ies"] for c in cells], [p[1] for p in paper], ylabel="IES (block lengths)")
    a.set_title("Table 1: block accuracy (higher is better)", fontsize=10)
    b.set_title("Table 1: IES (lower is better)", fontsize=10)
    by = {(c["model"], c["train"], c["test"]): c for c in cells}
    pairs = [(k[1], k[2]) for k in by if k[0] == "transformer" and ("unet", *k[1:]) in by]
    lower = sum(by[("transformer", *p)]["ies"] < by[("unet", *p)]["ies"] for p in pairs)
    paper_lower = sum(PAPER_TABLE1[("transformer", *p)][1] < PAPER_TABLE1[("unet", *p)][1] for p in pairs)
    examples = sorted({t["examples"] for r in rec["metrics"]["runs"] for t in r["test"].values()})
    low = wilson(examples[0], examples[0])[0]
    perfect = sum(c["block_accuracy"] == 1.0 for c in cells)
    return Shown(fig, f"{perfect} of our {len(cells)} cells pick the right block in every test example (the "
                 f"paper's: {min(p[0] for p in paper):.3f} to {max(p[0] for p in paper):.3f}); on "
                 f"{examples[0]} to {examples[-1]} test examples a perfect score's 95% interval reaches down to "
                 f"{low:.2f}, so block accuracy does not separate the models here. By IES, the TFMR places "
                 f"closer than the UNet in {lower} of {len(pairs)} settings (the paper: {paper_lower} of "
                 f"{len(pairs)}).")  # fmt: skip


def table2_figure(results_dir: Path = RESULTS_DIR) -> Shown:
    """Table 2 (§5.1): task and colour success of the guided policy per task and model, ours beside the
    paper's, with 95% Wilson intervals (over trials for task success, over grasps for colour success)."""
    from lgm_lite.guide import TABLE2_MODELS
    from lgm_lite.guide.report import load_table2

    cells = load_table2(results_dir)
    keys = [(t, m) for t in TASK_LABELS for m in TABLE2_MODELS if (t, m) in cells]
    if not keys:
        raise FileNotFoundError("no data/results/table2_*.json; expected the shipped Table 2 cells")
    labels = [f"{TASK_LABELS[t]}, {MODEL_LABELS[m]}" for t, m in keys]
    fig, (a, b) = _figure(2, 6)
    ms = [cells[k]["metrics"] for k in keys]
    _paired_bars(a, labels, [m["task_success"] for m in ms], [PAPER_TABLE2[k][0] for k in keys],
                 [wilson(round(m["task_success"] * m["trials"]), m["trials"]) for m in ms], "task success",
                 (0, 1.05))  # fmt: skip
    _paired_bars(b, labels, [m["color_success"] for m in ms], [PAPER_TABLE2[k][1] for k in keys],
                 [wilson(m["correct_color_grasps"], m["successful_grasps"]) for m in ms], "colour success (grasps)",
                 (0, 1.05))  # fmt: skip
    a.set_title("Table 2: task success, 100 trials per cell", fontsize=10)
    b.set_title("Table 2: grasps of the commanded colour", fontsize=10)
    gains = []
    for task in TASK_LABELS:
        if (task, "transformer") in cells and (task, "rl-only") in cells:
            ours = cells[(task, "transformer")]["metrics"]["task_success"] - cells[(task, "rl-only")]["metrics"][
                "task_success"]  # fmt: skip
            paper = PAPER_TABLE2[(task, "transformer")][0] - PAPER_TABLE2[(task, "rl-only")][0]
            gains.append(f"{task} {100 * ours:+.0f} points (paper {100 * paper:+.0f})")
    reference = load_table2(results_dir, ("reference",))
    ceiling = "; ".join(f"{t} {reference[(t, 'reference')]['metrics']['task_success']:.0%}" for t in TASK_LABELS
                        if (t, "reference") in reference)  # fmt: skip
    reading = "Guiding SPOT-Q with the TFMR's masks against RL alone, task success: " + "; ".join(gains) + "."
    if ceiling:
        reading += (f" With reference masks from the simulator's true poses the same policies reach {ceiling}: "
                    "the most a masker could give them.")  # fmt: skip
    return Shown(fig, reading)


def table3_figure(results_dir: Path = RESULTS_DIR) -> Shown:
    """Table 3 (§4.3): the TFMR on held-out colour pairs against random splits of the same size; our bars
    are the mean over the folds, the error bars their range, the dots each fold."""
    rec = _need("masker_table3", results_dir)
    cells = {(c["task"], c["design"]): c for c in rec["metrics"]["cells"]}
    keys = [(t, d) for t in ("stacks", "rows") for d in ("random", "unseen") if (t, d) in cells]
    labels = [f"{t}, {d}" for t, d in keys]
    fig, axes = _figure(2, 5)
    for ax, key, index, ylabel in ((axes[0], "block_accuracy", 0, "block accuracy"),
                                   (axes[1], "ies", 1, "IES (block lengths)")):  # fmt: skip
        folds = [cells[k][f"{key}_per_fold"] for k in keys]
        _paired_bars(ax, labels, [cells[k][key] for k in keys], [PAPER_TABLE3[k][index] for k in keys],
                     [(min(f), max(f)) for f in folds], ylabel)  # fmt: skip
        for x, f in enumerate(folds):
            ax.plot(np.full(len(f), x - 0.2), f, "o", color="white", markeredgecolor="black", markersize=4)
        ax.set_title(f"Table 3: {ylabel} over {cells[keys[0]]['folds']} folds", fontsize=10)
    axes[0].set_ylim(0, 1.05)
    notes = []
    for task in ("stacks", "rows"):
        if (task, "random") in cells and (task, "unseen") in cells:
            gap = cells[(task, "unseen")]["block_accuracy"] - cells[(task, "random")]["block_accuracy"]
            spread = max(np.ptp(cells[(task, d)]["block_accuracy_per_fold"]) for d in ("random", "unseen"))
            paper = PAPER_TABLE3[(task, "unseen")][0] - PAPER_TABLE3[(task, "random")][0]
            notes.append(f"{task}: unseen {100 * gap:+.1f} points from random (paper {100 * paper:+.1f}), "
                         f"while single folds spread over up to {100 * spread:.1f} points")  # fmt: skip
    return Shown(fig, "Held-out colour pairs against a random split of the same size: " + "; ".join(notes)
                 + ". A gap smaller than the spread over folds is not a measured difference.")  # fmt: skip


def _seed_range(cell: dict, key: str) -> tuple[float, float] | None:
    """The range of a test figure over a cell's seeds, or None for a cell run once."""
    runs = cell.get("seed_runs", [cell])
    if len(runs) < 2:
        return None
    values = [r["test"][key] for r in runs]
    return min(values), max(values)


def _best_cells_figure(cells: list[dict], rows: list[tuple[str, dict, tuple]], title: str) -> Shown:
    """Paired bars of the best cell per row (``(label, match, (k, block acc., IES))`` of the paper's table)."""
    best = [_best(cells, **match) for _, match, _ in rows]
    labels = [label for label, _, _ in rows]
    fig, (a, b) = _figure(2, 6)
    for ax, key, index, ylabel in ((a, "block_accuracy", 1, "test block accuracy"), (b, "ies", 2, "test IES "
                                                                                                  "(block lengths)")):
        _paired_bars(ax, labels, [c and c["test"][key] for c in best], [p[index] for _, _, p in rows],
                     [c and _seed_range(c, key) for c in best], ylabel)  # fmt: skip
        ax.set_title(f"{title}: {ylabel}", fontsize=10)
    a.set_ylim(0, 1.05)
    run = [(c, p) for c, (_, _, p) in zip(best, rows) if c is not None]
    ahead = sum(c["test"]["block_accuracy"] > p[1] for c, p in run)
    seeds = sum(len(c.get("seed_runs", [c])) > 1 for c, _ in run)
    reading = (f"{len(run)} of {len(rows)} rows run; ours is above the paper's block accuracy in {ahead} of them"
               f"{f', and {seeds} best cells have several seeds (error bars: their range)' if seeds else ''}.")
    unet = [c for c, (_, m, _) in zip(best, rows) if c is not None and m["model"] == "unet"]
    tfmr = [c for c, (_, m, _) in zip(best, rows) if c is not None and m["model"] == "transformer"]
    if unet and tfmr:
        gap = max(c["test"]["block_accuracy"] for c in tfmr) - max(c["test"]["block_accuracy"] for c in unet)
        paper_gap = (max(p[1] for _, m, p in rows if m["model"] == "transformer")
                     - max(p[1] for _, m, p in rows if m["model"] == "unet"))  # fmt: skip
        reading += (f" The best TFMR is {100 * gap:+.1f} points from the best UNet (paper: {100 * paper_gap:+.1f}): "
                    "our UNet is far stronger than the paper's.")  # fmt: skip
    return Shown(fig, reading)


def table4_figure(results_dir: Path = RESULTS_DIR) -> Shown:
    """Table 4 (§5.2): the cell best on dev per model, embedding and input, full Bisk data; test figures."""
    cells, _ = _bisk_cells(results_dir, False)
    rows = [(f"{MODEL_LABELS[m]} {EMBED_LABEL[e].split(' → ')[-1]}, {i}", {"model": m, "embed": e, "input": i}, p)
            for (m, e, i), p in PAPER_TABLE4.items()]  # fmt: skip
    return _best_cells_figure(cells, rows, "Table 4")


def table5_figure(results_dir: Path = RESULTS_DIR, feasible_set: str = DEFAULT_FEASIBLE_SET) -> Shown:
    """Table 5 (§5.2): image input on the physically feasible subset ``feasible_set`` (the default one,
    :data:`lgm_lite.bisk.subsets.DEFAULT_FEASIBLE_SET`, unless told), best on dev per model and embedding."""
    cells, _ = _bisk_cells(results_dir, True, feasible_set)
    rows = [(f"{MODEL_LABELS[m]} {EMBED_LABEL[e].split(' → ')[-1]}", {"model": m, "embed": e, "input": "image"}, p)
            for (m, e), p in PAPER_TABLE5.items()]  # fmt: skip
    return _best_cells_figure(cells, rows, f"Table 5 ({feasible_set} subset)")


def table6_figure(results_dir: Path = RESULTS_DIR) -> Shown:
    """Table 6 (App. C.2): utterances, tokens and word types of all moves and of the feasible ones, and the
    share of each split's moves the feasibility filter removes (§4.4), ours beside the paper's."""
    rec = _need("bisk_table6", results_dir)
    ours, split = rec["metrics"]["table6"], rec["metrics"]["filter"]
    fig, axes = _figure(4, 3.4, 3.4)
    for ax, key, label in zip(axes, ("utterances", "tokens", "types"), ("utterances", "tokens", "word types")):
        _paired_bars(ax, ["all moves", "feasible"], [ours["all"][key], ours["feasible"][key]],
                     [BISK_TABLE6["bisk"][key], BISK_TABLE6["feasible"][key]], ylabel=label)  # fmt: skip
        ax.set_title(f"Table 6: {label}", fontsize=10)
    names = [s for s in split if s in BISK_REMOVED]
    _paired_bars(axes[3], names, [split[s]["removed_fraction"] for s in names], [BISK_REMOVED[s] for s in names],
                 ylabel="share of moves removed", ylim=(0, 1))  # fmt: skip
    axes[3].set_title("the feasibility filter", fontsize=10)
    kept, paper_kept = ours["feasible"]["utterances"] / ours["all"]["utterances"], (
        BISK_TABLE6["feasible"]["utterances"] / BISK_TABLE6["bisk"]["utterances"])  # fmt: skip
    reasons = Counter()
    for s in names:
        reasons.update({r: n for r, n in split[s]["reasons"].items() if r != "feasible"})
    first = reasons.most_common(1)[0][0] if reasons else None
    return Shown(fig, f"Both start from the same {ours['all']['utterances']:,} utterances. Our filter (calibration "
                 f"`{rec['metrics']['calibration']}`) keeps {kept:.0%} of them, the paper's {paper_kept:.0%}: ours "
                 "removes " + ", ".join(f"{split[s]['removed_fraction']:.0%} of {s} (paper {BISK_REMOVED[s]:.0%})"
                                        for s in names)
                 + (f"; the most common reason a move is removed: *{first}* (notebook 07 shows each reason)."
                    if first else "."))  # fmt: skip


def grid_figure(results_dir: Path = RESULTS_DIR, feasible: bool = False,
                feasible_set: str = DEFAULT_FEASIBLE_SET) -> Shown:  # fmt: skip
    """Table 7 (full data) or 8 (``feasible``, on ``feasible_set``; App. C.5): every cell of the grid run with the
    paper's recipe, our test figure against the paper's for the same cell (the diagonal: equal); error bars, a
    cell's range over its seeds."""
    paper = PAPER_TABLE8 if feasible else PAPER_TABLE7
    number = f"8 ({feasible_set} subset)" if feasible else 7
    cells, _ = _bisk_cells(results_dir, feasible, feasible_set)
    ours = [c for c in cells if _recipe(c) == "paper" and _cell_key(c) in paper]
    if not ours:
        flags = f" --feasible --calibration {feasible_set}" if feasible else ""
        return Shown(None, f"Table {number}: no cell run yet (`python -m lgm_lite bisk grid{flags}`).")
    fig, axes = _figure(2, 4.6, 4.2)
    markers = {"state": "o", "image": "s"}
    colours = {"unet": "tab:orange", "transformer": "tab:blue"}
    for ax, key, index, label in ((axes[0], "block_accuracy", 0, "test block accuracy"),
                                  (axes[1], "ies", 1, "test IES (block lengths)")):  # fmt: skip
        for c in ours:
            x, y = paper[_cell_key(c)][index], c["test"][key]
            spread = _seed_range(c, key)
            yerr = None if spread is None else [[y - spread[0]], [spread[1] - y]]
            ax.errorbar(x, y, yerr=yerr, fmt=markers[c["input"]], color=colours[c["model"]], capsize=3,
                        markersize=6, alpha=0.85)  # fmt: skip
        values = [paper[_cell_key(c)][index] for c in ours] + [c["test"][key] for c in ours]
        low, high = min(values), max(values)
        pad = 0.05 * (high - low or 1)
        ax.plot([low - pad, high + pad], [low - pad, high + pad], "k--", linewidth=0.8)
        ax.set(xlabel=f"paper's {label}", ylabel=f"our {label}", title=f"Table {number}: {label}")
        ax.grid(alpha=0.3)
    for model, colour in colours.items():
        axes[0].plot([], [], "o", color=colour, label=MODEL_LABELS[model])
    for inp, marker in markers.items():
        axes[0].plot([], [], marker, color="black", fillstyle="none", label=f"{inp} input")
    axes[0].legend(fontsize=8, loc="lower right")
    above = sum(c["test"]["block_accuracy"] > paper[_cell_key(c)][0] for c in ours)
    mean, paper_mean = (np.mean([c["test"]["block_accuracy"] for c in ours]),
                        np.mean([paper[_cell_key(c)][0] for c in ours]))  # fmt: skip
    closer = sum(c["test"]["ies"] < paper[_cell_key(c)][1] for c in ours)
    return Shown(fig, f"Table {number}: {len(ours)} of {len(paper)} cells run with the paper's recipe; {above} lie "
                 f"above the diagonal in block accuracy (mean {mean:.3f} against the paper's {paper_mean:.3f} over "
                 f"the same cells) and {closer} have a lower IES than the paper's.")  # fmt: skip


def ablation_figure(results_dir: Path = RESULTS_DIR) -> Shown:
    """The fusion ablation (Table 2's protocol with one of lgm_lite's fusion rules off, App. B.1), drawn and read
    by :mod:`lgm_lite.guide.ablation` when it and ``data/results/ablation_*.json`` exist."""
    if not sorted(Path(results_dir).glob("ablation_*.json")):
        return Shown(None, "The fusion ablation: no data/results/ablation_*.json yet, so no figure.")
    try:
        from lgm_lite.guide import ablation
    except ImportError:
        return Shown(None, "The fusion ablation: lgm_lite.guide.ablation is not there yet, so no figure.")
    rows, _ = ablation.ablation_rows(results_dir)
    return Shown(ablation.ablation_figure(rows), ablation.ablation_reading(rows))


def _efficiency_reading(cells: list[dict]) -> str:
    """TFMR against UNet block accuracy at the smallest and the largest share of the training pairs."""
    shares = sorted({c["fraction"] for c in cells})
    by = {(c["model"], c["fraction"], c["test"]): c for c in cells}
    parts = []
    for share in (shares[0], shares[-1]):
        for test in ("stacks", "rows"):
            t, u = by.get(("transformer", share, test)), by.get(("unet", share, test))
            if t and u:
                parts.append(f"{share:.0%} of the pairs, {test}: TFMR {t['block_accuracy']:.3f} ± "
                             f"{t['block_accuracy_std']:.3f}, UNet {u['block_accuracy']:.3f} ± "
                             f"{u['block_accuracy_std']:.3f}")  # fmt: skip
    return "Block accuracy (mean ± standard deviation over seeds): " + "; ".join(parts) + "."


def efficiency_figure(results_dir: Path = RESULTS_DIR) -> Shown:
    """The data-efficiency curve (UNet and TFMR on 5-100% of the training pairs), drawn by
    :func:`lgm_lite.masker.plots.show_efficiency` when it and ``data/results/masker_efficiency.json`` exist."""
    path = Path(results_dir) / "masker_efficiency.json"
    if not path.is_file():
        return Shown(None, "The data-efficiency curve: no data/results/masker_efficiency.json yet, so no figure.")
    from lgm_lite.masker import plots

    if not hasattr(plots, "show_efficiency"):
        return Shown(None, "The data-efficiency curve: lgm_lite.masker.plots.show_efficiency is not there yet.")
    record = read_results(path)
    return Shown(plots.show_efficiency(record), _efficiency_reading(record["metrics"]["cells"]))


FIGURE_FILES: dict[str, tuple[str, ...]] = {
    "SPOT-Q": ("spotq_stack_eval", "spotq_stack_eval_plain", "spotq_row_eval", "spotq_row_eval_plain"),
    "Table 1": ("masker_table1",),
    "Table 2": tuple(f"table2_{t}_{m}" for t in ("stacks", "rows") for m in ("rl-only", "unet", "transformer")),
    "Table 3": ("masker_table3",),
    "Tables 4, 7": ("bisk_table7",),
    "Tables 5, 8": ("bisk_table8", "bisk_table8_lgmfilter", "bisk_table8_papertrain", "bisk_table8_convention",
                    "bisk_table8_support"),
    "Table 6": ("bisk_table6",),
    "Fusion ablation": ("ablation_*",),
    "Data efficiency": ("masker_efficiency",),
}
"""The results files each figure reads (file stems, globs allowed), for :func:`provenance_html`."""

_ABSOLUTE = re.compile(r"(?<![\w.])(/[^\s'\"]+|~/[^\s'\"]*|[A-Za-z]:\\[^\s'\"]+)")


def scrub_command(command: str) -> str:
    """A command without machine paths: an absolute path after an option becomes the option's name in capitals
    (``--out /tmp/e14/full`` -> ``--out OUT``), any other becomes ``PATH``."""
    words = command.split()
    for i, word in enumerate(words):
        if _ABSOLUTE.fullmatch(word):
            option = words[i - 1] if i and words[i - 1].startswith("--") else ""
            words[i] = option.lstrip("-").replace("-", "_").upper() or "PATH"
        else:
            words[i] = _ABSOLUTE.sub("PATH", word)
    return " ".join(words)


def provenance_rows(results_dir: Path = RESULTS_DIR) -> list[dict]:
    """One row per results file the figures read: figure, file, command (no machine paths), seed, short commit,
    wall minutes."""
    rows = []
    for figure, stems in FIGURE_FILES.items():
        for stem in stems:
            for path in sorted(Path(results_dir).glob(f"{stem}.json")):
                rec = read_results(path)
                rows.append({"figure": figure, "file": path.name, "command": scrub_command(rec["command"]),
                             "seed": rec["seed"], "commit": short_commit(rec["git_commit"]),
                             "minutes": round(rec["wall_seconds"] / 60, 1)})  # fmt: skip
    return rows


def provenance_html(results_dir: Path = RESULTS_DIR) -> str:
    """A collapsed HTML ``<details>`` block: each results file the figures read, with its command, seed, short
    commit and wall time (for a Bisk grid file, those of the latest ``bisk grid`` run merged into it)."""
    rows = provenance_rows(results_dir)
    head = "".join(f"<th>{h}</th>" for h in ("figure", "file", "command", "seed", "commit", "wall (min)"))
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in (r["figure"], r["file"])) +
        f"<td><code>{html.escape(r['command'])}</code></td><td>{r['seed']}</td><td><code>{r['commit']}</code></td>"
        f"<td>{r['minutes']}</td></tr>" for r in rows)  # fmt: skip
    return (f"<details><summary>Provenance: the {len(rows)} results files behind these figures (click to open)"
            f"</summary><p>Each file in <code>data/results/</code> was written by the command shown, at the commit "
            f"shown; paths of the machine that ran it are replaced by the option's name.</p><table><tr>{head}</tr>"
            f"{body}</table></details>")  # fmt: skip


def show(shown: Shown) -> None:
    """In a notebook: display the figure (once) and its reading below it."""
    from IPython.display import Markdown, display

    if shown.figure is None:  # nothing to draw (a results file or a plotting module not there yet)
        print(shown.reading)
        return
    display(shown.figure)
    from lgm_lite.viz import pyplot

    pyplot().close(shown.figure)
    display(Markdown(f"**Reading.** {shown.reading}"))
