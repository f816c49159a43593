"""Guided manipulation (§5.1, App. B.1-B.3): the fusion, the trial rules, the CLI's errors, the widgets."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lgm_lite.guide.commands import GuideError, check_in_scene, goal_commands, parse_guide_command
from lgm_lite.guide.fusion import (
    ROW_PLACE_MARGIN,
    argmax_patch,
    erode,
    fuse,
    language_mask,
    masked_q,
    roomy_row_place,
    row_room,
    select_block,
    threshold_mask,
    to_action_grid,
)
from lgm_lite.guide.trials import Standing, row_built, row_success, stack_reversal, stack_standing
from lgm_lite.spotq.segments import segment_blocks
from lgm_lite.world.scene import BlockState
from tests.cli_helpers import run_main

RED, BLUE, TABLE = (205, 35, 35), (35, 83, 202), (196, 191, 181)
ANGLES = np.arange(8) * np.pi / 8


def scene(*squares):
    """A hand-made 224 x 224 observation: (row0, col0, size, rgb, height) squares on the table."""
    color = np.zeros((224, 224, 3), dtype=np.uint8) + np.array(TABLE, dtype=np.uint8)
    depth = np.zeros((224, 224), dtype=np.float32)
    for r, c, size, rgb, height in squares:
        color[r : r + size, c : c + size] = rgb
        depth[r : r + size, c : c + size] = height
    return color, depth


# -- fusion (App. B.1) --------------------------------------------------------------------------------
def test_segments_split_touching_blocks_of_different_colours_and_join_one_face():
    color, depth = scene((40, 40, 25, RED, 0.05), (40, 65, 25, BLUE, 0.05), (150, 150, 25, RED, 0.05))
    seg = segment_blocks(color, depth)
    assert seg.max() == 2 and (seg == -1).sum() == 224 * 224 - 3 * 625
    assert len(np.unique(seg[40:65, 40:65])) == 1 and seg[50, 50] != seg[50, 70] != seg[160, 160]


def test_a_blurred_edge_is_a_fringe_of_its_block_and_a_lone_speck_no_block():
    from lgm_lite.world.domain import _blur

    color, depth = scene((40, 40, 25, RED, 0.05), (40, 65, 25, BLUE, 0.05), (150, 150, 25, RED, 0.05))
    blurred = np.clip(_blur(color.astype(np.float32), 0.7) + 0.5, 0, 255).astype(np.uint8)  # the shifted camera's
    seg = segment_blocks(blurred, depth)
    assert seg.max() == 2 and (seg >= 0).sum() == 3 * 625  # the blended bands joined their blocks
    assert len(np.unique(seg[40:65, 40:65])) == 1 and seg[50, 50] != seg[50, 70] != seg[160, 160]
    depth[100, 100] = 0.05  # a pixel of range noise alone on the table
    assert segment_blocks(blurred, depth)[100, 100] == -1
    # a sliver of the block under a stack is a block's side lower: not a fringe, still its own segment
    color, depth = scene((100, 100, 25, BLUE, 0.15), (125, 100, 2, RED, 0.10))
    seg = segment_blocks(color, depth)
    assert seg.max() == 1 and seg[125, 105] != seg[110, 110]


def test_block_selection_keeps_the_whole_block_under_the_argmax_patch():
    color, depth = scene((40, 40, 25, RED, 0.05), (40, 65, 25, BLUE, 0.05))
    seg = segment_blocks(color, depth)
    allowed = depth > 0.02
    mask = np.zeros((224, 224))
    mask[32:48, 48:80] = 0.9  # a patch row straddling both blocks ...
    mask[48:64, 64:80] = 0.8  # ... and the blue block's patches below it
    chosen = select_block(mask, seg, allowed)
    assert chosen == seg[50, 70]  # blue collects the most mask over its pixels
    m = language_mask(mask, color, depth, "grasp", "stack")
    assert m.sum() == 9 * 9 and m[48:57, 73:82].all()  # the blue block's middle: 8 px in from each edge


def test_a_sliver_under_the_patch_does_not_beat_the_block_on_top():
    # a stack: its top face (blue) and a six-pixel sliver of the red block below peeking out
    color, depth = scene((100, 100, 25, BLUE, 0.15), (125, 100, 2, RED, 0.10))
    seg = segment_blocks(color, depth)
    mask = np.zeros((224, 224))
    mask[112:128, 96:112] = 0.95
    mask[96:112, 96:128] = 0.7
    assert select_block(mask, seg, depth > 0.02) == seg[110, 110]


def test_argmax_on_empty_table_falls_back_to_the_best_block():
    color, depth = scene((40, 40, 25, RED, 0.05), (150, 150, 25, BLUE, 0.05))
    mask = np.full((224, 224), 0.1)
    mask[0:16, 200:216] = 0.99  # empty table
    mask[150:175, 150:175] = 0.4
    m = language_mask(mask, color, depth, "grasp", "stack")
    assert m[160, 160] and not m[50, 50]


def test_the_robot_in_view_is_no_block_and_a_blob_on_it_means_the_block_with_most_mask():
    from lgm_lite.spotq.masks import ROBOT_HEIGHT

    # the gripper (dark, tall) at the top edge, a brown-ish block touching it, and the gray block far off
    color, depth = scene((0, 100, 30, (62, 64, 68), ROBOT_HEIGHT + 0.05), (30, 100, 25, RED, 0.05),
                         (150, 40, 25, BLUE, 0.05))  # fmt: skip
    seg = segment_blocks(color, depth)
    assert seg[10, 110] == -1 and seg.max() == 1  # two blocks; the gripper is not one
    mask = np.zeros((224, 224))
    mask[0:30, 96:134] = 0.8  # the model's blob on the gripper ...
    mask[30:34, 96:134] = 0.4  # ... spilling over the touching block's edge
    mask[150:175, 40:65] = 0.3  # and most of what lies on a block, on the far one
    for primitive in ("grasp", "place"):
        m = language_mask(mask, color, depth, primitive, "stack")
        assert m[160, 50] and not m[40, 110] and not m[10, 110]
    assert select_block(mask, seg, depth > 0.02, fallback="peak") == seg[40, 110]  # a row's: nearest to the peak
    with pytest.raises(ValueError, match="fallback 'mean' is unknown"):
        select_block(mask, seg, depth > 0.02, fallback="mean")


def test_grasps_and_stack_places_keep_clear_of_the_block_edge():
    color, depth = scene((100, 100, 25, RED, 0.05))
    mask = np.zeros((224, 224))
    mask[96:128, 96:128] = 0.9
    m = language_mask(mask, color, depth, "place", "stack")
    assert m.any() and m.sum() == 9 * 9 and np.array_equal(m, erode(depth > 0.02, 8))
    small_color, small_depth = scene((100, 100, 12, RED, 0.05))  # too small to erode: the whole block
    assert language_mask(mask, small_color, small_depth, "place", "stack").sum() == 144


def test_row_places_threshold_the_mask_beside_blocks():
    color, depth = scene((100, 100, 25, RED, 0.05))
    mask = np.zeros((224, 224))
    mask[100:125, 135:160] = 0.8  # beside the block, in the 3.5-5 cm band
    mask[100:125, 100:125] = 0.9  # on the block: not an empty location
    m = language_mask(mask, color, depth, "place", "row")
    assert m.any() and not m[100:125, 100:125].any() and m[112, 145]
    edge_color, edge_depth = scene((100, 0, 25, RED, 0.05))
    edge_mask = np.zeros((224, 224))
    edge_mask[95:130, 25:45] = 0.9
    edge_mask[95:130, 0:10] = 0.9
    edge = language_mask(edge_mask, edge_color, edge_depth, "place", "row")
    assert edge.any() and not edge[:, :15].any()  # a block set down there would hang out of view


def test_a_row_place_goes_to_the_inner_part_of_the_thresholded_mask():
    color, depth = scene((100, 100, 25, RED, 0.05))
    mask = np.zeros((224, 224))
    mask[100:125, 135:170] = 0.8  # a footprint-sized prediction beside the block
    m = language_mask(mask, color, depth, "place", "row")
    rows, cols = np.nonzero(m)
    assert m.any() and rows.min() >= 100 + ROW_PLACE_MARGIN and rows.max() < 125 - ROW_PLACE_MARGIN
    thin = np.zeros((224, 224))
    thin[110:114, 135:170] = 0.8  # too thin to erode: the whole thresholded region is kept
    assert language_mask(thin, color, depth, "place", "row")[110:114].any()


def test_an_unsure_row_place_mask_goes_beside_the_block_it_points_at():
    color, depth = scene((40, 40, 25, RED, 0.05), (150, 150, 25, BLUE, 0.05))
    mask = np.full((224, 224), 0.05)
    mask[144:176, 144:176] = 0.3  # below the threshold everywhere, centred on the blue block
    m = language_mask(mask, color, depth, "place", "row")
    rows, cols = np.nonzero(m)
    assert m.any() and rows.min() > 100 and cols.min() > 100  # around blue, none around red
    assert not m[150:175, 150:175].any()
    allowed = ~(depth > 0.02)
    low = np.full((224, 224), 0.2)
    low[0:16, 0:16] = 0.3
    assert threshold_mask(low, allowed).sum() == 256  # nothing above 0.5: the argmax patch
    assert threshold_mask(low, allowed, threshold=0.1).sum() == allowed.sum()


def ring_cells(centre: tuple[float, float], radius_cells: float) -> np.ndarray:
    """Action-grid cells (56 x 56) about ``radius_cells`` from a pixel ``centre``."""
    rr, cc = np.indices((56, 56)) * 4 + 2
    distance = np.hypot(rr - centre[0], cc - centre[1]) / 4
    return np.abs(distance - radius_cells) < 0.75


def test_a_row_is_begun_only_where_it_can_be_finished_in_view():
    # one block 40 px (8 cm) from the right edge: a row of 4 begun towards it cannot fit
    color, depth = scene((100, 172, 25, RED, 0.05))
    segments = segment_blocks(color, depth)
    centre = (112, 184.0)
    cells = ring_cells(centre, 8)  # places 32 px (6.4 cm) from the block, all round it
    kept = row_room(cells, segments, goal_length=4)
    assert kept.any() and (kept <= cells).all()
    assert cells[28, 53] and not kept[28, 53], "straight towards the near edge is dropped"
    towards_edge = np.nonzero(kept)[1] * 4 + 2 - centre[1]
    assert towards_edge.max() < 8, "so is every place with much of a step towards it"
    assert kept[28, 38], "straight away from the edge is kept"
    assert row_room(cells, segments, goal_length=2).sum() == cells.sum(), "a row of 2 fits anywhere"


def test_blocks_already_in_line_count_towards_the_row():
    # two blocks in a row ending 40 px from the right edge: one more block beyond fits there
    color, depth = scene((100, 140, 25, RED, 0.05), (100, 172, 25, BLUE, 0.05))
    segments = segment_blocks(color, depth)
    beyond = np.zeros((56, 56), dtype=bool)
    beyond[28, 54] = True  # pixel (114, 218): centre 34 px beyond the blue block, in line
    assert row_room(beyond, segments, goal_length=3)[28, 54], "the row of 3 ends at this place"
    other_end = np.zeros((56, 56), dtype=bool)
    other_end[28, 29] = True  # pixel (114, 118): 34 px beyond the red block, the row's other end
    kept = row_room(beyond | other_end, segments, goal_length=4)
    assert kept[28, 29] and not kept[28, 54], "a row of 4 has room only towards the far side"
    assert not row_room(beyond, segments, goal_length=5).any(), "a row of 5 has no room beyond blue"


def test_a_row_place_must_continue_the_line_and_find_its_slots_free():
    # a row of two across the middle; one block stands where the row's third slot would be
    color, depth = scene((100, 80, 25, RED, 0.05), (100, 112, 25, BLUE, 0.05), (100, 176, 25, RED, 0.05))
    segments = segment_blocks(color, depth)
    in_line, across, other_end = (np.zeros((56, 56), dtype=bool) for _ in range(3))
    in_line[28, 38] = True  # pixel (114, 154): beyond blue, in line, but the slot after it is taken
    across[20, 31] = True  # pixel (82, 126): next to blue, off the row's line
    other_end[28, 15] = True  # pixel (114, 62): beyond red at the row's other end, free slots after it
    kept = row_room(in_line | across | other_end, segments, goal_length=4)
    assert kept[28, 15] and not kept[28, 38] and not kept[20, 31]


def test_a_confident_row_place_without_room_gives_way_to_the_band_beside_its_block():
    # one block right of centre; the masker is sure of the place to its right, where a row of 4 has no room
    color, depth = scene((100, 130, 25, RED, 0.05))
    segments = segment_blocks(color, depth)
    allowed = ~(depth > 0.02)
    mask = np.full((224, 224), 0.05)
    mask[100:125, 170:185] = 0.9
    m, grid = roomy_row_place(mask, color, depth, allowed, segments, row_goal=4)
    assert m.any() and (to_action_grid(m) <= grid).all()
    assert not m[:, 165:].any() and m[:, :130].any(), "the row turns away from the right, where it can be finished"
    short, _ = roomy_row_place(mask, color, depth, allowed, segments, row_goal=2)
    assert short[:, 170:185].any() and not short[:, :130].any(), "a row of 2 fits: the masker's side stands"
    first = language_mask(mask, color, depth, "place", "row", segments)
    nowhere, nowhere_grid = roomy_row_place(mask, color, depth, allowed, segments, row_goal=9)
    assert (nowhere == first).all() and nowhere_grid.any(), "with no room anywhere, M is left as it was"


def test_q_prime_takes_the_argmax_inside_m_over_every_rotation():
    color, depth = scene((40, 40, 25, RED, 0.05), (150, 150, 25, BLUE, 0.05))
    q = np.zeros((8, 2, 56, 56))
    q[2, 0, 12, 12] = 5.0  # the best grasp overall, on the red block
    q[5, 0, 40, 40] = 1.0  # the best grasp on the blue block, at rotation 5
    mask = np.zeros((224, 224))
    mask[150:175, 150:175] = 1.0
    fused = fuse(q, color, depth, "grasp", "stack", mask, ANGLES)
    a = fused.action
    assert (a.rotation, a.row, a.col) == (5, 40, 40) and a.pixel == (162, 162)
    assert fused.q_fused.shape == (8, 56, 56) and np.isneginf(fused.q_fused[:, 12, 12]).all()
    rl = fuse(q, color, depth, "grasp", "stack", None, ANGLES)  # RL only: all-ones mask
    assert (rl.action.rotation, rl.action.row, rl.action.col) == (2, 12, 12) and rl.method == "rl-only"


def test_q_prime_avoids_cells_chosen_before_in_the_same_scene_unless_m_has_no_other():
    color, depth = scene((40, 40, 25, RED, 0.05), (150, 150, 25, BLUE, 0.05))
    q = np.zeros((8, 2, 56, 56))
    q[2, 0, 12, 12] = 5.0  # the best grasp, on the red block
    q[4, 0, 38, 38] = 1.0  # the best grasp on the blue block
    avoid = np.zeros((56, 56), dtype=bool)
    avoid[10:15, 10:15] = True  # the red block's best cell and its neighbours, chosen before
    rl = fuse(q, color, depth, "grasp", "stack", None, ANGLES, avoid=avoid)
    assert (rl.action.row, rl.action.col) == (38, 38) and rl.grid_mask[38, 38] and not rl.grid_mask[12, 12]
    red = np.zeros((224, 224))
    red[40:65, 40:65] = 1.0
    kept = fuse(q, color, depth, "grasp", "stack", red, ANGLES, avoid=np.ones((56, 56), dtype=bool))
    assert (kept.action.row, kept.action.col) == (12, 12), "an avoid mask that covers all of M is ignored"


def test_negative_q_is_masked_with_minus_infinity_not_zero():
    q = -np.ones((8, 4, 4))
    q[3, 1, 1] = -0.5
    m = np.zeros((4, 4), dtype=bool)
    m[1, 1] = True
    out = masked_q(q, m)
    assert np.unravel_index(np.argmax(out), out.shape) == (3, 1, 1)
    assert np.isneginf(out[:, 0, 0]).all()  # with M * Q the zeros outside M would have won


def test_action_grid_samples_cell_centres():
    mask = np.zeros((224, 224), dtype=bool)
    mask[2, 2] = True
    grid = to_action_grid(mask)
    assert grid.shape == (56, 56) and grid[0, 0] and grid.sum() == 1
    sliver = np.zeros((224, 224), dtype=bool)
    sliver[0, 0:8] = True  # covers no centre: keeps the cells it overlaps
    assert to_action_grid(sliver).sum() == 2
    assert argmax_patch(np.eye(4)).sum() == 4


# -- commands ----------------------------------------------------------------------------------------------
def test_commands_parse_and_name_what_is_wrong():
    assert parse_guide_command("stack the red block on the blue block") == ("stacks", "red", "blue")
    assert parse_guide_command("move the red block next to the blue block") == ("rows", "red", "blue")
    assert parse_guide_command("Stack the red block on the blue block.") == ("stacks", "red", "blue")
    with pytest.raises(GuideError, match="is empty"):
        parse_guide_command("  ")
    with pytest.raises(GuideError, match="'pink' is not a block colour"):
        parse_guide_command("stack the pink block on the blue block")
    with pytest.raises(GuideError, match="cannot tell"):
        parse_guide_command("please build a tower")
    with pytest.raises(GuideError, match="colours present: red, green"):
        check_in_scene("stack the red block on the blue block", ["red", "green"])


def test_goal_commands_follow_the_order():
    assert goal_commands("stacks", ["red", "blue", "green"]) == [
        "stack the blue block on the red block",
        "stack the green block on the blue block",
    ]


# -- trial rules (§5.1, App. B.2) ----------------------------------------------------------------------------
UP = (0.0, 0.0, 0.0, 1.0)


def block(color, x, y, level=0, orientation=UP):
    return BlockState(color, (x, y, 0.025 + 0.05 * level), orientation)


GOAL = ["red", "blue", "green", "yellow"]


def test_stack_standing_counts_the_goal_prefix():
    states = [block("red", 0.5, 0.0), block("blue", 0.5, 0.0, 1), block("green", 0.4, 0.1), block("yellow", 0.6, 0.1)]
    assert stack_standing(states, GOAL) == Standing(2)


def test_a_wrong_block_on_the_stack_or_on_a_needed_block_ends_the_trial():
    wrong_on_stack = [block("red", 0.5, 0.0), block("green", 0.5, 0.0, 1), block("blue", 0.4, 0.1),
                      block("yellow", 0.6, 0.1)]  # fmt: skip
    assert stack_standing(wrong_on_stack, GOAL).failure == "wrong_block"
    needed_covered = [block("red", 0.5, 0.0), block("blue", 0.4, 0.1), block("gray", 0.4, 0.1, 1),
                      block("green", 0.6, 0.1), block("yellow", 0.6, -0.1)]  # fmt: skip
    assert stack_standing(needed_covered, GOAL).failure == "wrong_block"
    harmless = [block("red", 0.5, 0.0), block("gray", 0.4, 0.1), block("purple", 0.4, 0.1, 1),
                block("blue", 0.6, 0.1), block("green", 0.6, -0.1), block("yellow", 0.3, -0.1)]  # fmt: skip
    assert stack_standing(harmless, GOAL) == Standing(1)
    base_moved = [block("blue", 0.5, 0.0), block("red", 0.5, 0.0, 1), block("green", 0.4, 0.1),
                  block("yellow", 0.6, 0.1)]  # fmt: skip
    assert stack_standing(base_moved, GOAL).failure == "base_moved"
    assert stack_standing(base_moved[2:], GOAL, held="red") == Standing(0)
    tilted = [BlockState("red", (0.5, 0.0, 0.03), (0.38, 0.0, 0.0, 0.92)), block("blue", 0.4, 0.1)]
    assert stack_standing(tilted, GOAL).failure == "toppled"


class _Result:
    def __init__(self, success, color):
        self.success, self.color = success, color


class _Step:
    def __init__(self, primitive, success=True, color=None):
        self.primitive, self.result = primitive, _Result(success, color)


def test_stack_reversals_lifting_the_top_may_be_undone_anything_else_topples():
    assert stack_reversal(3, Standing(3), _Step("place"), False, GOAL) is None
    assert stack_reversal(3, Standing(2), _Step("grasp", True, "green"), False, GOAL) is None  # lifted the top
    assert stack_reversal(3, Standing(2), _Step("place", True, "green"), True, GOAL) == "unstacked"
    assert stack_reversal(3, Standing(2), _Step("grasp", True, "gray"), False, GOAL) == "toppled"  # knocked
    assert stack_reversal(3, Standing(1), _Step("place", True, "green"), False, GOAL) == "toppled"
    assert stack_reversal(3, Standing(1), _Step("grasp", True, "blue"), False, GOAL) == "toppled"


def test_rows_read_either_way_and_count_the_built_prefix():
    row = [block(c, 0.4 + 0.062 * i, 0.0) for i, c in enumerate(GOAL)]
    backwards = [block(c, 0.4 + 0.062 * i, 0.0) for i, c in enumerate(reversed(GOAL))]
    assert row_built(row, GOAL) == 4 and row_success(row, GOAL)
    assert row_built(backwards, GOAL) == 4 and row_success(backwards, GOAL)
    swapped = [block(c, 0.4 + 0.062 * i, 0.0) for i, c in enumerate(["blue", "red", "green", "yellow"])]
    assert not row_success(swapped, GOAL) and row_built(swapped, GOAL) == 2
    apart = [block("red", 0.4, 0.0), block("blue", 0.462, 0.0), block("green", 0.3, 0.15), block("yellow", 0.6, 0.2)]
    assert row_built(apart, GOAL) == 2


# -- running it: a quick trial, determinism, the widgets, the CLI ----------------------------------------------
@pytest.fixture(scope="module")
def stack_agent():
    from lgm_lite.guide.agent import GuidedAgent, load_policies
    from lgm_lite.guide.maskers import ReferenceMasks
    from lgm_lite.world.scene import BlockWorld

    world = BlockWorld(seed=1001, num_blocks=8)
    agent = GuidedAgent(world, load_policies(tasks_needed=("stacks",)), ReferenceMasks(world))
    yield agent
    world.close()


def test_a_guided_trial_with_reference_masks_builds_the_stack(stack_agent):
    from lgm_lite.guide.trials import run_guided_trial

    result = run_guided_trial(stack_agent, "stacks", 1001)
    assert result.success and result.failure is None and result.final == result.goal
    assert result.correct_grasps == result.grasps >= 3 and result.actions <= 10


def test_the_same_seed_gives_the_same_trial(stack_agent):
    from lgm_lite.guide.trials import run_guided_trial

    first = run_guided_trial(stack_agent, "stacks", 1002, max_actions=3)
    again = run_guided_trial(stack_agent, "stacks", 1002, max_actions=3)
    assert first == again and first.actions == 3


def test_network_masks_are_probabilities_at_224():
    from lgm_lite.guide.maskers import NetworkMasks
    from lgm_lite.masker.embeddings import Vocabulary
    from lgm_lite.masker.model import Masker
    from lgm_lite.world.scene import BlockWorld

    command = "stack the red block on the blue block"
    masker = Masker("transformer", "learned", Vocabulary.from_commands([command])).eval()
    with BlockWorld(seed=3, colors=["red", "blue"]) as world:
        masks = NetworkMasks(masker)(world.observe(), command)
    for m in (masks.grasp, masks.place):
        assert m.shape == (224, 224) and 0.0 <= m.min() <= m.max() <= 1.0
        assert np.all(m[::16, ::16] == m[1::16, 1::16])  # constant over 2 x 2 at 224 (8 x 8 patches at 112)


def test_widget_callbacks_step_run_and_reset(stack_agent):
    from lgm_lite.guide.widgets import GuidePanel

    stack_agent.world.reset(1001, 8)
    panel = GuidePanel(stack_agent, task="stacks", seed=1001, show_masks=True)
    assert "lgm-panel" in panel.widget()._dom_classes and "lgm-run" in panel.run_button._dom_classes  # the page's hooks
    panel.first.value, panel.second.value = "brown", "red"
    assert panel.command() == "stack the brown block on the red block"
    before = stack_agent.world.snapshot()
    panel.text.value = "stack the pink block on the red block"
    assert panel.step() is None and "'pink' is not a block colour" in panel.message
    assert "cannot carry out" in panel.understood.value  # the line under the text box said so before the step
    panel.text.value = "stack the brown block on the purple block" if "purple" not in stack_agent.world.colors else ""
    if panel.text.value:
        assert panel.step() is None and "colours present" in panel.message
    assert stack_agent.world.snapshot()["poses"] == before["poses"]  # no action was taken
    panel.text.value = ""
    first = panel.step()
    assert first is not None and first.primitive == "grasp" and first.result.color == "brown"
    assert panel.figure is not None and "grasp" in panel.figure.get_suptitle()  # the step's masks
    panel.show_masks = False
    steps = panel.run()
    assert steps[-1].primitive == "place" and steps[-1].placed_on == "red"
    stack_agent.world.reset(1005, 8)  # behind the panel's back: it refreshes its dropdowns and does not act
    before = stack_agent.world.snapshot()
    assert panel.step() is None and panel.message.startswith("the scene changed outside the panel (seed 1005)")
    assert list(panel.first.options) == stack_agent.world.colors and not panel.history
    assert stack_agent.world.snapshot()["poses"] == before["poses"]
    assert panel.step() is not None  # the next press acts
    panel.verb.value = "move"
    panel.reset()
    assert panel.seed == 1002 and len(stack_agent.world.colors) == 4 and not panel.history
    assert list(panel.first.options) == stack_agent.world.colors


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--command", "stack the pink block on the blue block"], "'pink' is not a block colour (expected red, blue"),
        (["--command", ""], "is empty"),
        (["--command", "fly to the moon"], "cannot carry out 'fly to the moon': cannot tell"),
        (["--colors", "red,green", "--command", "stack the red block on the blue block"],
         "not in the scene; expected one of the colours present: red, green"),
        (["--colors", "red,teal", "--command", "stack the red block on the blue block"], "unknown colour 'teal'"),
        (["--task", "stacks", "--trials", "1", "--masker", "/nonexistent/m"], "does not exist"),
        (["--task", "rows", "--trials", "1", "--spotq-row", "/nonexistent/q"], "does not exist"),
    ],
)
def test_guide_cli_bad_input_is_one_line_and_exit_code_2(args, needle, capsys):
    code, _, err = run_main(["guide", *args], capsys)
    assert code == 2 and len(err) == 1 and needle in err[0], err


def test_guide_cli_runs_commands_and_reports_each_action(capsys):
    code, out, _ = run_main(["guide", "--model", "reference", "--seed", "1001", "--json",
                             "--command", "stack the brown block on the red block"], capsys)  # fmt: skip
    assert code == 0
    summary = json.loads(out.strip().splitlines()[-1])
    (report,) = summary["commands"]
    assert report["done"] and report["actions"][0]["primitive"] == "grasp"
    assert report["actions"][-1]["placed_on"] == "red" and report["actions"][-1]["color"] == "brown"


def test_guide_cli_trials_json(tmp_path, capsys):
    results = tmp_path / "t.json"
    code, out, _ = run_main(["guide", "--task", "stacks", "--model", "rl-only", "--trials", "2", "--seed", "1001",
                             "--json", "--no-progress", "--results", str(results)], capsys)  # fmt: skip
    assert code == 0
    metrics = json.loads(out.strip().splitlines()[-1])
    assert set(metrics) >= {"task_success", "color_success", "mean_actions", "failure_causes"}
    assert sum(metrics["failure_causes"].values()) == 2 - round(2 * metrics["task_success"])
    record = json.loads(results.read_text())
    assert record["seed"] == 1001 and len(record["metrics"]["per_trial"]) == 2


def test_table2_markdown_puts_ours_beside_the_paper(tmp_path):
    from lgm_lite.guide.report import b3_markdown, table2_markdown
    from lgm_lite.provenance import results_record, write_results

    metrics = {"trials": 100, "task_success": 0.8, "color_success": 0.97, "mean_actions": 7.5,
               "failure_causes": {"timeout": 15, "toppled": 5}, "successful_grasps": 300,
               "failure_groups_b3": {"timeout after 30 actions": 0.75, "toppled stack": 0.25,
                                     "incorrect block ordering": 0.0}}  # fmt: skip
    write_results(tmp_path / "table2_stacks_transformer.json", results_record(metrics, 0, 60.0, command="x"))
    table = table2_markdown(tmp_path)
    assert "| Stacks | TFMR | 100 | 80.0% | 29.0% | 97.0% | 78.6% | 7.5 | 11.6 | timeout 15, toppled 5 |" in table
    assert "| Rows | RL only | not run |" in table and "| Stacks | UNet | not run | - | 0.0% |" in table
    assert "| toppled stack | 25.0% | 7.0% |" in b3_markdown(tmp_path)
    assert "reference" not in table  # a diagnostic row appears only once it has been run
    write_results(tmp_path / "table2_rows_reference.json", results_record(metrics, 0, 30.0, command="y"))
    table = table2_markdown(tmp_path)
    assert "| Rows | reference masks | 100 | 80.0% | - |" in table and "1.0 min wall for the 1 cells" in table
