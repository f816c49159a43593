"""Notebook 07's exercise checks (lgm_lite/exercises/bisk.py): a right answer passes, plausible wrong ones fail,
an unanswered one is "not answered yet".

The checks draw their cases from configurations of the Bisk data. Without the data (it is never committed)
they run here on a small made-up configuration with the same structure: stacked and partly hidden blocks,
a move, and turns of 45° and 0.5°; with it, the test marked ``bisk_data`` runs them on the real dev split.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lgm_lite.bisk.feasibility import rotation_between
from lgm_lite.bisk.grid import footprint, state_grid
from lgm_lite.bisk.grid import move_masks as library_masks
from lgm_lite.bisk.loader import Configuration, Note
from lgm_lite.exercises import bisk as check

SIDE = 0.1524


def _turn(degrees: float) -> list[float]:
    """A quaternion (x, y, z, w) turning ``degrees`` about the board's vertical (y)."""
    half = math.radians(degrees) / 2
    return [0.0, math.sin(half), 0.0, math.cos(half)]


def made_up_configuration() -> Configuration:
    """Three blocks over three states: block 2 half on top of block 1, block 1 moved away from under it
    (so its grasp mask is partly hidden), block 0 turned by 45° and then by 0.5°."""
    state0 = [[0.0, 0.08, 0.5], [0.3, 0.08, 0.0], [0.35, 0.23, 0.05]]
    state1 = [[0.0, 0.08, 0.5], [-0.5, 0.08, -0.5], [0.35, 0.23, 0.05]]
    state2 = [[0.2, 0.08, 0.5], [-0.5, 0.08, -0.5], [0.35, 0.23, 0.05]]
    still = _turn(0.0)
    rotations = [[still, still, still], [_turn(45.0), still, still], [_turn(45.5), still, still]]
    notes = (Note(0, 1, ("move the bmw block to the lower left",)), Note(1, 2, ("slide adidas right",)))
    return Configuration("dev", "made_up", 0, SIDE, np.array([state0, state1, state2], float),
                         np.array(rotations, float), notes)  # fmt: skip


CONFIGS = [made_up_configuration()]


def unanswered(*args):
    raise NotImplementedError


def test_the_made_up_configuration_has_what_the_checks_look_for():
    config = CONFIGS[0]
    grid = state_grid(config.states[0], SIDE)
    assert (grid == 2).sum() == 16 and (grid == 1).sum() < 16  # block 2 lies on block 1 and hides part of it
    grasp, _ = library_masks(config.states[0], config.states[1], 1, SIDE)
    assert (grasp != footprint(config.states[0][1], SIDE)).any()


def test_rasterise_accepts_state_grid():
    assert check.rasterise(state_grid, CONFIGS)


def test_rasterise_rejects_a_flipped_grid_and_one_where_the_last_block_wins(capsys):
    assert not check.rasterise(lambda p, s: state_grid(p, s)[::-1], CONFIGS)
    assert "upside down" in capsys.readouterr().out

    def by_id(positions, side):  # paints in id order: a lower block with a larger id wins
        grid = np.full((64, 64), -1)
        for block, position in reversed(list(enumerate(positions))):
            grid[footprint(position, side)] = block
        return grid

    assert not check.rasterise(by_id, CONFIGS)
    assert "topmost wins" in capsys.readouterr().out
    assert not check.rasterise(lambda p, s: np.zeros((32, 32)), CONFIGS)
    assert not check.rasterise(unanswered, CONFIGS)
    assert "not answered yet" in capsys.readouterr().out


def test_move_masks_accepts_the_library_and_rejects_swapped_or_unhidden_masks(capsys):
    assert check.move_masks(library_masks, CONFIGS)
    assert not check.move_masks(lambda b, a, k, s: library_masks(b, a, k, s)[::-1], CONFIGS)
    assert "swapped" in capsys.readouterr().out
    assert not check.move_masks(lambda b, a, k, s: (footprint(b[k], s), footprint(a[k], s)), CONFIGS)
    assert "too many" in capsys.readouterr().out
    assert not check.move_masks(lambda b, a, k, s: np.zeros((64, 64), bool), CONFIGS)
    assert not check.move_masks(unanswered, CONFIGS)


def test_rotation_degrees_accepts_the_library_and_rejects_a_signed_or_half_angle(capsys):
    assert check.rotation_degrees(rotation_between, CONFIGS)
    signed = lambda q0, q1: math.degrees(2 * math.acos(max(-1.0, min(1.0, float(np.dot(q0, q1))))))  # noqa: E731
    assert not check.rotation_degrees(signed, CONFIGS)
    assert "absolute value" in capsys.readouterr().out
    half = lambda q0, q1: math.degrees(math.acos(min(1.0, abs(float(np.dot(q0, q1))))))  # noqa: E731
    assert not check.rotation_degrees(half, CONFIGS)
    assert "twice" in capsys.readouterr().out
    assert not check.rotation_degrees(unanswered, CONFIGS)


def test_an_empty_split_is_refused_in_one_line(capsys):
    assert not check.rasterise(state_grid, [])
    assert "expected the Bisk split" in capsys.readouterr().out


@pytest.mark.bisk_data
def test_the_checks_on_the_real_dev_split():
    from lgm_lite.bisk.loader import load_split

    dev = load_split("dev")
    assert check.rasterise(state_grid, dev) and check.move_masks(library_masks, dev)
    assert check.rotation_degrees(rotation_between, dev)
    assert not check.rasterise(lambda p, s: state_grid(p, s).T, dev)
