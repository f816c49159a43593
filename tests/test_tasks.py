"""Task checks (stacks, rows, progress, topples) on hand-made block states, no simulation."""

from __future__ import annotations

import math

import pybullet as p
import pytest

from lgm_lite.world import BLOCK_SIZE, BlockState, tasks

HALF = BLOCK_SIZE / 2
UPRIGHT = (0.0, 0.0, 0.0, 1.0)
NAMES = ["red", "blue", "green", "yellow", "brown", "orange", "gray", "purple"]
X0, Y0 = 0.40, 0.0


def block(color: str, x: float, y: float, z: float = HALF, quat=UPRIGHT) -> BlockState:
    return BlockState(color, (x, y, z), tuple(quat))


def yawed(yaw: float) -> tuple[float, ...]:
    return tuple(p.getQuaternionFromEuler([0.0, 0.0, yaw]))


def tilted(angle: float, yaw: float = 0.0) -> tuple[float, ...]:
    return tuple(p.getQuaternionFromEuler([angle, 0.0, yaw]))


def tower(n: int, x: float = X0, y: float = Y0, colors=NAMES) -> list[BlockState]:
    return [block(colors[k], x, y, HALF + k * BLOCK_SIZE) for k in range(n)]


def line(n: int, spacing: float = 0.06, heading: float = 0.0, x: float = X0, y: float = Y0, colors=NAMES):
    ux, uy = math.cos(heading), math.sin(heading)
    return [block(colors[k], x + ux * spacing * k, y + uy * spacing * k, quat=yawed(heading)) for k in range(n)]


# A cube lying on one edge, its faces at 45 degrees to the table: centre half a diagonal up.
TOPPLED_Z = HALF * math.sqrt(2)
TOPPLED = tilted(math.pi / 4)


def test_pybullet_math_works_without_a_connection():
    assert not p.isConnected(10_000)
    q = p.getQuaternionFromEuler([math.pi / 4, 0.0, 0.0])
    assert q == pytest.approx((math.sin(math.pi / 8), 0.0, 0.0, math.cos(math.pi / 8)))


# -- stacks --------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_stack_height_of_a_straight_tower(n):
    states = tower(n)
    assert tasks.stack_height(states) == n
    assert tasks.stacks(states)[0] == list(range(n))
    assert tasks.progress("stack", states) == n


def test_stack_height_is_zero_for_no_blocks():
    assert tasks.stack_height([]) == 0
    assert tasks.stacks([]) == []
    assert tasks.stack_colors([]) == []


def test_stack_height_is_zero_when_every_block_has_fallen_or_toppled():
    states = [
        block("red", 0.9, 0.0, -0.575),  # on the floor
        block("blue", 0.5, -0.4, -0.575),
        block("green", 0.5, 0.1, TOPPLED_Z, TOPPLED),  # leaning on an edge
        block("yellow", 0.4, 0.1, HALF, tilted(math.pi / 2 + 0.6)),  # rolled, then tipped 34 degrees off a face
    ]
    assert tasks.stack_height(states) == 0
    assert tasks.stack_colors(states) == []


def test_stack_height_ignores_the_yaw_of_each_block():
    states = [block(c, X0, Y0, HALF + k * BLOCK_SIZE, yawed(0.3 * k)) for k, c in enumerate(NAMES[:3])]
    assert tasks.stack_height(states) == 3


def test_stack_colors_run_bottom_to_top_whatever_the_index_order():
    bottom, middle, top = block("gray", X0, Y0), block("red", X0, Y0, 0.075), block("blue", X0, Y0, 0.125)
    states = [top, bottom, middle]
    assert tasks.stack_colors(states) == ["gray", "red", "blue"]
    assert tasks.stacks(states)[0] == [1, 2, 0]


def test_tallest_stack_wins():
    states = tower(2, x=0.35, colors=["red", "blue"]) + tower(3, x=0.55, colors=["green", "yellow", "brown"])
    assert tasks.stack_height(states) == 3
    assert tasks.stack_colors(states) == ["green", "yellow", "brown"]
    assert sorted(len(s) for s in tasks.stacks(states)) == [2, 3]


