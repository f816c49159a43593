"""The Bisk et al. samples the masker trains on (§4.4, §5.2): :func:`load_bisk`.

One sample per (move, instruction) of the usable moves (one block moved; App.
C.1), optionally only the physically feasible ones (App. C.2). Two inputs, as
in §5.2 ("we train models on state representations ... as well as birds-eye
color and depth images ... with no modifications to the architecture"):

* ``"state"``: the 64 x 64 grid before the move (:mod:`~lgm_lite.bisk.grid`),
  one-hot: ``(21, 64, 64)`` float32, channel 0 empty, channel ``1 + i`` block
  ``i``. Targets are at 64 x 64; a block is 4 cells on a side.
* ``"image"``: the rendered state before the move (:mod:`~lgm_lite.bisk.port`),
  encoded as the template data is (:func:`lgm_lite.commands.augment.encode_input`):
  ``(4, 224, 224)``, RGB / 255 and height / 0.5 m. Targets are the rendered
  block-id maps at 224 x 224; a block is 14 pixels on a side.

Every sample is a dict: ``command`` (str), ``input`` (float32 tensor),
``grasp_mask`` and ``place_mask`` (float32 {0, 1}, the moved block before and
after the move), ``grasp_state`` and ``place_state`` (int64 class maps: 0 the
background, ``1 + id`` a block; before and after), ``grasp_pixel`` and
``place_pixel`` (int64 ``(row, col)`` of the block's centre before and after,
the references of block accuracy and IES), ``block_pixels`` (a block side in
pixels, for IES in block lengths) and ``moved_block`` (its id).
:meth:`BiskDataset.stacked` gives the whole split as a few stacked tensors,
each state and each move stored once.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from lgm_lite.bisk.examples import Example, Move, MoveCounts, examples_of, usable_moves
from lgm_lite.bisk.grid import BLOCK_CELLS, GRID_SIZE, centre_cell, footprint, state_classes, state_grid
from lgm_lite.bisk.loader import MAX_BLOCKS, BiskError, Configuration, check_split, load_split

INPUTS = ("state", "image")
STATE_CHANNELS = 1 + MAX_BLOCKS
"""The one-hot state encoding's channels: empty, then one per block id."""


def encode_state(grid: np.ndarray) -> np.ndarray:
    """A grid of block ids (-1 empty) as the one-hot ``(21, 64, 64)`` float32 input."""
    classes = state_classes(grid)
    return (np.arange(STATE_CHANNELS)[:, None, None] == classes[None]).astype(np.float32)


@dataclass
class MoveTargets:
    """The targets of one move at the input's side: masks (bool), state maps (uint8), centres (int64)."""

    grasp_mask: np.ndarray
    place_mask: np.ndarray
    grasp_state: np.ndarray
    place_state: np.ndarray
    grasp_pixel: np.ndarray
    place_pixel: np.ndarray


class _StateView:
    """Inputs and targets from the 64 x 64 grids."""

    block_pixels = BLOCK_CELLS

    def __init__(self, configs: Sequence[Configuration]) -> None:
        self.configs = configs
        self._grids: dict[tuple[int, int], np.ndarray] = {}

    def grid(self, config: int, state: int) -> np.ndarray:
        key = (config, state)
        if key not in self._grids:
            c = self.configs[config]
            self._grids[key] = state_grid(c.states[state], c.side_length)
        return self._grids[key]

    def input(self, config: int, state: int) -> np.ndarray:
        return encode_state(self.grid(config, state))

    def _mask(self, move: Move, state: int) -> np.ndarray:
        c = self.configs[move.config]
        mask = self.grid(move.config, state) == move.moved_block
        return mask if mask.any() else footprint(c.states[state][move.moved_block], c.side_length)

    def targets(self, move: Move) -> MoveTargets:
        c = self.configs[move.config]
        b = move.moved_block
        return MoveTargets(
            grasp_mask=self._mask(move, move.start),
            place_mask=self._mask(move, move.finish),
            grasp_state=state_classes(self.grid(move.config, move.start)).astype(np.uint8),
            place_state=state_classes(self.grid(move.config, move.finish)).astype(np.uint8),
            grasp_pixel=centre_cell(c.states[move.start][b], c.side_length),
            place_pixel=centre_cell(c.states[move.finish][b], c.side_length),
        )


