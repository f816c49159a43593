"""Checkers for the exercises of notebook 05 (guided manipulation, §5.1, App. B.1).

* 5.1 :func:`masked_q`: Q' = M ⊙ Q over every rotation, with -inf outside M, against
  :func:`lgm_lite.guide.fusion.masked_q`, on Q maps that are negative (so a 0 outside M would win the argmax).
* 5.2 :func:`inner_face`: the inner part of a block's top face, the binary erosion by ``pixels`` 4-neighbour
  steps that block selection applies, against :func:`lgm_lite.guide.binary_masks.erode`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lgm_lite.exercises import verdict
from lgm_lite.guide.binary_masks import BLOCK_MARGIN, erode
from lgm_lite.guide.fusion import masked_q as library_masked_q


# -- 5.1 ----------------------------------------------------------------------------------------------------
def _q_cases(seed: int = 5) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(what, q (R, n, n), mask (n, n)) cases: Q all negative, Q of both signs, a one-cell M."""
    rng = np.random.default_rng(seed)
    cases = []
    q = -rng.uniform(0.1, 2.0, size=(8, 56, 56))
    mask = np.zeros((56, 56), dtype=bool)
    mask[20:26, 30:36] = True
    cases.append(("8 rotations of negative Q, M a 6 x 6 block", q, mask))
    q = rng.normal(size=(4, 12, 12))
    q[:, 0, 0] = 5.0  # the best cell of every rotation lies outside M
    mask = rng.random((12, 12)) < 0.3
    mask[0, 0] = False
    cases.append(("4 rotations of Q of both signs, the best cell outside M", q, mask))
    q = -rng.uniform(1.0, 3.0, size=(2, 6, 6))
    mask = np.zeros((6, 6), dtype=bool)
    mask[4, 1] = True
    cases.append(("2 rotations, M a single cell", q, mask))
    return cases


def _try_masked_q(answer: Callable) -> tuple[bool, str]:
    for what, q, mask in _q_cases():
        got = np.asarray(answer(q.copy(), mask.copy()), dtype=float)
        want = library_masked_q(q, mask)
        if got.shape != want.shape:
            return False, (f"for {what} you returned shape {got.shape}; expected {want.shape}: M (n, n) applies "
                           "to every rotation of Q (R, n, n)")  # fmt: skip
        inside = np.broadcast_to(mask[None], q.shape)
        if not np.allclose(got[inside], q[inside]):
            return False, f"for {what}, inside M your Q' differs from Q; inside M, Q' = Q"
        if not np.all(got[~inside] == -np.inf):
            outside = got[~inside]
            value = outside[outside != -np.inf][0]
            k, r, c = np.unravel_index(int(np.argmax(got)), got.shape)
            where = "outside" if not mask[r, c] else "inside"
            return False, (f"for {what}, outside M you have {value + 0.0:g} where Q' should be -inf; your argmax is "
                           f"(rotation {k}, row {r}, col {c}), {where} M: with Q < 0 a 0 outside M beats "
                           "every allowed action")  # fmt: skip
        k, r, c = np.unravel_index(int(np.argmax(got)), got.shape)
        if not mask[r, c]:
            return False, f"for {what} your argmax (row {r}, col {c}) is outside M"
    return True, "Q' keeps Q inside M and -inf outside, so the argmax never leaves M, even when every Q < 0."


def masked_q(answer: Callable) -> bool:
    """Exercise 5.1: ``answer(q, mask)`` computes Q' = M ⊙ Q as :func:`lgm_lite.guide.fusion.masked_q` does."""
    return verdict("5.1", lambda: _try_masked_q(answer))


# -- 5.2 ----------------------------------------------------------------------------------------------------
def _square(size: int, centre: tuple[float, float], side: float, angle: float) -> np.ndarray:
    """A filled square (a block's top face seen from above) rotated by ``angle`` radians."""
    rows, cols = np.mgrid[0:size, 0:size]
    y, x = rows + 0.5 - centre[0], cols + 0.5 - centre[1]
    u = x * np.cos(angle) + y * np.sin(angle)
    v = -x * np.sin(angle) + y * np.cos(angle)
    return (np.abs(u) <= side / 2) & (np.abs(v) <= side / 2)


def _face_cases(seed: int = 52) -> list[tuple[str, np.ndarray, int]]:
    rng = np.random.default_rng(seed)
    cases = []
    for k in range(3):
        centre = (float(rng.uniform(40, 80)), float(rng.uniform(40, 80)))
        angle = float(rng.uniform(0, np.pi / 2))
        face = _square(120, centre, 25.0, angle)
        cases.append((f"a block face turned {np.degrees(angle):.0f} deg", face, BLOCK_MARGIN if k else 3))
    corner = _square(60, (5.0, 5.0), 25.0, 0.3)  # cut off by the image's edge
    cases.append(("a block at the image's corner", corner, 4))
    cases.append(("a block face, 0 pixels", _square(60, (30.0, 30.0), 25.0, 0.5), 0))
    cases.append(("a block face thinner than twice the margin", _square(60, (30.0, 30.0), 12.0, 0.0), BLOCK_MARGIN))
    return cases


def _erode8(mask: np.ndarray, pixels: int) -> np.ndarray:
    """Erosion by 8-neighbour steps (diagonals too), a likely slip."""
    out = np.asarray(mask, dtype=bool)
    for _ in range(pixels):
        padded = np.pad(out, 1)
        inner = np.ones_like(out)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                inner &= padded[1 + dr : 1 + dr + out.shape[0], 1 + dc : 1 + dc + out.shape[1]]
        out = inner
    return out


def _near_edge(extra: np.ndarray, pixels: int) -> bool:
    """Whether every pixel of ``extra`` lies within ``pixels`` of the image's border."""
    rows, cols = np.nonzero(extra)
    h, w = extra.shape
    reach = np.minimum.reduce([rows, cols, h - 1 - rows, w - 1 - cols])
    return bool((reach < pixels).all())


def _try_inner_face(answer: Callable) -> tuple[bool, str]:
    for what, face, pixels in _face_cases():
        got = np.asarray(answer(face.copy(), pixels))
        want = erode(face, pixels)
        if got.shape != want.shape:
            return False, f"for {what} you returned shape {got.shape}; expected the mask's {want.shape}"
        got = got.astype(bool)
        if np.array_equal(got, want):
            continue
        hint = ""
        if np.array_equal(got, _erode8(face, pixels)):
            hint = ": you step to the 8 neighbours (diagonals too); one step here is the 4 neighbours"
        elif (got & ~face).any():
            hint = ": you keep pixels outside the block"
        elif pixels and np.array_equal(got, face):
            hint = ": you returned the face unchanged"
        elif (got & ~want).any() and _near_edge(got & ~want, pixels):
            hint = ": a pixel on the image's edge counts as next to the outside"
        else:
            hint = f": every pixel within {pixels} 4-neighbour steps of the outside goes"
        return False, (f"for {what} and {pixels} pixels you keep {int(got.sum())} pixels; the inner face has "
                       f"{int(want.sum())} of the block's {int(face.sum())}{hint}")  # fmt: skip
    return True, (f"your erosion matches the library's: {BLOCK_MARGIN} steps keep the face 1.6 cm in from "
                  "its edges; a face too thin for that is emptied (the fusion then keeps the whole block).")


def inner_face(answer: Callable) -> bool:
    """Exercise 5.2: ``answer(mask, pixels)`` keeps what lies ``pixels`` 4-neighbour steps inside ``mask``."""
    return verdict("5.2", lambda: _try_inner_face(answer))
