"""The Gymnasium environments (lgm_lite.envs, docs/envs.md): registration, spaces, bad input, check_env, seeding,
SPOT's reward and App. B.2's endings, rendering, and the guided agent through the API matching ``guide``."""

from __future__ import annotations

import itertools
import math

import gymnasium
import numpy as np
import pytest

from lgm_lite.commands.paraphrase import paraphrase
from lgm_lite.envs import ENV_IDS, spaces
from lgm_lite.envs.guided import GuidedEnv
from lgm_lite.envs.match import check_envs, compare_trial, run_check_env
from lgm_lite.guide.commands import goal_commands
from lgm_lite.guide.trials import TASK_BLOCKS, trial_goal
from lgm_lite.world import tasks
from lgm_lite.world.colors import COLOR_NAMES
from lgm_lite.world.oracle import grasp_angle
from lgm_lite.world.scene import BlockWorld


def cell_action(primitive: str, world: BlockWorld, color: str, angle: float | None = None) -> np.ndarray:
    """The grid action of ``primitive`` at the block ``color``, the fingers square to it."""
    row, col = (v // 4 for v in world.block_pixel(color))
    angle = grasp_angle(world.block_states(), world.block(color).index) if angle is None else angle
    rotation = int(round((angle % math.pi) / (math.pi / 8))) % 8
    return np.array([spaces.PRIMITIVES.index(primitive), rotation, row, col])


def test_both_ids_are_registered_with_their_task():
    for task, env_id in ENV_IDS.items():
        env = gymnasium.make(env_id, language="seen")
        assert env.unwrapped.task == task and env.unwrapped.language == "seen"
        env.close()
    assert ENV_IDS == {"stacks": "lgm_lite/GuidedStack-v0", "rows": "lgm_lite/GuidedRow-v0"}


def test_the_command_space_holds_every_command_the_project_makes():
    space = spaces.observation_space()["command"]
    made = [c for task in ("stacks", "rows") for a, b in itertools.permutations(COLOR_NAMES, 2)
            for c in goal_commands(task, [b, a])]  # fmt: skip
    made += [paraphrase(task, a, b, language, (k, 1, 2)) for task in ("stacks", "rows")
             for language in ("seen", "heldout") for a, b in itertools.permutations(COLOR_NAMES, 2)
             for k in range(40)]  # fmt: skip
    assert all(space.contains(c) for c in made), [c for c in made if not space.contains(c)][:3]
    assert any(c.isupper() for c in made) and any("'" in c for c in made)  # the sweep reaches cases and fillers
    assert not space.contains("stack the red block on the blue block\n") and not space.contains("x" * 161)


@pytest.mark.parametrize(
    ("action", "needle"),
    [
        ([0, 0, 56, 3], "action row 56 is off the grid; expected 0-55"),
        ([0, 0, 3, -1], "action col -1 is off the grid; expected 0-55"),
        ([4, 0, 3, 3], "action primitive 4 is off the grid; expected 0-3 (0: grasp, 1: place_block"),
        ([0, 8, 3, 3], "action rotation 8 is off the grid; expected 0-7"),
        ([0, 0, 3], "action [0, 0, 3] is not 4 integers"),
        ([0, 0, 3.5, 3], "is not 4 integers"),
        ("grasp", "action 'grasp' is not 4 integers"),
    ],
)
def test_a_bad_action_is_one_line_naming_it(action, needle):
    with pytest.raises(ValueError, match=None) as caught:
        spaces.check_action(action)
    assert needle in str(caught.value) and "\n" not in str(caught.value)


def test_bad_options_and_step_before_reset_are_one_line():
    with pytest.raises(ValueError, match="unknown task 'towers'; expected one of stacks, rows"):
        GuidedEnv("towers")
    with pytest.raises(ValueError, match="unknown language 'klingon'"):
        GuidedEnv("rows", language="klingon")
    with pytest.raises(ValueError, match="unknown render_mode 'ascii'"):
        GuidedEnv("rows", render_mode="ascii")
    env = GuidedEnv("rows")
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\); expected env.reset"):
        env.step(np.array([0, 0, 0, 0]))
    with pytest.raises(gymnasium.error.ResetNeeded):
        gymnasium.make(ENV_IDS["rows"]).step(np.array([0, 0, 0, 0]))


@pytest.mark.parametrize("task", ["stacks", "rows"])
def test_check_env_passes(task):
    result = run_check_env(task, render=task == "rows")  # the render check (meshcat included) once
    assert result["passed"], result
    assert result["warnings"] == []