class _ImageView:
    """Inputs and targets from the rendered birds-eye images (224 x 224)."""

    def __init__(self, split: str, configs: Sequence[Configuration], progress: bool) -> None:
        from lgm_lite.bisk.port import PORT_BLOCK_SIZE, render_split
        from lgm_lite.world.geometry import Workspace

        self.configs = configs
        self.workspace = Workspace()
        self.block_pixels = int(round(PORT_BLOCK_SIZE / self.workspace.resolution))
        self.renders = render_split(split, configs=configs, progress=progress)

    def input(self, config: int, state: int) -> np.ndarray:
        from lgm_lite.commands.augment import encode_input

        row = self.renders.row(config, state)
        return encode_input(self.renders.color[row], self.renders.depth[row])

    def _centre(self, move: Move, state: int) -> np.ndarray:
        from lgm_lite.bisk.port import state_poses

        x, y, _ = state_poses(self.configs[move.config], state, self.workspace).positions[move.moved_block]
        pixel = np.array(self.workspace.world_to_pixel(x, y), dtype=np.int64)
        return np.clip(pixel, 0, self.workspace.pixels - 1)

    def _mask(self, move: Move, state: int) -> np.ndarray:
        ids = self.renders.ids[self.renders.row(move.config, state)]
        mask = ids == move.moved_block
        if mask.any():
            return mask
        # hidden under another block: its axis-aligned footprint around its centre
        row, col = self._centre(move, state)
        half = self.block_pixels // 2
        mask = np.zeros_like(mask)
        mask[max(row - half, 0) : row + half, max(col - half, 0) : col + half] = True
        return mask

    def targets(self, move: Move) -> MoveTargets:
        before = self.renders.ids[self.renders.row(move.config, move.start)]
        after = self.renders.ids[self.renders.row(move.config, move.finish)]
        return MoveTargets(
            grasp_mask=self._mask(move, move.start),
            place_mask=self._mask(move, move.finish),
            grasp_state=(before.astype(np.int16) + 1).astype(np.uint8),
            place_state=(after.astype(np.int16) + 1).astype(np.uint8),
            grasp_pixel=self._centre(move, move.start),
            place_pixel=self._centre(move, move.finish),
        )


