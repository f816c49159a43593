"""The checkers of notebook 04's exercises: a right answer passes, plausible wrong ones fail, an open one fails."""

from __future__ import annotations

import numpy as np

from lgm_lite.exercises import masker as check


def open_answer(*args):
    raise NotImplementedError


# -- 4.1 IES ----------------------------------------------------------------------------------------------------
def right_ies(scores, reference):
    rows, cols = np.nonzero(scores == scores.max())
    return float(np.hypot(rows.mean() - reference[0], cols.mean() - reference[1]) * 0.002 / 0.05)


def ies_in_pixels(scores, reference):
    return right_ies(scores, reference) * 25


def first_argmax(scores, reference):
    row, col = np.unravel_index(int(np.argmax(scores)), scores.shape)
    return float(np.hypot(row - reference[0], col - reference[1]) * 0.002 / 0.05)


def test_ies_right(capsys):
    assert check.ies(right_ies)
    assert "✓" in capsys.readouterr().out


def test_ies_in_pixels_is_caught(capsys):
    assert not check.ies(ies_in_pixels)
    assert "block lengths" in capsys.readouterr().out


def test_ies_first_tied_pixel_is_caught(capsys):
    assert not check.ies(first_argmax)
    assert "centroid" in capsys.readouterr().out


def test_ies_open(capsys):
    assert not check.ies(open_answer)
    assert "not answered yet" in capsys.readouterr().out


# -- 4.2 block accuracy -------------------------------------------------------------------------------------------
def right_block_accuracy(grasp, ids, named):
    hits = []
    for g, i, t in zip(grasp, ids, named):
        masked = np.where(i >= 0, g, -np.inf)
        hits.append(i.flat[int(np.argmax(masked))] == t)
    return float(np.mean(hits))


def argmax_anywhere(grasp, ids, named):
    return float(np.mean([i.flat[int(np.argmax(g))] == t for g, i, t in zip(grasp, ids, named)]))


def test_block_accuracy_right(capsys):
    assert check.block_accuracy(right_block_accuracy)
    assert "✓" in capsys.readouterr().out


def test_block_accuracy_argmax_over_the_table_is_caught(capsys):
    assert not check.block_accuracy(argmax_anywhere)
    assert "only over block" in capsys.readouterr().out


def test_block_accuracy_percentage_is_caught(capsys):
    assert not check.block_accuracy(lambda *a: 100 * right_block_accuracy(*a))
    assert "percentage" in capsys.readouterr().out


def test_block_accuracy_open(capsys):
    assert not check.block_accuracy(open_answer)
    assert "not answered yet" in capsys.readouterr().out


# -- 4.3 patch tokens -----------------------------------------------------------------------------------------------
def test_patch_tokens_right(capsys):
    assert check.patch_tokens(lambda n, k, c: ((n // k) ** 2, c * k * k))
    assert "✓" in capsys.readouterr().out


def test_patch_tokens_one_row_is_caught(capsys):
    assert not check.patch_tokens(lambda n, k, c: (n // k, c * k * k))
    assert "one row" in capsys.readouterr().out


def test_patch_tokens_channels_forgotten_is_caught(capsys):
    assert not check.patch_tokens(lambda n, k, c: ((n // k) ** 2, k * k))
    assert "channels" in capsys.readouterr().out


def test_patch_tokens_open(capsys):
    assert not check.patch_tokens(open_answer)
    assert "not answered yet" in capsys.readouterr().out