def test_reset_seed_gives_run_guided_trials_scene_and_goal():
    env = GuidedEnv("stacks")
    try:
        obs, info = env.reset(seed=3)
        with BlockWorld(seed=3, num_blocks=TASK_BLOCKS["stacks"]) as world:
            world.reset(3, TASK_BLOCKS["stacks"])
            view = world.observe()
            assert info["goal"] == trial_goal(world, "stacks", 3) and info["colors"] == world.colors
        np.testing.assert_array_equal(obs["color"], view.color)
        np.testing.assert_array_equal(obs["heightmap"], view.depth)
        assert obs["command"] == goal_commands("stacks", info["goal"])[0] and obs["held"] == 0
        other, other_info = env.reset(seed=4)
        assert other_info["goal"] != info["goal"] or not np.array_equal(other["color"], obs["color"])
        again, again_info = env.reset(seed=3)
        np.testing.assert_array_equal(again["color"], obs["color"])
        assert again_info["goal"] == info["goal"]
    finally:
        env.close()


def test_reward_refusals_idle_actions_and_truncation_at_the_limit():
    env = GuidedEnv("rows", max_actions=3)
    try:
        obs, info = env.reset(seed=0)
        world = env.world
        _, reward, terminated, truncated, step = env.step([3, 0, 0, 0])  # refuse
        assert (reward, terminated, truncated, step["moved"], step["actions"]) == (0.0, False, False, False, 1)
        _, reward, terminated, truncated, step = env.step([1, 0, 10, 10])  # a place with nothing held
        assert (reward, step["moved"], step["actions"]) == (0.0, False, 2)
        obs, reward, terminated, truncated, step = env.step(cell_action("grasp", world, info["goal"][1]))
        assert step["moved"] and step["success"] and obs["held"] == spaces.held_index(info["goal"][1])
        assert reward == float(tasks.progress("row", world.block_states()))  # base reward 1 x the row's length
        assert (terminated, truncated) == (False, True)
        assert step["trial"]["failure"] == "timeout" and step["trial"]["refused"] == 1
        with pytest.raises(RuntimeError, match="after the episode ended"):
            env.step([0, 0, 0, 0])
    finally:
        env.close()


def test_a_wrong_block_on_the_base_terminates_a_stack():
    env = GuidedEnv("stacks")
    try:
        obs, info = env.reset(seed=1)
        world, goal = env.world, info["goal"]
        wrong = next(c for c in world.colors if c not in goal)
        _, reward, *_ = env.step(cell_action("grasp", world, wrong))
        assert reward == 1.0  # a grasp keeping progress 1 (one block is a stack of one)
        _, reward, terminated, truncated, step = env.step(cell_action("place_gripper", world, goal[0], 0.0))
        assert step["success"] and tasks.stack_height(world.block_states()) == 2
        assert (terminated, truncated, step["failure"]) == (True, False, "wrong_block")
        assert reward == 2.0  # SPOT's reward knows no goal: a taller stack
    finally:
        env.close()


def test_render_rgb_array_and_human():
    env = GuidedEnv("rows", render_mode="rgb_array")
    try:
        obs, _ = env.reset(seed=2)
        frame = env.render()
        assert frame.shape == (224, 448, 3) and frame.dtype == np.uint8
        np.testing.assert_array_equal(frame[:, :224], obs["color"])
        assert frame[:, 224:].max() > 0  # the blocks stand out of the heightmap
    finally:
        env.close()
    env = GuidedEnv("rows", render_mode="human")
    try:
        env.reset(seed=2)  # human mode renders at reset: the meshcat server starts
        assert env.viewer_url().startswith("http://127.0.0.1:") and env.mirror.attached
        server = env.mirror.vis.window.server_proc
    finally:
        env.close()
    assert server.poll() is not None and env.mirror is None


def test_a_trial_that_differs_does_not_match():
    guide = {"seed": 0, "success": True, "actions": 2, "failure": None, "grasps": 1, "correct_grasps": 1,
             "final": ["red", "blue"], "commands": 2, "refused": 0, "goal": ["red", "blue"],
             "taken": [["grasp", 10, 10, 0.0], ["place", 20, 20, 0.0]]}  # fmt: skip
    env = {**guide, "return": 3.0, "terminated": True, "truncated": False}
    assert compare_trial(guide, env)["matched"]
    assert not compare_trial(guide, {**env, "taken": [["grasp", 10, 10, 0.0], ["place", 20, 22, 0.0]]})["matched"]
    assert compare_trial(guide, {**env, "actions": 3})["differ"] == ["actions"]


def test_the_guided_agent_through_the_env_matches_guide():
    """Rows, scene seed 0, the shipped SPOT-Q policies and TFMR masker: the same trial both ways."""
    out = check_envs(("rows",), trials=1, seed=0, progress=False, env_checks=False)
    row = out["tasks"]["rows"]
    assert row["matched"] == 1 and row["same_actions"] == 1, row["per_trial"]
    assert row["per_trial"][0]["env"]["terminated"] and row["env_success"] == row["guide_success"]
    with BlockWorld(seed=0, num_blocks=4) as world:
        world.reset(0, 4)
        goal = trial_goal(world, "rows", 0)
    assert row["per_trial"][0]["env"]["commands"] == goal_commands("rows", goal)  # the command follows the goal
