"""Checks of notebook 07's exercises (the Bisk et al. data, §4.4, App. C): each tries a student's function
against the library's own on real states and moves of the data, and says what is wrong.

* 7.1 :func:`rasterise`: a state's block positions -> the 64 x 64 grid of block ids
  (:func:`lgm_lite.bisk.grid.state_grid`).
* 7.2 :func:`move_masks`: a move's states before and after -> its grasp and place masks
  (:func:`lgm_lite.bisk.grid.move_masks`).
* 7.3 :func:`rotation_degrees`: the angle a block turned between two quaternions, the quantity of the
  filter's *topples* criterion (:func:`lgm_lite.bisk.feasibility.rotation_between`, App. C.2).

Every checker takes the configurations to draw its cases from (notebook 07 passes the dev split it
loaded); without them it loads the dev split itself from ``LGM_BISK_DIR`` or the cache.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from lgm_lite.exercises import close, verdict

CASES = 6
"""Real states or moves each check tries (a seeded sample, plus the hardest case of the split)."""


def _configs(configs: Sequence | None) -> list:
    if configs is not None:
        configs = list(configs)
        if not configs:
            raise ValueError("no configurations given; expected the Bisk split the notebook loaded")
        return configs
    from lgm_lite.bisk.loader import bisk_dir, load_split

    return load_split("dev", bisk_dir(download_missing=False))


def _name(configs: list, ci: int, state: int | str) -> str:
    return f"{configs[ci].filename} state {state}"


def _hidden_cells(config, state: int) -> int:
    """How many footprint cells of ``state`` another block covers (0 when no two blocks overlap in plan)."""
    from lgm_lite.bisk.grid import footprint, state_grid

    positions = config.states[state]
    covered = sum(int(footprint(p, config.side_length).sum()) for p in positions)
    return covered - int((state_grid(positions, config.side_length) >= 0).sum())


def grid_cases(configs: list, count: int = CASES, seed: int = 0) -> list[tuple[int, int]]:
    """``(config, state)`` pairs: the state with the most overlap in plan (topmost wins there), then a seeded
    sample of the others."""
    pairs = [(ci, s) for ci, c in enumerate(configs) for s in range(len(c.states))]
    deepest = max(pairs, key=lambda p: _hidden_cells(configs[p[0]], p[1]))
    rng = np.random.default_rng(seed)
    others = [pairs[i] for i in rng.permutation(len(pairs)) if pairs[i] != deepest][: count - 1]
    return [deepest, *others]


def _why_grid(answer: np.ndarray, reference: np.ndarray, positions: np.ndarray) -> str:
    """What a wrong grid gets wrong, in one sentence."""
    if np.array_equal(answer, reference[::-1]):
        return "your grid is upside down: row 0 is the far edge of the board (largest z); rows grow as z falls"
    if np.array_equal(answer, reference[:, ::-1]):
        return "your grid is mirrored left to right: column 0 is the smallest x; columns grow with x"
    if np.array_equal(answer, reference.T):
        return "your rows and columns are swapped: columns follow x, rows follow z"
    wrong = np.argwhere(answer != reference)
    r, c = (int(v) for v in wrong[0])
    got, want = int(answer[r, c]), int(reference[r, c])
    text = f"{len(wrong)} of {reference.size} cells differ, e.g. cell ({r}, {c}): you gave {got}, expected {want}"
    if 0 <= got < len(positions) and 0 <= want < len(positions):
        text += (f" (block {want} is higher, y = {positions[want][1]:.3f} against {positions[got][1]:.3f}: "
                 "where blocks overlap in plan the topmost wins)")  # fmt: skip
    elif want == -1:
        text += " (-1: no block there)"
    return text


def _try_rasterise(answer: Callable, configs: list) -> tuple[bool, str]:
    from lgm_lite.bisk.grid import GRID_SIZE, state_grid

    cases = grid_cases(configs)
    for ci, s in cases:
        config = configs[ci]
        positions = np.array(config.states[s], copy=True)
        got = np.asarray(answer(positions, config.side_length))
        want = state_grid(config.states[s], config.side_length)
        if got.shape != want.shape:
            return False, (f"for {_name(configs, ci, s)} you returned shape {got.shape}; "
                           f"expected ({GRID_SIZE}, {GRID_SIZE})")  # fmt: skip
        if not np.array_equal(got.astype(np.int64), want.astype(np.int64)):
            return False, f"for {_name(configs, ci, s)}: {_why_grid(got.astype(np.int64), want, config.states[s])}"
    deepest = _hidden_cells(configs[cases[0][0]], cases[0][1])
    return True, (f"your grid matches state_grid on {len(cases)} real states, among them "
                  f"{_name(configs, *cases[0])}, where other blocks hide {deepest} footprint cells.")  # fmt: skip


def rasterise(answer: Callable[[np.ndarray, float], np.ndarray], configs: Sequence | None = None) -> bool:
    """Exercise 7.1: ``answer(positions, side_length)`` -> the (64, 64) grid of block ids, -1 where empty."""
    return verdict("7.1", lambda: _try_rasterise(answer, _configs(configs)))


def mask_cases(configs: list, count: int = CASES, seed: int = 0) -> list:
    """Usable moves: those whose moved block another block partly hides (before or after), then a seeded sample."""
    from lgm_lite.bisk.examples import usable_moves
    from lgm_lite.bisk.grid import footprint, move_masks

    moves, _ = usable_moves(configs)
    if not moves:
        raise ValueError("these configurations have no move of one block; expected a split of the Bisk data")

    def hidden(m) -> bool:
        c = configs[m.config]
        grasp, place = move_masks(c.states[m.start], c.states[m.finish], m.moved_block, c.side_length)
        return bool((grasp != footprint(c.states[m.start][m.moved_block], c.side_length)).any()
                    or (place != footprint(c.states[m.finish][m.moved_block], c.side_length)).any())  # fmt: skip

    hard = [m for m in moves if hidden(m)][:2]
    rng = np.random.default_rng(seed)
    sample = [moves[i] for i in rng.permutation(len(moves)) if moves[i] not in hard]
    return [*hard, *sample][:count]


def _why_masks(got: tuple[np.ndarray, np.ndarray], want: tuple[np.ndarray, np.ndarray]) -> str:
    if np.array_equal(got[0], want[1]) and np.array_equal(got[1], want[0]):
        return "grasp and place are swapped: grasp is where the block was before the move, place where it is after"
    for kind, g, w in (("grasp", got[0], want[0]), ("place", got[1], want[1])):
        if not np.array_equal(g, w):
            extra, missing = int((g & ~w).sum()), int((w & ~g).sum())
            text = f"your {kind} mask has {extra} cell(s) too many and misses {missing}"
            if extra and w.sum() < 16:
                text += (" (another block lies on top of the moved one there: the mask is the cells where the "
                         "grid shows the block)")  # fmt: skip
            return text
    return "the masks differ"


def _try_move_masks(answer: Callable, configs: list) -> tuple[bool, str]:
    from lgm_lite.bisk.grid import GRID_SIZE
    from lgm_lite.bisk.grid import move_masks as reference

    cases = mask_cases(configs)
    for m in cases:
        c = configs[m.config]
        before, after = np.array(c.states[m.start], copy=True), np.array(c.states[m.finish], copy=True)
        out = answer(before, after, m.moved_block, c.side_length)
        if not isinstance(out, tuple | list) or len(out) != 2:
            return False, f"you returned {type(out).__name__}; expected a pair (grasp mask, place mask)"
        got = tuple(np.asarray(x) for x in out)
        want = reference(c.states[m.start], c.states[m.finish], m.moved_block, c.side_length)
        name = f"{m.filename} move {m.start} -> {m.finish} (block {m.moved_block})"
        if any(g.shape != (GRID_SIZE, GRID_SIZE) for g in got):
            return False, (f"for {name} your masks have shapes {[g.shape for g in got]}; "
                           f"expected ({GRID_SIZE}, {GRID_SIZE})")  # fmt: skip
        got = tuple(g.astype(bool) for g in got)
        if not all(np.array_equal(g, w) for g, w in zip(got, want)):
            return False, f"for {name}: {_why_masks(got, want)}"
    return True, (f"your grasp and place masks match move_masks on {len(cases)} real moves, "
                  "among them one whose block another block partly hides.")  # fmt: skip


def move_masks(answer: Callable[[np.ndarray, np.ndarray, int, float], tuple[np.ndarray, np.ndarray]],
               configs: Sequence | None = None) -> bool:  # fmt: skip
    """Exercise 7.2: ``answer(before, after, block, side_length)`` -> (grasp mask, place mask), (64, 64) bool."""
    return verdict("7.2", lambda: _try_move_masks(answer, _configs(configs)))


def rotation_cases(configs: list, count: int = CASES) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(name, q0, q1)``: blocks of the data turned between two frames (the largest turns first), one that
    only jitters, and one turn with its second quaternion negated (``q`` and ``-q`` are the same rotation)."""
    from lgm_lite.bisk.feasibility import rotation_between

    pairs = []
    for ci, c in enumerate(configs):
        for s in range(len(c.states) - 1):
            for b in range(c.num_blocks):
                q0, q1 = c.rotations[s, b], c.rotations[s + 1, b]
                pairs.append((rotation_between(q0, q1), f"{_name(configs, ci, f'{s} -> {s + 1}')}, block {b}", q0, q1))
    pairs.sort(key=lambda p: -p[0])
    turned = [p for p in pairs if p[0] > 1.0]
    if not turned:
        raise ValueError("no block of these configurations turns between frames; expected the Bisk data")
    jitter = next((p for p in pairs if 0.0 < p[0] <= 1.0), pairs[-1])
    picked = [*turned[: count - 2], jitter]
    negated = (picked[0][0], picked[0][1] + " (second quaternion negated)", picked[0][2], -np.asarray(picked[0][3]))
    return [(name, np.asarray(q0, float), np.asarray(q1, float)) for _, name, q0, q1 in [*picked, negated]]


