"""The static support margin of :mod:`lgm_lite.bisk.support` on hand-made states, and the ``paper-support`` check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lgm_lite.bisk.feasibility import CALIBRATIONS, PAPER_SUPPORT_MARGIN, check_state, judge, tolerances
from lgm_lite.bisk.port import PORT_BLOCK_SIZE
from lgm_lite.bisk.support import (
    NOT_STACKED,
    UNSUPPORTED,
    clip_convex,
    convex_hull,
    inside_margin,
    load_shares,
    polygon_area,
    polygon_centroid,
    support_figures,
)

SIDE = 0.028
FLAT = (0.0, 0.0, 0.0, 1.0)


def state(*centres: tuple[float, float, float], turns: tuple[float, ...] | None = None) -> tuple[np.ndarray, ...]:
    """Blocks at ``centres`` given in sides (z: the centre's height; 0.5 is on the table), turned about z by
    ``turns`` degrees."""
    positions = np.array(centres, float) * SIDE
    turns = turns or (0.0,) * len(centres)
    quats = np.array([(0.0, 0.0, math.sin(math.radians(t) / 2), math.cos(math.radians(t) / 2)) for t in turns])
    return positions, quats


def margin(*centres, turns=None) -> tuple[float, int]:
    return support_figures(*state(*centres, turns=turns), SIDE)


def test_polygon_helpers():
    square = convex_hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [1, 0]]))
    assert len(square) == 4 and polygon_area(square) == pytest.approx(1.0)
    shifted = square + np.array([0.5, 0.25])
    assert polygon_area(clip_convex(square, shifted)) == pytest.approx(0.375)
    assert len(clip_convex(square, square + 2.0)) == 0
    assert inside_margin(np.array([0.5, 0.5]), square) == pytest.approx(0.5)
    assert inside_margin(np.array([1.25, 0.5]), square) == pytest.approx(-0.25)
    assert inside_margin(np.array([0.0, 0.0]), square[:2]) == -math.inf
    triangle = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    assert polygon_centroid(triangle) == pytest.approx([1.0, 1.0])
    crowded = convex_hull(np.array([[0, 0], [2, 0], [2, 1], [1.9, 1], [0, 1]], float))
    assert polygon_centroid(crowded) == pytest.approx([1.0, 0.5])


def test_a_load_on_two_supports_splits_by_the_lever_rule():
    patch = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
    left, right = patch, patch + np.array([1.0, 0.0])
    shares = load_shares(2.0, np.array([0.25, 0.3]), [left, right])
    assert [w for w, _ in shares] == pytest.approx([1.5, 0.5])
    assert shares[0][1] == pytest.approx([0, 0]) and shares[1][1] == pytest.approx([1, 0])
    assert [w for w, _ in load_shares(2.0, np.array([1.5, 0.0]), [left, right])] == pytest.approx([0.0, 2.0])
    three = load_shares(3.0, np.array([0.5, 0.0]), [left, right, left + 2.0])
    assert [w for w, _ in three] == pytest.approx([1.0, 1.0, 1.0])


def test_a_state_on_the_table_has_nothing_stacked():
    assert margin((0, 0, 0.5), (1, 0, 0.5), (3, 2, 0.5)) == (NOT_STACKED, 0)


def test_an_aligned_tower_stands_with_half_a_side_to_spare():
    assert margin((0, 0, 0.5), (0, 0, 1.5), (0, 0, 2.5)) == (0.5, 2)


@pytest.mark.parametrize(("offset", "expected"), [(0.3, 0.2), (0.45, 0.05), (0.6, -0.1)])
def test_an_offset_block_stands_by_how_far_its_centre_is_from_the_edge(offset, expected):
    value, contacts = margin((0, 0, 0.5), (offset, 0, 1.5))
    assert value == pytest.approx(expected, abs=1e-4)
    assert contacts == 1


def test_the_load_above_counts_not_only_the_block_itself():
    """B sits 0.3 side off A, C another 0.3 off B: C alone stands 0.2 inside B, but B's load (B and C, acting at
    0.45) stands only 0.05 inside A."""
    value, contacts = margin((0, 0, 0.5), (0.3, 0, 1.5), (0.6, 0, 2.5))
    assert value == pytest.approx(0.05, abs=1e-4) and contacts == 2


def test_a_bridge_over_two_blocks_stands_on_the_hull_of_both_patches():
    """C spans A and B, each under one half of it: neither patch alone holds its centre, their hull does."""
    value, contacts = margin((0, 0, 0.5), (1, 0, 0.5), (0.5, 0, 1.5))
    assert value == pytest.approx(0.5, abs=1e-4) and contacts == 2


def test_turned_blocks_stand_on_the_turned_faces():
    """Centred, a 45° turn leaves half a side to every edge of the octagon. A square block 0.4 side off a base
    turned 45° stands inside the base's diamond by (sqrt(2)/2 - 0.4) / sqrt(2); unturned, the base would give 0.1."""
    value, _ = margin((0, 0, 0.5), (0, 0, 1.5), turns=(0.0, 45.0))
    assert value == pytest.approx(0.5, abs=1e-4)
    value, _ = margin((0, 0, 0.5), (0.4, 0, 1.5), turns=(45.0, 0.0))
    assert value == pytest.approx(0.5 - 0.4 / math.sqrt(2), abs=1e-4)


