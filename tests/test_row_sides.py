"""The rows IES split by *b*'s row context (lgm_lite.masker.row_sides), on hand-made states and a stub masker."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lgm_lite.masker.row_sides import (
    face_normals,
    ies_by_context,
    policy_sides,
    row_context,
    rule_direction,
    rule_place,
    side_blind_ies,
    side_of,
    towards_centre,
)
from lgm_lite.world.colors import COLOR_NAMES

BLOCK = 25  # a 5 cm block in 2 mm pixels


def state_with(blocks: dict[str, tuple[int, int]], side: int = 224) -> np.ndarray:
    """A state map with a 25 x 25 block of each colour, its top-left corner at the given pixel."""
    state = np.zeros((side, side), dtype=np.int64)
    for name, (row, col) in blocks.items():
        state[row : row + BLOCK, col : col + BLOCK] = COLOR_NAMES.index(name) + 1
    return state


def test_row_context_counts_the_neighbours_of_b_but_not_a():
    alone = state_with({"red": (100, 100), "blue": (20, 20), "green": (100, 135)})
    assert row_context(alone, a="green", b="red") == "alone"  # a beside b is the block being moved
    end = state_with({"red": (100, 100), "blue": (100, 131), "green": (20, 20)})
    assert row_context(end, a="green", b="red") == "end of a row"  # 6.2 cm centre to centre
    far = state_with({"red": (100, 100), "blue": (100, 145), "green": (20, 20)})
    assert row_context(far, a="green", b="red") == "alone"  # 9 cm: not in b's row
    middle = state_with({"red": (100, 100), "blue": (100, 131), "yellow": (100, 69), "green": (20, 20)})
    assert row_context(middle, a="green", b="red") == "two or more"
    with pytest.raises(ValueError, match="block 'purple' is not in the state; expected one of"):
        row_context(alone, a="green", b="purple")


def test_side_of_names_image_directions_and_side_blind_ies_is_the_distance_from_b():
    assert [side_of(v) for v in ((-5, 1), (5, -1), (1, -5), (-1, 5))] == ["up", "down", "left", "right"]
    assert side_blind_ies(np.array([100.0, 100.0]), np.array([100.0, 131.0]), BLOCK) == pytest.approx(31 / BLOCK)


def test_face_normals_follow_a_turned_block():
    rows, cols = np.mgrid[0:100, 0:100]
    turn = np.deg2rad(30)
    u = (rows - 50) * np.cos(turn) + (cols - 50) * np.sin(turn)
    v = -(rows - 50) * np.sin(turn) + (cols - 50) * np.cos(turn)
    normals = face_normals((np.abs(u) <= 12.5) & (np.abs(v) <= 12.5))
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    angles = sorted(np.rad2deg(np.arctan2(n[1], n[0])) % 360 for n in normals)
    assert np.allclose(angles, [30, 120, 210, 300], atol=2.0)
    with pytest.raises(ValueError, match="a footprint of 0 pixels has no faces"):
        face_normals(np.zeros((5, 5), dtype=bool))


def test_the_rule_extends_a_row_away_from_its_neighbour_and_starts_one_towards_the_centre():
    end = state_with({"red": (100, 60), "blue": (100, 91), "green": (20, 20)})  # red at (112, 72), blue right of it
    assert np.allclose(rule_direction(end, "green", "red", "policy"), [0.0, -1.0])
    assert np.allclose(rule_place(end, "green", "red", "policy", reach=30.0), [112.0, 42.0])
    lone = state_with({"red": (40, 100), "green": (180, 180)})  # red at (52, 112), the centre (111.5, 111.5) below
    assert np.allclose(rule_direction(lone, "green", "red", "centre"), [1.0, 0.0], atol=1e-6)
    assert rule_direction(lone, "green", "red", "policy") is None  # SPOT-Q's own start names no side
    assert np.allclose(rule_place(lone, "green", "red", "policy", reach=30.0), [52.0, 112.0])  # b's centre
    middle = state_with({"red": (100, 100), "blue": (100, 131), "yellow": (100, 69), "green": (20, 20)})
    assert rule_direction(middle, "green", "red", "centre") is None


class StubMasker:
    """Puts its place mask's peak on one pixel of the 224 x 224 input, whatever the command."""

    def __init__(self, peak: tuple[int, int]) -> None:
        self.peak = peak

    def eval(self) -> None:
        pass

    def __call__(self, images: torch.Tensor, commands: list[str]) -> dict:
        logits = torch.zeros(len(commands), 2, 224, 224)
        logits[:, 1, self.peak[0], self.peak[1]] = 10.0
        return {"place_mask": logits}


def sample(state: np.ndarray, command: str, place: tuple[int, int]) -> dict:
    return {"command": command, "input": torch.zeros(4, 224, 224), "grasp_state": torch.from_numpy(state),
            "place_pixel": torch.tensor(place)}  # fmt: skip