def _try_rotation(answer: Callable, configs: list) -> tuple[bool, str]:
    from lgm_lite.bisk.feasibility import TOPPLE_DEGREES, rotation_between

    cases = rotation_cases(configs)
    for name, q0, q1 in cases:
        got = float(answer(q0.copy(), q1.copy()))
        want = rotation_between(q0, q1)
        if not close(got, want, 1e-3):
            hint = ""
            if close(got, 360 - want, 1e-3):
                hint = " (q and -q are the same rotation: take the absolute value of the dot product)"
            elif close(got, want / 2, 1e-3):
                hint = " (the angle of a rotation is twice the arccos of the quaternions' dot product)"
            elif close(got, np.radians(want), 1e-3):
                hint = " (that is radians; the filter's threshold is in degrees)"
            return False, f"for {name} you gave {got:.2f}°, expected {want:.2f}°{hint}"
    toppled = sum(rotation_between(q0, q1) > TOPPLE_DEGREES for _, q0, q1 in cases)
    return True, (f"your angles match rotation_between on {len(cases)} real turns; {toppled} of them exceed the "
                  f"filter's {TOPPLE_DEGREES:g}°: a turn that large while settling makes a state topple.")  # fmt: skip


def rotation_degrees(answer: Callable[[np.ndarray, np.ndarray], float], configs: Sequence | None = None) -> bool:
    """Exercise 7.3: ``answer(q0, q1)`` -> degrees of the rotation from quaternion ``q0`` to ``q1`` (x, y, z, w)."""
    return verdict("7.3", lambda: _try_rotation(answer, _configs(configs)))
