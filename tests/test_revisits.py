"""Loop breaking (lgm_lite.spotq.revisits): scenes compared from the observation, choices not repeated."""

from __future__ import annotations

import numpy as np
import pytest

from lgm_lite.spotq.network import QNet
from lgm_lite.spotq.policy import SpotQPolicy
from lgm_lite.spotq.revisits import RevisitMemory, same_scene, visible_blocks
from lgm_lite.world.camera import Observation

RED, BLUE, TABLE = (205, 35, 35), (35, 83, 202), (196, 191, 181)


def observe(*blocks) -> Observation:
    """A hand-made 224 x 224 observation: (centre row, centre col, rgb, height, turned) blocks 20 pixels wide."""
    color = np.zeros((224, 224, 3), dtype=np.uint8) + np.array(TABLE, dtype=np.uint8)
    depth = np.zeros((224, 224), dtype=np.float32)
    rows, cols = np.indices((224, 224))
    for r, c, rgb, height, turned in blocks:
        if turned:  # the same block turned 45 degrees on the spot: a diamond
            inside = np.abs(rows - r) + np.abs(cols - c) <= 14
        else:
            inside = (np.abs(rows - r) <= 10) & (np.abs(cols - c) <= 10)
        color[inside] = rgb
        depth[inside] = height
    return Observation(color, depth, np.full((224, 224), -1, dtype=np.int16))


BASE = ((60, 60, RED, 0.05, False), (150, 120, BLUE, 0.05, False))


def test_visible_blocks_finds_each_block_centre_and_colour():
    summary = visible_blocks(observe(*BASE))
    assert summary.shape == (2, 6)
    red = summary[np.argmax(summary[:, 3])]
    assert red[:2] == pytest.approx((0.12, 0.12), abs=1e-3) and red[2] == pytest.approx(0.05)


@pytest.mark.parametrize(
    "changed, same",
    [
        (BASE, True),
        (((61, 61, RED, 0.05, False), BASE[1]), True),  # physics noise: 2 mm
        (((60, 60, RED, 0.05, True), BASE[1]), True),  # turned on the spot
        (((70, 60, RED, 0.05, False), BASE[1]), False),  # moved 2 cm
        (((60, 60, RED, 0.10, False), BASE[1]), False),  # on top of something
        (((60, 60, BLUE, 0.05, False), (150, 120, RED, 0.05, False)), False),  # two blocks swapped
        ((BASE[0],), False),  # a block is gone (picked up)
    ],
)
def test_same_scene_up_to_noise_and_yaw(changed, same):
    assert same_scene(visible_blocks(observe(*BASE)), visible_blocks(observe(*changed))) is same


def test_memory_avoids_a_choice_made_before_in_the_same_scene_only():
    memory = RevisitMemory(radius=1)
    first = observe(*BASE)
    assert memory.avoid(first, "grasp", (56, 56)) is None
    memory.record(first, "grasp", 10, 20)
    banned = memory.avoid(observe(*BASE), "grasp", (56, 56))
    assert banned is not None and banned.sum() == 9 and banned[9:12, 19:22].all()
    assert memory.avoid(first, "place", (56, 56)) is None  # another key
    assert memory.avoid(observe(BASE[0], (150, 140, BLUE, 0.05, False)), "grasp", (56, 56)) is None
    memory.forget()
    assert memory.avoid(first, "grasp", (56, 56)) is None


def test_choose_skips_avoided_cells_unless_nothing_else_is_allowed():
    policy = SpotQPolicy(QNet(), "row")
    obs = observe(*BASE)
    q = np.zeros((8, 2, 56, 56), dtype=np.float32)
    q[3, 0, 15, 15] = 2.0  # the best grasp, on the red block
    q[5, 0, 37, 30] = 1.0  # the next best, on the blue block
    assert (policy.choose(q, obs.depth, "grasp").row, policy.choose(q, obs.depth, "grasp").col) == (15, 15)
    avoid = np.zeros((56, 56), dtype=bool)
    avoid[13:18, 13:18] = True
    action = policy.choose(q, obs.depth, "grasp", avoid=avoid)
    assert (action.rotation, action.row, action.col) == (5, 37, 30)
    everything = np.ones((56, 56), dtype=bool)
    assert policy.choose(q, obs.depth, "grasp", avoid=everything).row == 15


def test_an_empty_view_is_never_the_same_scene():
    empty = observe()
    assert not same_scene(visible_blocks(empty), visible_blocks(observe()))
    memory = RevisitMemory()
    memory.record(empty, "place", 5, 5)
    assert memory.avoid(observe(), "place", (56, 56)) is None


def test_the_spotq_table_names_each_protocol(tmp_path):
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.tables import spotq_table

    metrics = {"trials": 100, "trial_success": 0.9, "action_efficiency": 0.5, "mean_actions": 9.0,
               "seconds_per_action": 0.1}  # fmt: skip
    write_results(tmp_path / "spotq_row_eval.json", results_record({**metrics, "break_loops": True}, 0, 1.0))
    write_results(tmp_path / "spotq_row_eval_plain.json", results_record({**metrics, "break_loops": False}, 0, 1.0))
    write_results(tmp_path / "spotq_stack_eval.json", results_record(metrics, 0, 1.0))  # predates the choice
    rows = [line for line in spotq_table(tmp_path).splitlines() if line.startswith("| row") or line.startswith("| st")]
    assert rows[0].startswith("| stack, 4 blocks | plain |")
    assert "| stack, 8 blocks, goal height 4 | | not yet run |" in rows[1]
    assert rows[2].startswith("| row, 4 blocks | loops broken |") and rows[3].startswith("| row, 4 blocks | plain |")
    assert len(rows) == 4, "a plain-greedy file not yet run is left out, not marked"
