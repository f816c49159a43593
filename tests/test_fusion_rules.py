"""lgm_lite's three fusion rules can each be turned off (``guide trials --without RULE``), to measure what each
carries in Table 2: the revisit memory, the block's inner face and the row-room rule (lgm_lite/guide/fusion.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lgm_lite.cli import main
from lgm_lite.guide import cli as guide_cli
from lgm_lite.guide.fusion import RULES, check_rules, erode, fuse, language_mask

RED, TABLE = (205, 35, 35), (196, 191, 181)
ANGLES = np.arange(8) * np.pi / 8


def one_block(size: int = 25):
    color = np.zeros((224, 224, 3), dtype=np.uint8) + np.array(TABLE, dtype=np.uint8)
    depth = np.zeros((224, 224), dtype=np.float32)
    color[100 : 100 + size, 100 : 100 + size] = RED
    depth[100 : 100 + size, 100 : 100 + size] = 0.05
    mask = np.zeros((224, 224))
    mask[96:128, 96:128] = 0.9
    return color, depth, mask


def test_the_parser_names_the_same_rules_as_the_fusion():
    assert guide_cli.RULES == RULES


def test_without_the_inner_face_block_selection_keeps_the_whole_block():
    color, depth, mask = one_block()
    inner = language_mask(mask, color, depth, "grasp", "stack")
    whole = language_mask(mask, color, depth, "grasp", "stack", inner_face=False)
    assert np.array_equal(whole, depth > 0.02) and whole.sum() == 25 * 25
    assert np.array_equal(inner, erode(whole, 8)) and inner.sum() < whole.sum()


def test_fuse_passes_the_inner_face_switch_on():
    color, depth, mask = one_block()
    q = np.zeros((8, 2, 56, 56))
    q[:, 0, 25, 25] = 1.0  # the best grasp cell: on the block, at its corner (pixel 102, 102), outside the inner face
    on = fuse(q, color, depth, "grasp", "stack", mask, ANGLES)
    off = fuse(q, color, depth, "grasp", "stack", mask, ANGLES, inner_face=False)
    assert (off.action.row, off.action.col) == (25, 25)
    assert (on.action.row, on.action.col) != (25, 25) and on.grid_mask.sum() < off.grid_mask.sum()


def test_unknown_rules_are_refused_by_name():
    assert check_rules(["row-room"]) == frozenset({"row-room"})
    with pytest.raises(ValueError, match="unknown fusion rule 'margin'; expected one of revisit-memory"):
        check_rules(["margin"])


@pytest.fixture(scope="module")
def stack_world():
    from lgm_lite.world.scene import BlockWorld

    world = BlockWorld(seed=1003, num_blocks=8)
    yield world
    world.close()


def test_an_agent_without_the_revisit_memory_avoids_nothing(stack_world, monkeypatch):
    from lgm_lite.guide.agent import GuidedAgent, load_policies
    from lgm_lite.guide.maskers import ReferenceMasks

    policies = load_policies(tasks_needed=("stacks",))
    seen = {}

    def spy(*args, **kwargs):
        seen["avoid"] = kwargs.get("avoid")
        return fuse(*args, **kwargs)

    monkeypatch.setattr("lgm_lite.guide.agent.fuse", spy)
    agent = GuidedAgent(stack_world, policies, ReferenceMasks(stack_world), without=("revisit-memory",))
    command = f"stack the {stack_world.colors[0]} block on the {stack_world.colors[1]} block"
    agent.memory.record(stack_world.observe(), (command, "grasp"), 10, 10)  # a choice it would otherwise avoid
    agent.plan(command)
    assert seen["avoid"] is None
    with pytest.raises(ValueError, match="unknown fusion rule"):
        GuidedAgent(stack_world, policies, None, without=("everything",))


def test_guide_trials_without_a_rule_records_it(tmp_path, capsys):
    results = tmp_path / "t.json"
    code = main(["guide", "trials", "--task", "stacks", "--model", "reference", "--trials", "1", "--seed", "1001",
                 "--without", "inner-face", "--without", "revisit-memory", "--json", "--no-progress",
                 "--results", str(results)])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert json.loads(out.strip().splitlines()[-1])["without"] == ["inner-face", "revisit-memory"]
    assert json.loads(results.read_text())["metrics"]["without"] == ["inner-face", "revisit-memory"]


def test_guide_trials_refuses_an_unknown_rule(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["guide", "trials", "--task", "stacks", "--without", "margin"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'margin'" in capsys.readouterr().err


def test_an_agent_without_the_row_room_rule_hands_the_fusion_no_row_length(monkeypatch):
    from lgm_lite.guide.agent import GuidedAgent, load_policies
    from lgm_lite.world.scene import BlockWorld

    seen = []

    def spy(*args, **kwargs):
        seen.append(kwargs.get("row_goal"))
        return fuse(*args, **kwargs)

    monkeypatch.setattr("lgm_lite.guide.agent.fuse", spy)
    world = BlockWorld(seed=1004, num_blocks=4)
    try:
        policies = load_policies(tasks_needed=("rows",))
        command = f"move the {world.colors[0]} block next to the {world.colors[1]} block"
        GuidedAgent(world, policies, None).plan(command, row_goal=4)
        GuidedAgent(world, policies, None, without=("row-room",)).plan(command, row_goal=4)
    finally:
        world.close()
    assert seen == [4, None]