class BiskDataset:
    """The samples of one split: ``len(dataset)``, ``dataset[i]`` (a dict), :meth:`stacked` for training."""

    def __init__(
        self,
        split: str,
        input: str,
        configs: Sequence[Configuration],
        moves: Sequence[Move],
        counts: MoveCounts,
        progress: bool = True,
    ) -> None:
        self.split, self.input_kind, self.configs = split, input, list(configs)
        self.moves = list(moves)
        self.counts = counts
        self.examples: list[Example] = examples_of(self.moves)
        self._move_row = {id(m): k for k, m in enumerate(self.moves)}
        self.view = _StateView(self.configs) if input == "state" else _ImageView(split, self.configs, progress)
        self._targets: dict[int, MoveTargets] = {}

    @property
    def block_pixels(self) -> int:
        """A block's side in pixels at the input's resolution (4 for the grid, 14 for the image)."""
        return int(self.view.block_pixels)

    @property
    def side(self) -> int:
        """The input's (and the targets') side in pixels."""
        return GRID_SIZE if self.input_kind == "state" else int(self.view.workspace.pixels)

    def __len__(self) -> int:
        return len(self.examples)

    def __repr__(self) -> str:
        return f"BiskDataset({self.split!r}, input={self.input_kind!r}, {len(self.moves)} moves, {len(self)} samples)"

    def move_targets(self, row: int) -> MoveTargets:
        """The targets of move ``row`` (computed once)."""
        if row not in self._targets:
            self._targets[row] = self.view.targets(self.moves[row])
        return self._targets[row]

    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample {index} of {len(self)}; expected 0 <= index < {len(self)}")
        example = self.examples[index]
        move = example.move
        t = self.move_targets(self._move_row[id(move)])
        return {
            "command": example.command,
            "input": torch.from_numpy(self.view.input(move.config, move.start)),
            "grasp_mask": torch.from_numpy(t.grasp_mask.astype(np.float32)),
            "place_mask": torch.from_numpy(t.place_mask.astype(np.float32)),
            "grasp_state": torch.from_numpy(t.grasp_state.astype(np.int64)),
            "place_state": torch.from_numpy(t.place_state.astype(np.int64)),
            "grasp_pixel": torch.from_numpy(t.grasp_pixel.astype(np.int64)),
            "place_pixel": torch.from_numpy(t.place_pixel.astype(np.int64)),
            "block_pixels": self.block_pixels,
            "moved_block": int(move.moved_block),
        }

    def stacked(self, input_side: int | None = None) -> dict:
        """The whole split as stacked tensors, each state and each move stored once.

        * ``input`` (U, C, H, W) float32: the distinct states before a move,
          average-pooled to ``input_side`` when given (e.g. 112 for an image model);
        * ``input_index`` (N,) and ``move_index`` (N,) int64: each sample's rows in
          ``input`` and in the per-move arrays;
        * per move (M, ...): ``grasp_mask``, ``place_mask`` (uint8 {0, 1}),
          ``grasp_state``, ``place_state`` (uint8 classes), ``grasp_pixel``,
          ``place_pixel`` (int64, at the targets' side), ``moved_block`` (int64);
        * ``command`` (N strings) and ``block_pixels`` (int, at the targets' side).

        Sample ``i`` is ``input[input_index[i]]`` with the targets of row
        ``move_index[i]``; :func:`gather` builds a batch of samples from these.
        """
        import torch.nn.functional as F

        state_rows: dict[tuple[int, int], int] = {}
        for m in self.moves:
            state_rows.setdefault((m.config, m.start), len(state_rows))
        inputs = [torch.from_numpy(self.view.input(*key)) for key in state_rows]
        x = torch.stack(inputs) if inputs else torch.zeros((0, 1, self.side, self.side))
        if input_side is not None and input_side != self.side and len(x):
            if self.side % input_side:
                raise BiskError(f"input_side={input_side}; expected a divisor of {self.side}")
            x = F.avg_pool2d(x, self.side // input_side)
        targets = [self.move_targets(k) for k in range(len(self.moves))]

        def stack(name: str, dtype) -> torch.Tensor:
            if not targets:
                return torch.zeros((0,), dtype=torch.int64)
            return torch.from_numpy(np.stack([getattr(t, name) for t in targets]).astype(dtype))

        return {
            "input": x.contiguous(),
            "input_index": torch.tensor(
                [state_rows[(e.move.config, e.move.start)] for e in self.examples], dtype=torch.int64
            ),
            "move_index": torch.tensor([self._move_row[id(e.move)] for e in self.examples], dtype=torch.int64),
            "grasp_mask": stack("grasp_mask", np.uint8),
            "place_mask": stack("place_mask", np.uint8),
            "grasp_state": stack("grasp_state", np.uint8),
            "place_state": stack("place_state", np.uint8),
            "grasp_pixel": stack("grasp_pixel", np.int64),
            "place_pixel": stack("place_pixel", np.int64),
            "moved_block": torch.tensor([m.moved_block for m in self.moves], dtype=torch.int64),
            "command": [e.command for e in self.examples],
            "block_pixels": self.block_pixels,
        }


PER_MOVE = ("grasp_mask", "place_mask", "grasp_state", "place_state", "grasp_pixel", "place_pixel", "moved_block")


def gather(stacked: dict, indices: Sequence[int] | torch.Tensor) -> dict:
    """A batch of samples from :meth:`BiskDataset.stacked`: masks float32, state maps int64, as in ``dataset[i]``."""
    index = torch.as_tensor(indices, dtype=torch.int64)
    moves = stacked["move_index"][index]
    batch = {
        "input": stacked["input"][stacked["input_index"][index]],
        "command": [stacked["command"][i] for i in index.tolist()],
        "block_pixels": stacked["block_pixels"],
    }
    for name in PER_MOVE:
        value = stacked[name][moves]
        batch[name] = value.float() if name.endswith("_mask") else value.long()
    return batch


FEASIBLE_SUBSETS = ("paper", "lgm", "paper-convention", "paper-support", "paper-train")
"""What ``load_bisk(..., feasible=...)`` accepts besides True and False: a calibration of the filter
(:data:`lgm_lite.bisk.feasibility.CALIBRATIONS`), or ``paper-train``, the authors' own train subset
(:mod:`lgm_lite.bisk.calibration`), which exists for the train split only."""


def feasible_moves(split: str, configs: Sequence[Configuration], moves: Sequence[Move], progress: bool,
                   calibration: str | None = None) -> list[Move]:  # fmt: skip
    """The moves whose states before and after both pass the filter (:mod:`~lgm_lite.bisk.feasibility`) with
    ``calibration`` (default: :data:`~lgm_lite.bisk.feasibility.DEFAULT_CALIBRATION`)."""
    from lgm_lite.bisk.feasibility import DEFAULT_CALIBRATION, move_verdicts, state_verdicts

    verdicts = state_verdicts(split, configs, progress=progress, calibration=calibration or DEFAULT_CALIBRATION)
    return [v.move for v in move_verdicts(moves, verdicts) if v.feasible]


def feasible_subset(feasible: bool | str) -> str | None:
    """``feasible`` as a subset name (None for all usable moves); a one-line :class:`BiskError` for a bad value."""
    from lgm_lite.bisk.feasibility import DEFAULT_CALIBRATION

    if feasible is False or feasible is None:
        return None
    if feasible is True:
        return DEFAULT_CALIBRATION
    if isinstance(feasible, str) and feasible in FEASIBLE_SUBSETS:
        return feasible
    raise BiskError(f"feasible={feasible!r}; expected True, False or one of {', '.join(FEASIBLE_SUBSETS)}")


def select_moves(split: str, configs: Sequence[Configuration], moves: Sequence[Move], subset: str | None,
                 directory: str | os.PathLike | None = None, progress: bool = True,
                 complete: bool = True) -> list[Move]:  # fmt: skip
    """The usable moves of ``subset``: all (None), a calibration's feasible ones, or the authors' train subset
    (its file checked against ``configs`` when they are the ``complete`` split)."""
    if subset is None:
        return list(moves)
    if subset == "paper-train":
        from lgm_lite.bisk.calibration import paper_train_moves

        if split != "train":
            raise BiskError(f"feasible='paper-train' with split {split!r}: the authors' subset is here for train "
                            "only; expected split 'train', or feasible='paper' for dev and test")  # fmt: skip
        return paper_train_moves(moves, directory, configs if complete else None)
    return feasible_moves(split, configs, moves, progress, subset)


def load_bisk(
    split: str,
    input: str = "state",
    feasible: bool | str = False,
    directory: str | os.PathLike | None = None,
    configs: int | None = None,
    progress: bool = True,
) -> BiskDataset:
    """The samples of ``split`` (``train``, ``dev`` or ``test``) with ``input`` ``"state"`` or ``"image"``.

    ``feasible`` keeps only the physically feasible moves (simulated once per
    configuration and cached): True for the filter's default calibration
    (``paper-support``, fitted on train against the authors' subset:
    :data:`lgm_lite.bisk.subsets.DEFAULT_FEASIBLE_SET`), ``"paper"``,
    ``"lgm"``, ``"paper-convention"`` or ``"paper-support"`` for a calibration by name (App. C.2), or
    ``"paper-train"`` for the authors' own train subset (train only; the file named by
    :func:`lgm_lite.bisk.calibration.paper_subset_path`). ``directory`` is where the data is (default:
    ``LGM_BISK_DIR`` or the cache, see :func:`lgm_lite.bisk.loader.bisk_dir`);
    ``configs`` keeps the first that many configurations (the quick run level
    uses a few). Image renders are made once and cached.
    """
    check_split(split)
    if input not in INPUTS:
        raise BiskError(f"input {input!r} is unknown; expected one of {', '.join(INPUTS)}")
    subset = feasible_subset(feasible)
    if configs is not None and (not isinstance(configs, int) or isinstance(configs, bool) or configs < 1):
        raise BiskError(f"configs={configs!r}; expected a positive number of configurations or None")
    loaded = load_split(split, directory)[:configs]
    moves, counts = usable_moves(loaded)
    moves = select_moves(split, loaded, moves, subset, directory, progress, complete=configs is None)
    return BiskDataset(split, input, loaded, moves, counts, progress=progress)
