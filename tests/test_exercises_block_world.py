"""Notebook 01's exercise checkers (lgm_lite.exercises.block_world): a right answer passes, plausible wrong
answers fail, and an unanswered one (still raising NotImplementedError) is "not answered yet", never True."""

from __future__ import annotations

import numpy as np

from lgm_lite.exercises import block_world as check
from lgm_lite.world.geometry import BLOCK_SIZE


def unanswered(*args):
    raise NotImplementedError


# -- 1.1 pixel -> table --------------------------------------------------------------------------
def right_pixel_to_table(row, col):
    return 0.276 + (col + 0.5) * 0.002, 0.224 - (row + 0.5) * 0.002


def test_pixel_to_table_accepts_the_pixel_centre(capsys):
    assert check.pixel_to_table(right_pixel_to_table)
    assert "✓" in capsys.readouterr().out


def test_pixel_to_table_rejects_the_corner_a_flipped_y_and_swapped_axes(capsys):
    corner = lambda row, col: (0.276 + col * 0.002, 0.224 - row * 0.002)  # noqa: E731
    flipped = lambda row, col: (0.276 + (col + 0.5) * 0.002, -0.224 + (row + 0.5) * 0.002)  # noqa: E731
    swapped = lambda row, col: right_pixel_to_table(col, row)  # noqa: E731
    for wrong, why in ((corner, "corner"), (flipped, "upside down"), (swapped, "swapped")):
        assert not check.pixel_to_table(wrong)
        assert why in capsys.readouterr().out


def test_pixel_to_table_unanswered_or_failing_is_false(capsys):
    assert not check.pixel_to_table(unanswered)
    assert "not answered yet" in capsys.readouterr().out
    assert not check.pixel_to_table(lambda row, col: 1 / 0)
    assert "ZeroDivisionError" in capsys.readouterr().out


# -- 1.2 stack height from the heightmap ---------------------------------------------------------
def test_the_cases_are_stacks_of_one_to_four_blocks():
    assert [height for _, height in check.stack_cases()] == [1, 2, 3, 4]


def test_stack_height_accepts_rounding(capsys):
    assert check.stack_height(lambda depth: int(round(float(np.max(depth)) / BLOCK_SIZE)))
    assert "✓" in capsys.readouterr().out


def test_stack_height_rejects_cutting_off_and_counting_blocks(capsys):
    assert not check.stack_height(lambda depth: int(np.max(depth) // BLOCK_SIZE))  # heights fall a hair short
    assert "round" in capsys.readouterr().out
    assert not check.stack_height(lambda depth: 1)
    assert not check.stack_height(lambda depth: float(np.max(depth)) / BLOCK_SIZE)  # not a whole number


def test_stack_height_unanswered_is_false(capsys):
    assert not check.stack_height(unanswered)
    assert "not answered yet" in capsys.readouterr().out