def test_ies_by_context_scores_the_place_and_its_side_per_context():
    state = state_with({"red": (100, 100), "green": (20, 20)})  # red's centre is (112, 112)
    data = [sample(state, "move the green block next to the red block", (112, 143))]  # the reference: right of red
    right = ies_by_context(StubMasker((112, 143)), data)["alone"]
    assert right["examples"] == 1 and right["ies"] == pytest.approx(0.0) and right["same_side"] == 1.0
    assert right["side_blind_ies"] == pytest.approx(31 / BLOCK)
    left = ies_by_context(StubMasker((112, 81)), data)["alone"]
    assert left["ies"] == pytest.approx(62 / BLOCK) and left["same_side"] == 0.0
    assert "rule_ies" not in left
    # a lone b under SPOT-Q's own start: the rule gives no side, so it places on b, 31 pixels from the reference
    assert ies_by_context(StubMasker((112, 81)), data, reach=31.0)["alone"]["rule_ies"] == pytest.approx(31 / BLOCK)


class StubBuild:
    """The two calls policy_sides and towards_centre make of a split: base_size and targets(i)."""

    def __init__(self, examples: list[dict]) -> None:
        self.examples = examples
        self.base_size = len(examples)

    def targets(self, i: int) -> dict:
        return self.examples[i]


def test_policy_sides_and_towards_centre_count_the_recorded_places_per_context():
    lone_top_left = state_with({"red": (40, 40), "green": (180, 180)})  # red at (52, 52): centre down-right
    end_of_row = state_with({"red": (100, 60), "blue": (100, 91), "green": (20, 20)})  # red at (112, 72)
    command = "move the green block next to the red block"
    build = StubBuild([
        {"command": command, "grasp_state": lone_top_left, "place_pixel": (52, 83)},  # right of red: towards the centre
        {"command": command, "grasp_state": lone_top_left, "place_pixel": (21, 52)},  # above red: away from it
        {"command": command, "grasp_state": end_of_row, "place_pixel": (112, 41)},  # left of red, away from blue
    ])  # fmt: skip
    assert policy_sides(build) == {"alone": {"up": 1, "down": 0, "left": 0, "right": 1},
                                   "end of a row": {"up": 0, "down": 0, "left": 1, "right": 0}}  # fmt: skip
    assert towards_centre(build) == {"alone": 0.5, "end of a row": 0.0}


def test_row_start_table_shows_each_start_that_has_both_files(tmp_path):
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.tables import masker_row_start

    assert masker_row_start(tmp_path).startswith("Not yet run")
    contexts = {"alone": {"examples": 14, "ies": 0.7, "same_side": 0.5},
                "end of a row": {"examples": 27, "ies": 0.58, "same_side": 0.78}}  # fmt: skip
    sides = {"ies": 0.62, "contexts": contexts, "towards_centre": {"train": {"alone": 0.95}},
             "rule": {"ies": 0.47, "reach_blocks": 1.31}}  # fmt: skip
    write_results(tmp_path / "masker_row_start_centre.json", results_record(sides, None, 1.0, "row-sides"))
    assert masker_row_start(tmp_path).startswith("Not yet run")  # no training record yet
    train = {"steps": 2281, "wall_seconds": 559.1, "history": []}
    write_results(tmp_path / "masker_row_start_centre_train.json", results_record(train, 0, 560.0, "train"))
    lines = masker_row_start(tmp_path).splitlines()
    table = [x for x in lines if x.startswith("|")]
    assert len(table) == 3  # header, rule and the centre start's row: the policy start was not run
    row = table[2]
    assert row.startswith("| *b*'s face towards the centre | 0 |")
    assert "| 2281 | 9.3 | 0.62 | 0.70 (50%, 14) | 0.58 (78%, 27) | - | 95% | 0.47 |" in row
    assert not any(x.startswith("* Mean rows IES") for x in lines)  # one seed: no mean
    # a second seed of the same start: its own row, and the mean of the two
    write_results(tmp_path / "masker_row_start_centre_seed3.json", results_record({**sides, "ies": 0.7}, None, 1.0))
    assert len([x for x in masker_row_start(tmp_path).splitlines() if x.startswith("|")]) == 3  # no training record
    write_results(tmp_path / "masker_row_start_centre_seed3_train.json", results_record(train, 3, 560.0, "train"))
    lines = masker_row_start(tmp_path).splitlines()
    rows = [x for x in lines if x.startswith("| *b*")]
    assert [r.split(" | ")[1] for r in rows] == ["0", "3"] and "| 0.70 |" in rows[1]
    assert "* Mean rows IES: centre 0.66 over 2 seeds (0.62, 0.70)." in lines
