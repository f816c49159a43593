"""Loading a split as a torch Dataset: command, input tensor and the targets of Eq. (1)-(2).

:func:`load_split` reads one split of a dataset folder and returns a
:class:`CommandDataset`. Its samples are the split's base examples expanded by
the split's augmentation (§4.1), applied on the fly:

* ``train``: 15 samples per example, the identity and four flips, each clean and with two noisy copies;
* ``unseen{k}_train`` and ``random{k}_train`` (§4.3): the five geometric variants, no noise;
* every dev and test split: the base examples as recorded.

Sample ``i`` is example ``i // per_example``; within an example, the variant
(flip) changes slowest and the noise copy fastest. Each sample is a dict:

* ``command``: the (flipped) command, a string;
* ``input``: ``(4, 224, 224)`` float32, RGB / 255 and height / 0.5 m, plus noise on noisy copies;
* ``grasp_mask``, ``place_mask``: ``(224, 224)`` float32 in {0, 1}, the targets ``M^grasp`` and ``M^place``;
* ``grasp_state``, ``place_state``: ``(224, 224)`` int64, ``S^grasp`` and ``S^place`` (0 background, 1 + colour index);
* ``grasp_pixel``, ``place_pixel`` (int64 ``(2,)``), ``grasp_angle``, ``place_angle`` (float32, radians in [0, pi));
* ``uid``, ``variant`` (index into :data:`~lgm_lite.commands.directions.VARIANTS`), ``copy`` (0 clean).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from lgm_lite.cli_support import shorten
from lgm_lite.commands.augment import (
    NOISE_SIGMA,
    VARIANTS,
    add_noise,
    encode_input,
    flip_angle,
    flip_array,
    flip_command,
    flip_pixel,
    noise_rng,
)
from lgm_lite.commands.splits import MAIN_SPLITS
from lgm_lite.commands.storage import DatasetError, concatenate, read_split, take
from lgm_lite.commands.targets import state_map


def augmentation_of(meta: dict, augment: bool = True) -> tuple[tuple[str, ...], int]:
    """A split's geometric variants (the identity, then its flips) and its copies per variant (1 + noisy ones)."""
    spec = meta.get("augmentation") or {}
    if not augment:
        return ("identity",), 1
    return ("identity", *spec.get("flips", [])), 1 + int(spec.get("noise_copies", 0))


class CommandDataset(Dataset):
    """One split: base examples (numpy arrays, one row each) and the augmentation applied when indexing."""

    def __init__(
        self,
        examples: dict[str, np.ndarray],
        meta: dict,
        augment: bool = True,
        seed: int | None = None,
    ) -> None:
        self.examples = examples
        self.meta = meta
        self.task: str = meta["task"]
        self.split: str = meta["split"]
        self.augment = augment
        self.variants, self.copies = augmentation_of(meta, augment)
        self.sigma = float((meta.get("augmentation") or {}).get("noise_sigma", NOISE_SIGMA))
        self.seed = int(meta["seed"] if seed is None else seed)

    @property
    def base_size(self) -> int:
        """Base examples in the split."""
        return len(self.examples["uid"])

    @property
    def per_example(self) -> int:
        """Samples per base example: variants x copies (15 for the main train split)."""
        return len(self.variants) * self.copies

    def __len__(self) -> int:
        return self.base_size * self.per_example

    def subset(self, fraction: float, seed: int) -> CommandDataset:
        """The split cut to ``fraction`` of its base examples, each with all of its flips and noise copies.

        The examples kept are the first ``ceil(fraction * base_size)`` of a permutation seeded by ``seed``
        alone, so for one seed a smaller share is a subset of a larger one (the data-efficiency curve of
        ``masker efficiency``: does a model learn from few recorded pairs?). A noise copy depends on its
        example's uid, not its row, so a kept example is augmented exactly as in the whole split.
        """
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"training fraction {fraction!r} is out of range; expected a share in (0, 1]")
        keep = max(1, math.ceil(fraction * self.base_size - 1e-9))
        order = np.random.default_rng([int(seed), 26]).permutation(self.base_size)
        rows = np.sort(order[:keep])
        return CommandDataset(take(self.examples, rows), self.meta, augment=self.augment, seed=self.seed)

    def locate(self, index: int) -> tuple[int, str, int]:
        """Sample ``index`` as (base row, flip, noise copy)."""
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample {index} is out of range; the split {self.split!r} has {len(self)} samples")
        row, rest = divmod(index % len(self), self.per_example)
        variant, copy = divmod(rest, self.copies)
        return row, self.variants[variant], copy

    def targets(self, row: int, flip: str = "identity") -> dict:
        """Command and targets of base example ``row`` under ``flip``, as numpy arrays (no input, no noise)."""
        ex = {k: v[row] for k, v in self.examples.items()}
        colors = [str(c) for c in ex["colors"]]
        return {
            "command": flip_command(str(ex["command"]), flip),
            "grasp_mask": flip_array(ex["grasp_mask"], flip),
            "place_mask": flip_array(ex["place_mask"], flip),
            "grasp_state": flip_array(state_map(ex["ids"], colors), flip),
            "place_state": flip_array(state_map(ex["ids_after"], colors), flip),
            "grasp_pixel": flip_pixel(ex["grasp_pixel"], flip),
            "place_pixel": flip_pixel(ex["place_pixel"], flip),
            "grasp_angle": flip_angle(float(ex["grasp_angle"]), flip),
            "place_angle": flip_angle(float(ex["place_angle"]), flip),
            "uid": int(ex["uid"]),
        }

    def inputs(self, row: int, flip: str = "identity", copy: int = 0) -> np.ndarray:
        """The model input ``(4, 224, 224)`` of base example ``row`` under ``flip``, with noise copy ``copy``."""
        x = encode_input(flip_array(self.examples["color"][row], flip), flip_array(self.examples["depth"][row], flip))
        if copy:
            uid = int(self.examples["uid"][row])
            x = add_noise(x, noise_rng(self.seed, uid, VARIANTS.index(flip), copy), self.sigma)
        return x

    def __getitem__(self, index: int) -> dict:
        row, flip, copy = self.locate(int(index))
        t = self.targets(row, flip)
        return {
            "command": t["command"],
            "input": torch.from_numpy(self.inputs(row, flip, copy)),
            "grasp_mask": torch.from_numpy(t["grasp_mask"].astype(np.float32)),
            "place_mask": torch.from_numpy(t["place_mask"].astype(np.float32)),
            "grasp_state": torch.from_numpy(t["grasp_state"]),
            "place_state": torch.from_numpy(t["place_state"]),
            "grasp_pixel": torch.tensor(t["grasp_pixel"], dtype=torch.int64),
            "place_pixel": torch.tensor(t["place_pixel"], dtype=torch.int64),
            "grasp_angle": torch.tensor(t["grasp_angle"], dtype=torch.float32),
            "place_angle": torch.tensor(t["place_angle"], dtype=torch.float32),
            "uid": t["uid"],
            "variant": VARIANTS.index(flip),
            "copy": copy,
        }

    def __repr__(self) -> str:
        return (
            f"CommandDataset({self.task} {self.split}: {self.base_size} examples x {self.per_example} "
            f"= {len(self)} samples)"
        )