def test_small_offset_on_top_still_counts():
    states = [block("red", X0, Y0), block("blue", X0 + 0.02, Y0 + 0.01, 0.075)]
    assert tasks.stack_height(states) == 2


@pytest.mark.parametrize("offset", [(0.031, 0.0), (0.0, -0.035), (0.025, 0.025), (0.05, 0.0)])
def test_top_block_offset_more_than_0_6_block_does_not_count(offset):
    states = tower(2) + [block("green", X0 + offset[0], Y0 + offset[1], HALF + 2 * BLOCK_SIZE)]
    assert tasks.stack_height(states) == 2
    assert tasks.stack_colors(states) == ["red", "blue"]


def test_offset_middle_block_breaks_the_stack_above_it():
    states = [
        block("red", X0, Y0),
        block("blue", X0 + 0.04, Y0, 0.075),  # off its base
        block("green", X0 + 0.04, Y0, 0.125),  # squarely on the off-centre block
    ]
    assert tasks.stack_height(states) == 1


def test_block_floating_above_a_stack_does_not_count():
    states = tower(2) + [block("green", X0, Y0, 0.25)]
    assert tasks.stack_height(states) == 2


def test_toppled_block_on_top_does_not_count():
    # leaning at 45 degrees on the top of a 2-stack (centre half a diagonal above its face)
    states = tower(2) + [block("green", X0, Y0, 2 * BLOCK_SIZE + TOPPLED_Z, TOPPLED)]
    assert tasks.stack_height(states) == 2
    # even at exactly the right height, a 45-degree tilt is not resting on the block below
    states = tower(2) + [block("green", X0, Y0, HALF + 2 * BLOCK_SIZE, TOPPLED)]
    assert tasks.stack_height(states) == 2


def test_toppled_block_is_not_on_the_table_and_cannot_carry_a_stack():
    for z in (TOPPLED_Z, HALF):
        states = [block("red", X0, Y0, z, TOPPLED), block("blue", X0, Y0, z + BLOCK_SIZE)]
        assert tasks.stack_height(states) == 0
        assert tasks.stacks(states) == []
        assert tasks.row_length(states) == 0


def test_block_rolled_onto_another_face_is_upright():
    states = [block("red", X0, Y0, HALF, tilted(math.pi / 2, yaw=0.2)), block("blue", X0, Y0, 0.075, tilted(-math.pi))]
    assert tasks.stack_height(states) == 2


def test_slightly_tilted_block_still_counts():
    states = [block("red", X0, Y0, HALF, tilted(math.radians(5))), block("blue", X0, Y0, 0.075)]
    assert tasks.stack_height(states) == 2


# -- rows ----------------------------------------------------------------------------------


def test_four_aligned_blocks_six_cm_apart_make_a_row_of_four():
    states = line(4)
    assert tasks.row_length(states) == 4
    assert tasks.rows(states)[0] in ([0, 1, 2, 3], [3, 2, 1, 0])
    assert tasks.progress("row", states) == 4


@pytest.mark.parametrize("heading", [math.pi / 2, math.pi / 4, -math.pi / 4, 0.3, 2.5])
def test_rows_along_any_heading_count(heading):
    states = line(4, heading=heading)
    assert tasks.row_length(states) == 4


def test_row_order_does_not_depend_on_block_indices():
    row = line(4)
    states = [row[2], row[0], row[3], row[1]]
    assert tasks.row_length(states) == 4
    assert tasks.row_colors(states) in (["red", "blue", "green", "yellow"], ["yellow", "green", "blue", "red"])


def test_a_ten_cm_gap_breaks_the_row():
    states = line(2, x=X0) + line(2, x=X0 + 0.16, colors=["green", "yellow"])
    assert tasks.row_length(states) == 2
    assert all(len(r) <= 2 for r in tasks.rows(states))


def test_eight_cm_spacing_still_makes_a_row():
    assert tasks.row_length(line(3, spacing=0.079)) == 3


def test_overlapping_blocks_do_not_form_a_row():
    states = line(2, spacing=0.03)
    assert tasks.row_length(states) == 1


def test_lone_blocks_are_rows_of_one_and_no_blocks_no_row():
    assert tasks.row_length([block("red", X0, Y0)]) == 1
    assert tasks.row_length([]) == 0
    assert tasks.row_colors([]) == []


