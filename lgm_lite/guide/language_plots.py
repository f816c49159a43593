"""Figures and tables of notebook 09: the grammar, where MiniLM puts unseen words, masks for paraphrases.

The notebook's cells stay narrative-sized; the work is here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lgm_lite.commands.paraphrase import HELDOUT, RELATIONS, SEEN, paraphrase


def grammar_markdown() -> str:
    """Every pool of the grammar as a Markdown table: slot, seen forms, held-out forms."""
    from lgm_lite.commands.paraphrase import FRAMES, NOUNS, PREFIXES, PUT, SUFFIXES, TAKE, VERBS

    rows = [("frames", FRAMES["stacks"]), ("verbs (stacks)", VERBS["stacks"]), ("verbs (rows)", VERBS["rows"]),
            ("two-clause first verb", TAKE), ("two-clause second verb (stacks)", PUT["stacks"]),
            ("two-clause second verb (rows)", PUT["rows"]), ("nouns", NOUNS),
            ("relations (stacks)", RELATIONS["stacks"]), ("relations (rows)", RELATIONS["rows"]),
            ("fillers before", PREFIXES), ("fillers after", SUFFIXES)]  # fmt: skip

    def cell(forms: Sequence[str]) -> str:
        shown = [f"`{f}`" for f in dict.fromkeys(forms) if f]
        return ", ".join(shown) or "(none)"

    lines = ["| slot | seen (in training) | held out (never in training) |", "|---|---|---|"]
    lines += [f"| {name} | {cell(pool[SEEN])} | {cell(pool[HELDOUT])} |" for name, pool in rows]
    return "\n".join(lines)


def examples_markdown(task: str, a: str, b: str, count: int = 6, seed: int = 0, side=None) -> str:
    """A few commands of each language for one pair, as a Markdown table."""
    languages = ["template", "seen", "heldout"] + (["side"] if side is not None else [])
    lines = ["| language | command |", "|---|---|"]
    for language in languages:
        n = 1 if language == "template" else count
        for i in range(n):
            text = paraphrase(task, a, b, language, (seed, i), side if language == "side" else None)
            lines.append(f"| {language} | {text} |")
    return "\n".join(lines)


def phrase_embeddings(phrases: Sequence[str]) -> np.ndarray:
    """Each phrase alone through MiniLM, its mean last-layer state, unit length (the reader's relation space)."""
    from lgm_lite.guide.reader import Features

    return Features().phrases(list(phrases)).numpy() / 10.0


def nearest_neighbours(queries: Sequence[str], vocabulary: Sequence[str], k: int = 3) -> list[tuple[str, list]]:
    """For each query (an unseen word or a typo), its ``k`` nearest vocabulary entries by cosine similarity."""
    q, v = phrase_embeddings(queries), phrase_embeddings(vocabulary)
    sims = q @ v.T
    return [(word, [(vocabulary[j], round(float(sims[i, j]), 2)) for j in np.argsort(-sims[i])[:k]])
            for i, word in enumerate(queries)]  # fmt: skip


def relation_map_figure():
    """The relation phrases of both tasks in MiniLM's sentence space, projected to 2-D (PCA); held-out ones ringed."""
    from lgm_lite.viz import pyplot

    phrases, tasks, held = [], [], []
    for task in ("stacks", "rows"):
        for split in (SEEN, HELDOUT):
            for p in RELATIONS[task][split]:
                phrases.append(p)
                tasks.append(task)
                held.append(split == HELDOUT)
    x = phrase_embeddings(phrases)
    x = x - x.mean(0)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    xy = x @ vt[:2].T
    fig, ax = pyplot().subplots(figsize=(6, 4.5), layout="constrained")
    for task, colour in (("stacks", "tab:red"), ("rows", "tab:blue")):
        for h in (False, True):
            idx = [i for i, (t, hh) in enumerate(zip(tasks, held)) if t == task and hh == h]
            ax.scatter(xy[idx, 0], xy[idx, 1], c=colour, s=80 if h else 40, marker="o",
                       edgecolors="black" if h else "none", linewidths=1.5,
                       label=f"{task}, {'held out' if h else 'seen'}")  # fmt: skip
    for (px, py), p in zip(xy, phrases):
        ax.annotate(p, (px, py), textcoords="offset points", xytext=(5, 4), fontsize=9)
    ax.set_xlabel("first principal component")
    ax.set_ylabel("second principal component")
    ax.set_title("relation phrases in MiniLM's sentence space")
    ax.legend(fontsize=8)
    return fig


def paraphrase_masks_figure(masker, sample: dict, commands: Sequence[str]):
    """One image, several phrasings: the masker's grasp and place probability for each (one column a command)."""
    import torch

    from lgm_lite.viz import pyplot

    image = sample["input"][None]
    rgb = np.clip(sample["input"][:3].permute(1, 2, 0).numpy(), 0, 1)
    fig, axes = pyplot().subplots(2, len(commands), figsize=(3.1 * len(commands), 6.4), layout="constrained",
                                  squeeze=False)  # fmt: skip
    with torch.no_grad():
        for j, command in enumerate(commands):
            out = masker(image, [command])
            for i, t in enumerate(("grasp", "place")):
                prob = torch.softmax(out[f"{t}_mask"], 1)[0, 1].numpy()
                ax = axes[i, j]
                ax.imshow(rgb)
                im = ax.imshow(prob, extent=(0, rgb.shape[1], rgb.shape[0], 0), alpha=0.55, cmap="magma",
                               vmin=0, vmax=1)  # fmt: skip
                ax.set_xticks([])
                ax.set_yticks([])
                ax.set_title(f"{t}: {command}" if len(command) < 34 else f"{t}: {command[:31]}...", fontsize=8)
    fig.colorbar(im, ax=axes, shrink=0.6, label='P("act here")')
    return fig
