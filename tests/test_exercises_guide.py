"""The checkers of notebook 05's exercises: a right answer passes, plausible wrong ones fail, an open one fails."""

from __future__ import annotations

import numpy as np

from lgm_lite.exercises import guide as check
from lgm_lite.guide.binary_masks import erode


def open_answer(*args):
    raise NotImplementedError


# -- 5.1 masked_q ---------------------------------------------------------------------------------------------
def right_masked_q(q, mask):
    return np.where(np.asarray(mask, dtype=bool)[None], q, -np.inf)


def zero_outside(q, mask):  # the literal product M * Q
    return q * np.asarray(mask, dtype=float)[None]


def first_rotation_only(q, mask):
    return np.where(mask, q[0], -np.inf)


def test_masked_q_right(capsys):
    assert check.masked_q(right_masked_q)
    assert "✓" in capsys.readouterr().out


def test_masked_q_zero_outside_is_caught(capsys):
    assert not check.masked_q(zero_outside)
    out = capsys.readouterr().out
    assert "✗" in out and "-inf" in out and "outside M" in out


def test_masked_q_one_rotation_is_caught(capsys):
    assert not check.masked_q(first_rotation_only)
    assert "every rotation" in capsys.readouterr().out


def test_masked_q_open(capsys):
    assert not check.masked_q(open_answer)
    assert "not answered yet" in capsys.readouterr().out


# -- 5.2 inner_face ---------------------------------------------------------------------------------------------
def right_inner_face(mask, pixels):
    out = np.asarray(mask, dtype=bool)
    for _ in range(pixels):
        padded = np.pad(out, 1)
        out = out & padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    return out


def eight_neighbours(mask, pixels):
    return check._erode8(mask, pixels)


def edge_is_inside(mask, pixels):  # pads with True: a block on the image's edge keeps its edge pixels
    out = np.asarray(mask, dtype=bool)
    for _ in range(pixels):
        padded = np.pad(out, 1, constant_values=True)
        out = out & padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    return out


def test_inner_face_right_and_library_agree(capsys):
    assert check.inner_face(right_inner_face)
    assert check.inner_face(erode)
    assert "✓" in capsys.readouterr().out


def test_inner_face_eight_neighbours_is_caught(capsys):
    assert not check.inner_face(eight_neighbours)
    assert "8 neighbours" in capsys.readouterr().out


def test_inner_face_edge_is_caught(capsys):
    assert not check.inner_face(edge_is_inside)
    assert "edge" in capsys.readouterr().out


def test_inner_face_open_and_identity(capsys):
    assert not check.inner_face(open_answer)
    assert not check.inner_face(lambda mask, pixels: mask)
    out = capsys.readouterr().out
    assert "not answered yet" in out and "✗" in out
