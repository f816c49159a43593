"""The scripted oracle builds stacks and rows end to end through grasp and place."""

from __future__ import annotations

import math

import pytest

from lgm_lite.world import BLOCK_SIZE, IMAGE_SIZE, BlockWorld, tasks
from lgm_lite.world.oracle import Oracle, OracleResult

SEEDS = [0, 1, 2]


@pytest.fixture(scope="module")
def shared_world():
    world = BlockWorld(seed=0, num_blocks=4)
    yield world
    world.close()


def check_actions(result: OracleResult) -> None:
    """Actions are well-formed: a place only ever follows a successful grasp, and every pixel is on the image."""
    assert result.actions, "the oracle took no action"
    holding = False
    for k, action in enumerate(result.actions):
        assert action.kind in ("grasp", "place")
        row, col = action.pixel
        assert type(row) is int and type(col) is int
        assert 0 <= row < IMAGE_SIZE and 0 <= col < IMAGE_SIZE, f"action {k} at off-image pixel {action.pixel}"
        assert math.isfinite(action.angle)
        if action.kind == "place":
            assert holding, f"action {k} places with nothing held"
            holding = False
        else:
            assert not holding, f"action {k} grasps while holding"
            holding = action.success
            assert (action.color is not None) == action.success
    assert not holding, "the episode ended with a block in the gripper"
    assert result.actions[0].kind == "grasp"
    assert len(result.grasps) == sum(a.kind == "grasp" for a in result.actions)


@pytest.mark.parametrize("seed", SEEDS)
def test_build_stack_of_four(shared_world, seed):
    world = shared_world
    world.reset(seed, num_blocks=4)
    order = [world.colors[i] for i in (2, 0, 3, 1)]
    base_before = world.block_states()[world.block(order[0]).index].position
    result = Oracle(world).build_stack(order)
    assert result.task == "stack" and result.goal == order
    assert result.success, f"seed {seed}: stacked {result.final}, wanted {order}"
    assert result.final == order
    states = world.block_states()
    assert tasks.stack_height(states) == 4 and tasks.stack_colors(states) == order
    assert tasks.off_table(states) == []
    assert world.held is None
    base_after = states[world.block(order[0]).index].position
    assert math.dist(base_before[:2], base_after[:2]) < 0.01, "the bottom block should stay where it was"
    check_actions(result)
    # strictly alternating when every action works, as it does for these seeds
    kinds = [a.kind for a in result.actions]
    if all(a.success for a in result.actions):
        assert kinds == ["grasp", "place"] * (len(kinds) // 2)
    # the heightmap sees the finished tower: four blocks high at the top block
    obs = world.observe()
    top = world.block(order[-1])
    assert obs.depth[world.block_pixel(top.color)] == pytest.approx(4 * BLOCK_SIZE, abs=0.005)


@pytest.mark.parametrize("seed", SEEDS)
def test_build_row_of_four(shared_world, seed):
    world = shared_world
    world.reset(seed, num_blocks=4)
    order = [world.colors[i] for i in (1, 3, 0, 2)]
    result = Oracle(world).build_row(order)
    assert result.task == "row" and result.goal == order
    assert result.success, f"seed {seed}: row {result.final}, wanted {order}"
    assert result.final in (order, order[::-1])
    states = world.block_states()
    assert tasks.row_length(states) == 4
    assert tasks.stack_height(states) == 1
    assert tasks.off_table(states) == []
    check_actions(result)


def test_build_row_defaults_to_all_blocks_in_index_order(shared_world):
    world = shared_world
    world.reset(5, num_blocks=3)
    result = Oracle(world).build_row()
    assert result.goal == world.colors
    assert result.success and result.final in (world.colors, world.colors[::-1])
    check_actions(result)


@pytest.mark.parametrize("seed", SEEDS)
def test_stack_four_of_eight_blocks(shared_world, seed):
    world = shared_world
    world.reset(seed, num_blocks=8)
    order = [world.colors[i] for i in (7, 2, 5, 0)]
    others = [c for c in world.colors if c not in order]
    result = Oracle(world).build_stack(order)
    assert result.success and result.final == order
    states = world.block_states()
    assert tasks.stack_height(states) == 4
    assert tasks.off_table(states) == []
    # the blocks that are not part of the stack are still each on the table
    for color in others:
        assert states[world.block(color).index].position[2] == pytest.approx(BLOCK_SIZE / 2, abs=3e-3)
    check_actions(result)


def test_oracle_reports_every_action_to_its_listener(shared_world):
    world = shared_world
    world.reset(1, num_blocks=3)
    seen = []
    result = Oracle(world, on_action=seen.append).build_stack(world.colors)
    assert result.success
    assert seen == result.actions


def test_oracle_respects_its_action_budget(shared_world):
    world = shared_world
    world.reset(2, num_blocks=4)
    result = Oracle(world, max_actions=2).build_stack(world.colors)
    assert len(result.actions) <= 2
    assert not result.success
    assert result.final == world.colors[:2]


def test_oracle_gives_up_cleanly_on_a_block_pushed_out_of_view():
    """A block still on the table but outside the camera's view cannot be reached by a pixel action."""
    import pybullet as p

    from lgm_lite.world.scene import BlockWorld

    world = BlockWorld(seed=2, num_blocks=4)
    moved = world.blocks[1]
    ws = world.workspace
    p.resetBasePositionAndOrientation(
        moved.body_id, [ws.x_max + 0.03, ws.center_y, 0.025], [0, 0, 0, 1], physicsClientId=world.client
    )
    result = Oracle(world).build_stack(world.colors)
    assert not result.success
    assert all(a.color != moved.color for a in result.actions)
    world.close()
