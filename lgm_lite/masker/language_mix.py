"""The masker's training set in the mixed language (lgm_lite's addition to §4.1's templates).

Each train example appears under every command of
:data:`~lgm_lite.commands.language.TRAINING_MIX`: the template, seen paraphrases
and, for rows on a clear side of *b*, a side command; every flip of §4.1 renders
its own command. Held-out forms never occur in it.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from lgm_lite.commands.dataset import CommandDataset
from lgm_lite.commands.language import TRAINING_MIX, example_command
from lgm_lite.masker.data import TrainingSet


def mixed_training_set(datasets: Sequence[CommandDataset], size: int, seed: int,
                       mix: Sequence[str] = TRAINING_MIX) -> TrainingSet:  # fmt: skip
    """The :class:`~lgm_lite.masker.data.TrainingSet` of ``datasets`` with every example under each command of ``mix``.

    Inputs and targets are stored once; the ``len(mix)`` copies of an example share them through
    the set's input and target indices. Copy ``k`` of an example draws its paraphrase from
    ``(seed, uid, k)``, and each flip renders it with its own side phrase.
    """
    base = TrainingSet.from_command_datasets(datasets, size)
    rows = [(d, r) for d in datasets for r in range(d.base_size)]
    commands, index = [], []
    for k, language in enumerate(mix):
        for i, (d, r) in enumerate(rows):
            per_variant = [example_command(d.examples, r, d.task, language, seed, k, flip) for flip in base.variants]
            if per_variant[0] is None:
                per_variant = [example_command(d.examples, r, d.task, "seen", seed, k, f) for f in base.variants]
            commands.append(per_variant)
            index.append(i)
    index_t = torch.tensor(index, dtype=torch.long)
    return TrainingSet(base.inputs, base.targets, commands, base.variants, base.copies, base.sigma,
                       input_index=index_t, target_index=index_t)  # fmt: skip
