"""Train/dev/test splits (§4.1) and the compositional folds of §4.3 with their random controls.

* **Main splits**: the base pairs are shuffled from the seed and split 80/10/10:
  ``train = round(0.8 n)``, ``dev = floor(0.1 n)``, ``test`` the rest. At the paper's
  sizes that is 368/46/46 for rows (460 pairs) and 598/74/76 for stacks (748).
* **Compositional folds** (§4.3, Table 3): each fold holds out every colour pair
  made only of one group of four colours ("we train ... with all color combinations
  except those made only of red, blue, yellow, and green blocks"), which is 6 of the
  28 order-invariant pairs, about a quarter, when all are seen. The fold's test set
  is every example of a held-out pair; its dev set (``floor(0.1 n)``) and train set
  are the rest, so no training example names a held-out pair. The four groups are
  the two halves and two cross halves of a seeded shuffle of the colours seen, so
  each colour is held out in two folds.
* **Random controls**: for each fold, a random split of all examples of the same
  train/dev/test sizes, where every pair can be seen in training.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lgm_lite.commands.templates import pair_key
from lgm_lite.world.colors import COLOR_NAMES

MAIN_SPLITS: tuple[str, ...] = ("train", "dev", "test")
NUM_FOLDS = 4


def main_split_sizes(n: int) -> dict[str, int]:
    """80/10/10: ``train = round(0.8 n)``, ``dev = floor(0.1 n)``, test the rest."""
    train = math.floor(0.8 * n + 0.5)
    dev = math.floor(0.1 * n)
    return {"train": train, "dev": dev, "test": n - train - dev}


def main_splits(n: int, seed: int) -> dict[str, np.ndarray]:
    """Example ids ``0 .. n-1`` shuffled from ``seed`` and split by :func:`main_split_sizes`; each sorted."""
    order = np.random.default_rng([int(seed), 101]).permutation(n)
    sizes = main_split_sizes(n)
    cut = np.cumsum([sizes[s] for s in MAIN_SPLITS])[:-1]
    return {name: np.sort(part) for name, part in zip(MAIN_SPLITS, np.split(order, cut))}


@dataclass
class Fold:
    """One compositional fold and its random control, as example ids."""

    index: int
    heldout_colors: list[str]
    heldout_pairs: list[str]
    seen_pairs: int
    """How many order-invariant pairs the whole dataset has."""
    unseen: dict[str, np.ndarray] = field(default_factory=dict)
    random: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def heldout_fraction(self) -> float:
        return len(self.heldout_pairs) / max(self.seen_pairs, 1)


def colour_groups(colors: Sequence[str], seed: int) -> list[list[str]]:
    """The :data:`NUM_FOLDS` held-out colour groups: halves and cross halves of a seeded shuffle."""
    shuffled = [str(c) for c in np.random.default_rng([int(seed), 202]).permutation(list(colors))]
    quarters = [list(q) for q in np.array_split(np.array(shuffled, dtype=object), 4)]
    picks = ((0, 1), (2, 3), (0, 2), (1, 3))
    groups = [[str(c) for c in quarters[i] + quarters[j]] for i, j in picks]
    return [sorted(g, key=COLOR_NAMES.index) for g in groups]


def pairs_within(group: Sequence[str]) -> set[str]:
    """Every order-invariant pair made only of ``group``'s colours."""
    return {pair_key(a, b) for i, a in enumerate(group) for b in group[i + 1 :]}


def compositional_folds(keys: Sequence[str], seed: int) -> list[Fold]:
    """The folds of §4.3 for examples whose order-invariant colour pairs are ``keys`` (indexed by example id)."""
    keys = list(keys)
    n = len(keys)
    seen = sorted(set(keys))
    colors = sorted({c for k in seen for c in k.split("+")}, key=COLOR_NAMES.index)
    dev_size = math.floor(0.1 * n)
    folds = []
    for index, group in enumerate(colour_groups(colors, seed)):
        heldout = sorted(pairs_within(group) & set(seen))
        test = np.array([u for u, k in enumerate(keys) if k in heldout], dtype=np.int64)
        rest = np.array([u for u, k in enumerate(keys) if k not in heldout], dtype=np.int64)
        rest = np.random.default_rng([int(seed), 303, index]).permutation(rest)
        dev_n = min(dev_size, len(rest) // 2)
        unseen = {"train": np.sort(rest[dev_n:]), "dev": np.sort(rest[:dev_n]), "test": test}
        order = np.random.default_rng([int(seed), 404, index]).permutation(n)
        sizes = [len(unseen["train"]), len(unseen["dev"])]
        random = dict(zip(MAIN_SPLITS, (np.sort(p) for p in np.split(order, np.cumsum(sizes)))))
        folds.append(Fold(index, group, heldout, len(seen), unseen, random))
    return folds


def fold_split_name(design: str, index: int, part: str) -> str:
    """The file stem of a fold's split, e.g. ``unseen0_train`` or ``random3_test``."""
    if design not in ("unseen", "random") or part not in MAIN_SPLITS:
        raise ValueError(f"unknown fold split {design}{index}_{part}; expected unseen|random, train|dev|test")
    return f"{design}{index}_{part}"
