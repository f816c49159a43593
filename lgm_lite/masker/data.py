"""Training batches for the masker, built at the network's resolution (§4.1's augmentation, fast).

:class:`~lgm_lite.commands.dataset.CommandDataset` serves full-resolution
samples one at a time, which is right for inspection and evaluation but
wasteful for training: every sample would be re-encoded, flipped and noised at
224 x 224 and then pooled to the network's side (112 or 56). :class:`TrainingSet`
does the expensive part once per base example:

* the input is encoded and average-pooled to the network's side;
* the grasp and place masks and state maps are kept at full resolution (uint8).

A batch then flips inputs and targets as tensors. Flips commute with the
pooling (the 224-pixel image splits into aligned 2 x 2 cells, which every flip
maps onto cells), so a flipped pooled input is exactly the pooled flipped
input. The pixelwise N(0, sigma) noise of §4.1 is drawn at the pooled side
with sigma / factor, the exact distribution of full-resolution noise after
average pooling; unlike the dataset's two fixed noisy copies it is drawn
afresh for every batch, from a seeded generator, so runs still repeat.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from lgm_lite.commands.augment import encode_input, flip_command
from lgm_lite.commands.dataset import CommandDataset
from lgm_lite.commands.targets import state_map

TARGETS = ("grasp_mask", "place_mask", "grasp_state", "place_state")


def flip_tensor(x: torch.Tensor, flip: str) -> torch.Tensor:
    """The flips of :func:`lgm_lite.commands.augment.flip_array`, on the last two (row, col) dims."""
    if flip == "identity":
        return x
    if flip == "horizontal":
        return x.flip(-1)
    if flip == "vertical":
        return x.flip(-2)
    if flip == "diagonal":
        return x.transpose(-1, -2)
    if flip == "antidiagonal":
        return x.flip(-2, -1).transpose(-1, -2)
    raise ValueError(f"unknown flip {flip!r}; expected identity, horizontal, vertical, diagonal or antidiagonal")


class TrainingSet:
    """Base examples of one or more training splits, pooled once; :meth:`batch` applies the augmentation.

    ``inputs``: (N, C, s, s) at the network's side; ``targets``: (N, H, W) uint8 maps at the data's
    resolution (the loss pools them to the output grid); ``commands[i][v]``: example ``i``'s command
    under ``variants[v]``; ``copies``: 1 + noisy copies per variant; ``sigma``: the noise's standard
    deviation at the network's side.
    """

    def __init__(self, inputs: torch.Tensor, targets: dict[str, torch.Tensor], commands: list[list[str]],
                 variants: Sequence[str] = ("identity",), copies: int = 1, sigma: float = 0.0,
                 input_index: torch.Tensor | None = None,
                 target_index: torch.Tensor | None = None) -> None:  # fmt: skip
        self.inputs, self.targets, self.commands = inputs, targets, commands
        self.variants, self.copies, self.sigma = tuple(variants), int(copies), float(sigma)
        self.size = inputs.shape[-1]
        count = len(commands)
        self.input_index = torch.arange(count) if input_index is None else input_index
        """Example ``i``'s row in ``inputs`` (examples may share an input, e.g. several instructions per move)."""
        self.target_index = torch.arange(count) if target_index is None else target_index
        """Example ``i``'s row in every ``targets`` map."""

    @classmethod
    def from_command_datasets(cls, datasets: Sequence[CommandDataset], size: int) -> TrainingSet:
        """The template-command train splits of one or more tasks, augmented as each split's metadata says."""
        if not datasets:
            raise ValueError("no training splits given; expected at least one dataset")
        first = datasets[0]
        for d in datasets[1:]:
            if (d.variants, d.copies) != (first.variants, first.copies):
                raise ValueError(f"{d!r} is augmented differently from {first!r}; expected the same augmentation")
        inputs, targets, commands = [], {k: [] for k in TARGETS}, []
        factor = 1
        for d in datasets:
            ex = d.examples
            for row in range(d.base_size):
                x = torch.from_numpy(encode_input(ex["color"][row], ex["depth"][row]))
                factor = x.shape[-1] // size
                inputs.append(F.avg_pool2d(x[None], factor)[0] if factor > 1 else x)
                colors = [str(c) for c in ex["colors"][row]]
                targets["grasp_mask"].append(ex["grasp_mask"][row].astype(np.uint8))
                targets["place_mask"].append(ex["place_mask"][row].astype(np.uint8))
                targets["grasp_state"].append(state_map(ex["ids"][row], colors).astype(np.uint8))
                targets["place_state"].append(state_map(ex["ids_after"][row], colors).astype(np.uint8))
                commands.append([flip_command(str(ex["command"][row]), f) for f in first.variants])
        return cls(torch.stack(inputs), {k: torch.from_numpy(np.stack(v)) for k, v in targets.items()}, commands,
                   first.variants, first.copies, first.sigma / factor)  # fmt: skip

    @property
    def base_size(self) -> int:
        return len(self.commands)

    @property
    def per_example(self) -> int:
        return len(self.variants) * self.copies

    def __len__(self) -> int:
        return self.base_size * self.per_example

    def batch(self, indices: Sequence[int], generator: torch.Generator) -> dict:
        """Samples ``indices`` (the order of :meth:`CommandDataset.locate`): inputs, commands, full-size targets."""
        xs, cmds, tgts = [], [], {k: [] for k in TARGETS}
        for index in indices:
            row, rest = divmod(int(index), self.per_example)
            variant, copy = divmod(rest, self.copies)
            flip = self.variants[variant]
            x = flip_tensor(self.inputs[int(self.input_index[row])], flip)
            if copy:
                x = x + torch.randn(x.shape, generator=generator) * self.sigma
            xs.append(x)
            cmds.append(self.commands[row][variant])
            for k in TARGETS:
                tgts[k].append(flip_tensor(self.targets[k][int(self.target_index[row])], flip))
        return {"input": torch.stack(xs).contiguous(), "command": cmds,
                **{k: torch.stack(v).long() for k, v in tgts.items()}}  # fmt: skip

    def epoch(self, batch_size: int, generator: torch.Generator):
        """Batches covering every sample once, in an order drawn from ``generator``."""
        order = torch.randperm(len(self), generator=generator).tolist()
        for start in range(0, len(order), batch_size):
            yield self.batch(order[start : start + batch_size], generator)
