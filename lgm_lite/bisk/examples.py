"""Moves and examples of the Bisk et al. data: one example per (move, instruction) (§4.4, App. C.1).

A *move* is one annotated transition ``states[start] -> states[finish]``. The
masker assumes one block is grasped and placed per step (§3), so, as in App.
C.1, a move in which more than one block changes position is skipped (the
paper: 4.82% of the examples). A block *changes position* when its centre
moves by more than :data:`MOVE_TOLERANCE` of a block side: the published
states jitter by a few thousandths of a unit between frames, far less than
any deliberate move. Moves in which no block changes position (a rotation
only) are skipped too, since they have no place target. Both are counted.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from lgm_lite.bisk.loader import Configuration

MOVE_TOLERANCE = 0.05
"""A block changes position when its centre moves more than this fraction of a side (0.05 x 0.1524 units)."""


@dataclass(frozen=True)
class Move:
    """One annotated move: ``states[start]`` of configuration ``config`` becomes ``states[finish]``.

    ``moved`` lists every block that changed position; the move is usable when there is exactly one.
    """

    split: str
    filename: str
    config: int
    note: int
    start: int
    finish: int
    moved: tuple[int, ...]
    instructions: tuple[str, ...]

    @property
    def moved_block(self) -> int | None:
        """The one block that moved, or None when none or several did."""
        return self.moved[0] if len(self.moved) == 1 else None

    @property
    def key(self) -> tuple[str, int, int]:
        """``(filename, start, finish)``: how the filter's output names a move."""
        return (self.filename, self.start, self.finish)


@dataclass(frozen=True)
class Example:
    """One training example: a usable move and one of its instructions."""

    move: Move
    instruction_index: int

    @property
    def command(self) -> str:
        return self.move.instructions[self.instruction_index]


@dataclass
class MoveCounts:
    """What :func:`usable_moves` kept and skipped, in moves and in utterances (instructions)."""

    moves: int = 0
    utterances: int = 0
    kept_moves: int = 0
    kept_utterances: int = 0
    several_moves: int = 0
    several_utterances: int = 0
    none_moves: int = 0
    none_utterances: int = 0
    skipped: list[tuple[str, int, int, tuple[int, ...]]] = field(default_factory=list)

    def add(self, move: Move) -> None:
        n = len(move.instructions)
        self.moves += 1
        self.utterances += n
        if len(move.moved) == 1:
            self.kept_moves += 1
            self.kept_utterances += n
            return
        if move.moved:
            self.several_moves += 1
            self.several_utterances += n
        else:
            self.none_moves += 1
            self.none_utterances += n
        self.skipped.append((*move.key, move.moved))

    def summary(self) -> dict:
        """JSON-able counts and fractions (the skipped moves themselves left out)."""
        out = {k: v for k, v in vars(self).items() if k != "skipped"}
        out["several_fraction_of_utterances"] = round(self.several_utterances / max(self.utterances, 1), 4)
        out["skipped_fraction_of_utterances"] = round(1 - self.kept_utterances / max(self.utterances, 1), 4)
        return out


def moved_blocks(before: np.ndarray, after: np.ndarray, side: float, tolerance: float = MOVE_TOLERANCE) -> tuple:
    """The blocks whose centres moved by more than ``tolerance`` sides between two ``(blocks, 3)`` states."""
    distance = np.linalg.norm(np.asarray(after, float) - np.asarray(before, float), axis=1)
    return tuple(int(i) for i in np.flatnonzero(distance > tolerance * side))


def moves_of(config: Configuration, index: int) -> list[Move]:
    """Every annotated move of one configuration (``index`` is its position in its split)."""
    return [
        Move(
            split=config.split,
            filename=config.filename,
            config=index,
            note=k,
            start=note.start,
            finish=note.finish,
            moved=moved_blocks(config.states[note.start], config.states[note.finish], config.side_length),
            instructions=note.instructions,
        )
        for k, note in enumerate(config.notes)
    ]


def all_moves(configs: Sequence[Configuration]) -> list[Move]:
    """Every move of a split, usable or not, in file order."""
    return [move for i, config in enumerate(configs) for move in moves_of(config, i)]


def usable_moves(configs: Sequence[Configuration]) -> tuple[list[Move], MoveCounts]:
    """The moves of exactly one block (App. C.1), and the counts of what was kept and skipped."""
    counts = MoveCounts()
    kept = []
    for move in all_moves(configs):
        counts.add(move)
        if move.moved_block is not None:
            kept.append(move)
    return kept, counts


def examples_of(moves: Iterable[Move]) -> list[Example]:
    """One example per (move, instruction), in order."""
    return [Example(move, k) for move in moves for k in range(len(move.instructions))]
