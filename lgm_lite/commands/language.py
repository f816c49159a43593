"""The recorded pairs in each language split: evaluation views and the mixed training set (lgm_lite's addition).

The recorded datasets keep §4.1's template commands, so Tables 1-3 mean what
the paper means. A language split re-words the same examples on the fly with
:mod:`~lgm_lite.commands.paraphrase`, seeded by ``(seed, example uid, copy)``:

* :class:`LanguageDataset`: one split's base examples with their command in
  one language (``template``, ``seen``, ``heldout``, ``side``); the side split
  keeps only the rows examples whose place is on one side of *b*
  (:func:`~lgm_lite.commands.sides.example_side`);
* :func:`example_command`: one example's command in one language, copy and flip,
  from which :func:`lgm_lite.masker.language_mix.mixed_training_set` builds the
  masker's mixed training set (each example under every command of
  :data:`TRAINING_MIX`). Held-out forms never occur in it.
"""

from __future__ import annotations

import numpy as np
from torch.utils.data import Dataset

from lgm_lite.commands.dataset import CommandDataset
from lgm_lite.commands.paraphrase import LANGUAGES, paraphrase
from lgm_lite.commands.sides import example_side

TRAINING_MIX: tuple[str, ...] = ("template", "seen", "seen", "side")
"""The commands each training example is seen with; ``side`` falls back to ``seen`` where the place has no side
(and for stacks)."""
EVAL_COPY = 1000
"""The copy index of evaluation commands, so they are never one of a training example's draws."""


def check_language(language: str) -> str:
    if language not in LANGUAGES:
        raise ValueError(f"unknown language {language!r}; expected one of {', '.join(LANGUAGES)}")
    return language


def pair_colors(examples: dict[str, np.ndarray], row: int) -> tuple[str, str]:
    """``(a, b)``: the colours of the grasped block and of *b*, for base example ``row``."""
    colors = examples["colors"][row]
    return str(colors[int(examples["grasped"][row])]), str(colors[int(examples["target"][row])])


def example_command(examples: dict[str, np.ndarray], row: int, task: str, language: str, seed: int,
                    copy: int = EVAL_COPY, flip: str = "identity") -> str | None:  # fmt: skip
    """Base example ``row``'s command in ``language`` under ``flip`` (None: a side command where there is no side)."""
    a, b = pair_colors(examples, row)
    side = None
    if language == "side":
        side = example_side(examples, row) if task == "rows" else None
        if side is None:
            return None
    if language == "template":
        from lgm_lite.commands.augment import flip_command

        return flip_command(str(examples["command"][row]), flip)
    return paraphrase(task, a, b, language, (seed, int(examples["uid"][row]), copy), side, flip)


class LanguageDataset(Dataset):
    """A split's base examples with each command re-worded in ``language`` (the samples of ``base``, un-augmented)."""

    def __init__(self, base: CommandDataset, language: str, seed: int = 0) -> None:
        if base.per_example != 1:
            raise ValueError(f"{base!r} is augmented; expected a split loaded with augment=False")
        self.base, self.language, self.seed = base, check_language(language), int(seed)
        self.task, self.split = base.task, base.split
        self.commands: list[str] = []
        self.rows: list[int] = []
        for row in range(base.base_size):
            command = example_command(base.examples, row, base.task, language, self.seed)
            if command is not None:
                self.rows.append(row)
                self.commands.append(command)

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, index: int) -> dict:
        sample = self.base[self.rows[index]]
        return {**sample, "command": self.commands[index]}

    def __repr__(self) -> str:
        return f"LanguageDataset({self.task} {self.split}, {self.language}: {len(self)} examples)"