def split_path(directory: str | Path, split: str) -> Path:
    """The file of ``split`` in a dataset folder."""
    return Path(directory) / f"{split}.npz"


def check_split_name(name: str) -> str:
    """``name`` if a dataset folder can hold a split of that name (train, dev, test, or a fold's such as
    ``unseen0_test``), else a one-line :class:`DatasetError`: a bad ``--split`` is refused before any data loads."""
    if name in MAIN_SPLITS or re.fullmatch(r"(unseen|random)\d+_(train|dev|test)", name):
        return name
    raise DatasetError(f"unknown split {shorten(name)}; expected one of {', '.join(MAIN_SPLITS)} or a fold's "
                       "(unseen0_test, random3_dev, ...)")


def _split_order(name: str) -> tuple:
    match = re.fullmatch(r"(unseen|random)(\d+)_(train|dev|test)", name)
    if match is None:
        return (MAIN_SPLITS.index(name), 0, False, 0) if name in MAIN_SPLITS else (9, 0, False, name)
    return (3, int(match[2]), match[1] == "random", MAIN_SPLITS.index(match[3]))


def split_names(directory: str | Path) -> list[str]:
    """The splits in a dataset folder: train, dev and test, then each fold's unseen and random splits.

    Only files named like a split count; any other ``.npz`` in the folder is not the dataset's.
    """
    names = (p.stem for p in Path(directory).glob("*.npz"))
    return sorted((n for n in names if _split_order(n)[0] < 9), key=_split_order)


def read_examples(directory: str | Path, split: str) -> tuple[dict[str, np.ndarray], dict]:
    """The base examples of ``split`` and its metadata; a reference split is resolved against train/dev/test."""
    arrays, meta = read_split(split_path(directory, split))
    if meta.get("kind") == "examples":
        return arrays, meta
    parts = [read_split(split_path(directory, s))[0] for s in meta.get("examples_from", MAIN_SPLITS)]
    pool = concatenate(parts)
    position = {int(u): i for i, u in enumerate(pool["uid"])}
    missing = [int(u) for u in arrays["uid"] if int(u) not in position]
    if missing:
        raise DatasetError(
            f"{split_path(directory, split)} refers to examples {missing[:5]} that train/dev/test do not hold; "
            "expected the files of one `commands build`"
        )
    return take(pool, [position[int(u)] for u in arrays["uid"]]), meta


def load_split(directory: str | Path, split: str = "train", augment: bool = True, seed: int | None = None):
    """A :class:`CommandDataset` for ``split`` of the dataset in ``directory``.

    ``augment=False`` gives the base examples only; ``seed`` overrides the noise seed
    (by default the build's seed, so every load draws the same noise).
    """
    examples, meta = read_examples(directory, split)
    return CommandDataset(examples, meta, augment=augment, seed=seed)