def test_stacked_and_toppled_blocks_are_not_in_rows():
    states = line(3)
    states += [block("yellow", X0 + 0.18, Y0, TOPPLED_Z, TOPPLED)]  # toppled in line with the row
    states += [block("brown", X0 + 0.06, Y0, 0.075)]  # on top of the middle block
    assert tasks.row_length(states) == 3
    assert tasks.row_colors(states) in (["red", "blue", "green"], ["green", "blue", "red"])


def test_row_colors_follow_the_row():
    states = line(4, colors=["purple", "gray", "orange", "red"])
    assert tasks.row_colors(states) in (["purple", "gray", "orange", "red"], ["red", "orange", "gray", "purple"])


def test_longest_row_wins():
    states = line(2, y=-0.15, colors=["red", "blue"]) + line(3, y=0.15, colors=["green", "yellow", "brown"])
    assert tasks.row_length(states) == 3
    assert tasks.row_colors(states) in (["green", "yellow", "brown"], ["brown", "yellow", "green"])


def test_middle_block_three_cm_off_the_line_is_not_in_the_row():
    # A straight row of four with its second block pushed 3 cm sideways: what is left in
    # line is the last two blocks (the first is 12 cm from the third).
    states = line(4)
    states[1] = block("blue", X0 + 0.06, Y0 + 0.03)
    assert tasks.row_length(states) == 2
    for row in tasks.rows(states):
        if len(row) >= 3:
            pytest.fail(f"row {[states[i].color for i in row]} includes the block 3 cm off the line")


def test_end_block_three_cm_off_the_line_is_not_in_the_row():
    # Three blocks on a line and a fourth continuing it 6 cm on but 3 cm (0.6 block) to the side.
    states = line(3) + [block("yellow", X0 + 0.18, Y0 + 0.03)]
    assert tasks.row_length(states) == 3
    assert tasks.row_colors(states) in (["red", "blue", "green"], ["green", "blue", "red"])


def test_block_well_off_the_line_is_left_out():
    # the third block sits 6 cm to the side: it cannot belong to a row of three with the others
    states = line(2) + [block("green", X0 + 0.12, Y0 + 0.06)]
    assert tasks.row_length(states) == 2


# -- progress and topples ------------------------------------------------------------------


def test_progress_dispatches_on_the_task():
    stack, row = tower(3), line(4)
    assert tasks.progress("stack", stack) == 3
    assert tasks.progress("row", stack) == 1
    assert tasks.progress("row", row) == 4
    assert tasks.progress("stack", row) == 1


@pytest.mark.parametrize("task", ["tower", "", "Stack", None])
def test_progress_rejects_an_unknown_task(task):
    with pytest.raises(ValueError, match="unknown task") as info:
        tasks.progress(task, tower(2))
    assert repr(task) in str(info.value)


@pytest.mark.parametrize(
    ("previous", "current", "reversed_"),
    [(2, 1, True), (3, 0, True), (1, 1, False), (1, 2, False), (0, 0, False)],
)
def test_progress_reversed_means_progress_fell(previous, current, reversed_):
    assert tasks.progress_reversed(previous, current) is reversed_


@pytest.mark.parametrize(
    ("previous", "current", "action", "toppled"),
    [
        (3, 2, "grasp", False),  # took the top block off
        (3, 3, "grasp", False),
        (3, 1, "grasp", True),  # two levels gone in one grasp
        (4, 0, "grasp", True),
        (3, 3, "place", False),
        (3, 4, "place", False),
        (3, 2, "place", True),  # a place may never lower the stack
        (1, 0, "place", True),
        (1, 0, "grasp", False),
    ],
)
def test_stack_toppled_allows_one_level_for_a_grasp_and_none_for_a_place(previous, current, action, toppled):
    assert tasks.stack_toppled(previous, current, action) is toppled


def test_off_table_lists_blocks_below_the_table_top():
    states = [block("red", X0, Y0), block("blue", 0.9, 0.0, -0.575), block("green", X0, 0.1, TOPPLED_Z, TOPPLED)]
    states += [block("yellow", 0.5, -0.4, -0.2)]
    assert tasks.off_table(states) == [1, 3]
    assert tasks.off_table(tower(3)) == []
