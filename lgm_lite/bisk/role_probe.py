"""Which MiniLM layer knows which block a Bisk command moves? A linear probe (§5.2, App. C).

Most of the TFMR's grasp errors on the Bisk data pick a block that the command names, but as
the reference rather than as the block to move ("place Pepsi two spaces above BMW" grasps BMW).
Telling the two roles apart is a matter of the sentence, so it can be measured on MiniLM alone,
before any masker is trained, the way probing studies read linguistic structure off a
pretrained encoder's layers:

* **mentions**: every command (train and dev) that names at least two distinct blocks, one of
  them the moved block. A mention's feature at layer ℓ is the mean of its word pieces' states.
* **probe**: one logistic regression per layer, fit on the train mentions (moved or not),
  standardised, full batch, the same steps for every layer.
* **score**: on dev, a command counts as right when its moved block holds the highest-scoring
  mention. Naming the first block mentioned is the baseline.

``python -m lgm_lite bisk probe`` runs it (``data/results/bisk_role_probe.json``); Bisk cells of
the ``layer3`` recipe take the contextual features from the layer it favours.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence

import numpy as np
import torch
from tqdm import tqdm

from lgm_lite.bisk.loader import BLOCK_NAMES
from lgm_lite.masker.embeddings import MINILM_DIM, MINILM_LAYERS, MiniLM

NAME_PATTERN = re.compile(
    r"\b(" + "|".join(re.escape(n) for n in sorted(BLOCK_NAMES, key=len, reverse=True)) + r")\b", re.IGNORECASE
)
"""A block's logo name as a whole word or phrase, in any case; the longer name wins ("coca cola" over none)."""
PROBE_STEPS = 300
PROBE_RATE = 0.01
PROBE_L2 = 1e-3

Mention = tuple[int, int, int]
"""(first character, end character, block id) of one name in a command."""
ProbeCommand = tuple[str, list[Mention], int]
"""A command, its mentions, and the id of the block it moves."""


def mentions(command: str) -> list[Mention]:
    """Every block name in ``command``, in order."""
    return [(m.start(), m.end(), BLOCK_NAMES.index(m.group(1).lower())) for m in NAME_PATTERN.finditer(command)]


def probe_commands(examples, limit: int | None = None, seed: int = 0) -> list[ProbeCommand]:
    """The examples whose command names two or more distinct blocks, the moved one among them; at most
    ``limit`` of them, drawn with ``seed``."""
    out = []
    for ex in examples:
        found = mentions(ex.command)
        blocks = {b for _, _, b in found}
        if len(blocks) >= 2 and ex.move.moved_block in blocks:
            out.append((ex.command, found, int(ex.move.moved_block)))
    if limit is not None and limit < len(out):
        order = np.random.default_rng(seed).permutation(len(out))[:limit]
        out = [out[i] for i in sorted(order)]
    return out


@torch.no_grad()
def mention_states(minilm: MiniLM, data: Sequence[ProbeCommand], batch: int = 64,
                   progress: bool = False) -> list[tuple[torch.Tensor, list[int], int]]:  # fmt: skip
    """Per command: its mentions' states ``(mentions, layers + 1, 384)``, their block ids, and the moved block."""
    out = []
    starts = range(0, len(data), batch)
    for start in tqdm(starts, desc="MiniLM states", disable=not progress, file=sys.stderr):
        chunk = data[start : start + batch]
        enc = minilm.tokenizer([c for c, _, _ in chunk], return_tensors="pt", padding=True, return_offsets_mapping=True)
        offsets = enc.pop("offset_mapping")
        states = torch.stack(minilm.model(**enc, output_hidden_states=True).hidden_states, dim=1)  # B, L+1, T, D
        for i, (_, found, moved) in enumerate(chunk):
            pieces = [(offsets[i, :, 0] < e) & (offsets[i, :, 1] > s) & (offsets[i, :, 1] > offsets[i, :, 0])
                      for s, e, _ in found]  # fmt: skip
            feats = torch.stack([states[i][:, p].mean(dim=1) for p in pieces])
            out.append((feats, [b for _, _, b in found], moved))
    return out


def fit_probe(features: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A logistic regression on standardised ``features`` (N, D); returns (mean, std, weights with the bias last)."""
    mean, std = features.mean(0), features.std(0) + 1e-6
    x = torch.cat([(features - mean) / std, torch.ones(len(features), 1)], dim=1)
    w = torch.zeros(x.shape[1], requires_grad=True)
    opt = torch.optim.Adam([w], lr=PROBE_RATE)
    for _ in range(PROBE_STEPS):
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(x @ w, labels) + PROBE_L2 * (w[:-1] ** 2).sum()
        loss.backward()
        opt.step()
    return mean, std, w.detach()


def command_accuracy(states, layer: int, probe) -> float:
    """The share of commands whose moved block holds the highest-scoring mention at ``layer``."""
    mean, std, w = probe
    right = 0
    for feats, blocks, moved in states:
        scores = ((feats[:, layer] - mean) / std) @ w[:-1]
        right += blocks[int(torch.argmax(scores))] == moved
    return right / len(states)


def layer_accuracies(train, dev) -> list[float]:
    """Per layer (0 = input embeddings, ..., :data:`MINILM_LAYERS`), the probe's dev command accuracy."""
    out = []
    for layer in range(train[0][0].shape[1]):
        x = torch.cat([feats[:, layer] for feats, _, _ in train])
        y = torch.tensor([float(b == moved) for _, blocks, moved in train for b in blocks])
        out.append(command_accuracy(dev, layer, fit_probe(x, y)))
    return out


def first_named_accuracy(data: Sequence[ProbeCommand]) -> float:
    """The baseline: the share of commands whose first-named block is the moved one."""
    return float(np.mean([found[0][2] == moved for _, found, moved in data]))


def run_probe(train_examples, dev_examples, train_limit: int | None = 4000, seed: int = 0,
              progress: bool = False) -> dict:  # fmt: skip
    """The probe on Bisk examples: counts, the first-named baseline and the dev accuracy of every layer."""
    torch.manual_seed(seed)
    train = probe_commands(train_examples, train_limit, seed)
    dev = probe_commands(dev_examples)
    for split, data in (("train", train), ("dev", dev)):
        if not data:
            raise ValueError(f"no {split} command names two or more blocks with the moved one among them; "
                             "expected some, to probe on")  # fmt: skip
    minilm = MiniLM()
    accuracies = layer_accuracies(mention_states(minilm, train, progress=progress),
                                  mention_states(minilm, dev, progress=progress))  # fmt: skip
    best = int(np.argmax(accuracies))
    return {"train_commands": len(train), "dev_commands": len(dev), "feature_dim": MINILM_DIM,
            "layers": MINILM_LAYERS, "dev_accuracy_by_layer": accuracies, "best_layer": best,
            "first_named_baseline": first_named_accuracy(dev)}  # fmt: skip
