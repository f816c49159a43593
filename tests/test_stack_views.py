"""Notebook 01's views of a stack (lgm_lite/viz/plots.py): the highest surface, its height profile, the side
view, and the four-panel figure; and notebook 02's recorded trial (lgm_lite/spotq/plots.py, watch_trial)."""

from __future__ import annotations

import numpy as np
import pytest

from lgm_lite.viz.plots import height_profile, highest_spot, oblique_render, show_stack_views
from lgm_lite.world import BlockWorld
from lgm_lite.world.geometry import BLOCK_SIZE
from lgm_lite.world.oracle import Oracle


@pytest.fixture(scope="module")
def stacked():
    with BlockWorld(seed=3, num_blocks=3) as world:
        assert Oracle(world).build_stack(world.colors[:2])
        yield world, world.observe()


def test_the_highest_spot_is_the_middle_of_the_top_face():
    depth = np.zeros((20, 20))
    depth[4:9, 10:15] = 0.10  # a 5 x 5 top face, and a lower block elsewhere
    depth[12:17, 2:7] = 0.05
    assert highest_spot(depth) == (6.0, 12.0)
    row, heights = height_profile(depth)
    assert row == 6 and heights.max() == pytest.approx(100.0) and heights.shape == (20,)
    with pytest.raises(ValueError, match="row 25 is off the heightmap"):
        height_profile(depth, row=25)
    with pytest.raises(ValueError, match="expected \\(rows, cols\\)"):
        highest_spot(np.zeros((2, 2, 2)))


def test_a_two_block_stack_shows_two_blocks_high_in_the_profile(stacked):
    _, obs = stacked
    _, heights = height_profile(obs.depth)
    assert heights.max() / (1000 * BLOCK_SIZE) == pytest.approx(2.0, abs=0.05)


def test_the_side_view_is_an_rgb_picture_that_sees_more_than_the_table(stacked):
    world, _ = stacked
    picture = oblique_render(world, size=(96, 72))
    assert picture.shape == (72, 96, 3) and picture.dtype == np.uint8
    assert picture.reshape(-1, 3).std(axis=0).max() > 10  # not one flat colour


def test_the_stack_figure_has_its_panels_and_a_height_colour_bar(stacked):
    world, obs = stacked
    fig = show_stack_views(obs, world)
    labels = {ax.get_ylabel() for ax in fig.axes}
    assert len(fig.axes) >= 5 and any("mm" in label for label in labels)  # 4 panels and the colour bar


def test_a_watched_trial_is_the_unchanged_trial_with_a_recording(tmp_path):
    from lgm_lite.guide.agent import load_policies
    from lgm_lite.spotq.evaluate import run_trial
    from lgm_lite.spotq.plots import watch_trial
    from lgm_lite.viz import ReplayRecorder

    policy = load_policies(tasks_needed=("stacks",))["stacks"]
    with BlockWorld(seed=5, num_blocks=4) as world:
        plain = run_trial(policy, world, 5, blocks=4, goal=4, max_actions=4)
        recorder = ReplayRecorder(world)
        watched = watch_trial(policy, world, 5, max_actions=4, recorder=recorder, progress=False)
        assert watched == plain and recorder.frames