def test_a_bridge_over_two_towers_passes_its_load_down_by_the_lever_rule():
    """C spans two towers, 0.7 side along from the left one's axis: its patches' centroids are 0.35 and 0.85, so the
    left tower's top block carries 0.3 of C at 0.35 (its load's line at 0.105 / 1.3 off its own axis), the right
    one 0.7 at 0.85; an equal split would have put the left line at 0.175 / 1.5."""
    value, contacts = margin((0, 0, 0.5), (0, 0, 1.5), (1, 0, 0.5), (1, 0, 1.5), (0.7, 0, 2.5))
    assert contacts == 4
    assert value == pytest.approx(0.5 - 0.105 / 1.3, abs=1e-4)


def test_a_block_in_the_air_is_unsupported_and_a_small_gap_is_forgiven():
    assert margin((0, 0, 0.5), (3, 0, 2.5))[0] == UNSUPPORTED
    assert margin((0, 0, 0.72), (1, 0, 0.5)) == (NOT_STACKED, 0)  # drawn a fifth of a side up: on the table
    assert margin((0, 0, 0.5), (0.2, 0, 1.7))[0] == pytest.approx(0.3, abs=1e-4)


def test_a_gap_of_half_a_side_or_more_is_refused():
    with pytest.raises(ValueError, match=r"support gap=0.5 sides; expected a number in \[0, 0.5\)"):
        support_figures(*state((0, 0, 0.5)), SIDE, gap=0.5)


def test_the_support_figures_are_deterministic_and_do_not_depend_on_the_block_order():
    centres = [(0, 0, 0.5), (0.3, 0, 1.5), (0.6, 0, 2.5), (2, 1, 0.5)]
    first = margin(*centres)
    assert first == margin(*centres) == margin(*centres[::-1])


def test_paper_support_removes_a_load_near_its_edge_and_the_others_keep_it():
    figures = {"penetration": 0.0, "drift": 0.0, "drop": 0.0, "rotation": 0.0, "motion": 0.0, "stacked": 1,
               "support": PAPER_SUPPORT_MARGIN / 2, "contacts": 1}  # fmt: skip
    assert judge(figures, {"support": 3}, CALIBRATIONS["paper-support"]).reason == "overhangs"
    assert judge(figures, {"support": 3}, CALIBRATIONS["paper-support"]).block == 3
    for name in ("lgm", "paper", "paper-convention"):
        assert judge(figures, {}, CALIBRATIONS[name]).reason == "feasible"
    figures["support"] = PAPER_SUPPORT_MARGIN  # at the limit: kept, by judge and by the grid's vectorised check
    assert judge(figures, {}, CALIBRATIONS["paper-support"]).reason == "feasible"
    from lgm_lite.bisk.calibration import _passing, _state_table
    from lgm_lite.bisk.feasibility import StateVerdict

    at_limit = StateVerdict("feasible", 0.0, 0.0, 0.0, 0.0, -1, 0.0, 1, False, PAPER_SUPPORT_MARGIN)
    below = StateVerdict("feasible", 0.0, 0.0, 0.0, 0.0, -1, 0.0, 1, False, PAPER_SUPPORT_MARGIN - 1e-4)
    table = _state_table([[at_limit, below, at_limit, at_limit]])  # the last, a final state, is left out
    assert _passing(table, CALIBRATIONS["paper-support"]).tolist() == [True, False, True, False]
    assert tolerances("paper-support")["support_margin_sides"] == PAPER_SUPPORT_MARGIN
    assert tolerances("paper")["support_margin_sides"] is None


def test_the_filter_records_the_support_of_each_state_and_paper_support_judges_it():
    """Through the PyBullet world: a block 0.47 side off the one under it settles (our physics holds it), so
    ``paper-convention`` keeps the state; its support margin, 0.03 side, is under ``paper-support``'s limit."""
    from lgm_lite.world.scene import BlockWorld

    positions, orientations = state((0, 0, 0.5), (0.47, 0, 1.5))
    positions = positions / SIDE * PORT_BLOCK_SIZE + np.array([0.5, 0.0, 0.0])
    with BlockWorld(seed=0, num_blocks=1) as world:
        kept = check_state(world, positions, orientations, ["a", "b"], "paper-convention")
        cut = check_state(world, positions, orientations, ["a", "b"], "paper-support")
    assert kept.reason == "feasible", kept
    assert (cut.reason, cut.block) == ("overhangs", -1), cut
    assert cut.support == pytest.approx(0.03, abs=1e-3) and cut.contacts == 1
