"""Pictures and recordings of SPOT-Q at work, for notebook 02 (Hundt et al. 2020; this paper's §3, App. A.3).

Nothing here trains or changes a policy:

* :func:`show_action_masks` draws the common-sense masks (App. B.1) as outlines on the colour image;
* :func:`watch_trial` runs one greedy test trial (:func:`~lgm_lite.spotq.evaluate.run_trial`, unchanged)
  with a progress bar over its actions, and can record it with a
  :class:`~lgm_lite.viz.replay.ReplayRecorder` for the offline 3D replay;
* :func:`plot_training_curves` draws the sliding-window training curves with labelled axes.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from tqdm import tqdm

from lgm_lite.spotq.curves import sliding_window_curves
from lgm_lite.spotq.evaluate import TrialOutcome, run_trial
from lgm_lite.spotq.masks import action_mask
from lgm_lite.spotq.policy import SpotQPolicy
from lgm_lite.viz.grids import outline_mask, show_grid
from lgm_lite.viz.plots import DPI, plot_curves, pyplot
from lgm_lite.world.camera import Observation
from lgm_lite.world.scene import ActionResult, BlockWorld

MASK_PANELS = (("grasp", "stack", "grasp (either task)"), ("place", "stack", "place, stacks"),
               ("place", "row", "place, rows"))  # fmt: skip
"""(primitive, task, title) of each panel of :func:`show_action_masks`."""


def show_action_masks(obs: Observation) -> Figure:
    """The common-sense masks of one observation, outlined on its colour image (App. B.1).

    A grasp must land on a block (heightmap above 2 cm); a stacking place too; a row place must land on
    empty table. Each panel outlines where the action is allowed, from the heightmap alone.
    """
    panels = len(MASK_PANELS)
    fig, axes = pyplot().subplots(1, panels, figsize=(3.6 * panels, 3.8), dpi=DPI, layout="constrained")
    for ax, (primitive, task, title) in zip(axes, MASK_PANELS):
        allowed = action_mask(obs.depth, primitive, task)
        show_grid(ax, obs.color, title=f"{title}: {allowed.mean():.0%} of pixels allowed")
        outline_mask(ax, allowed, color="cyan", label="allowed")
        ax.legend(loc="lower left", fontsize=7)
    return fig


class _Watched:
    """A policy that notes each action it carries out: starts the recorder on the first, ticks the bar."""

    def __init__(self, policy: SpotQPolicy, recorder: Any, bar: tqdm) -> None:
        self.policy, self.recorder, self.bar = policy, recorder, bar
        self.task = policy.task

    def __getattr__(self, name: str) -> Any:
        return getattr(self.policy, name)

    def act(self, world: BlockWorld, action: Any) -> ActionResult:
        if self.recorder is not None and not self.recorder.recording:
            self.recorder.start()  # here, after run_trial's reset: frame 0 is the trial's first scene
        result = self.policy.act(world, action)
        if self.recorder is not None:
            self.recorder.record_action(result)
        self.bar.update(1)
        return result


def watch_trial(
    policy: SpotQPolicy,
    world: BlockWorld,
    seed: int,
    blocks: int = 4,
    goal: int = 4,
    max_actions: int = 30,
    break_loops: bool = True,
    recorder: Any = None,
    progress: bool = True,
) -> TrialOutcome:
    """One greedy test trial (:func:`~lgm_lite.spotq.evaluate.run_trial`) with a bar over its actions.

    The bar's total is the ``max_actions`` cap while the trial runs and the actions actually taken once it
    ends; a line then says whether the goal was reached or the cap was hit. ``recorder`` (a
    :class:`~lgm_lite.viz.replay.ReplayRecorder` on ``world``) records the trial for
    :meth:`~lgm_lite.viz.replay.ReplayRecorder.to_html`; it is stopped at the end.
    """
    bar = tqdm(total=max_actions, desc=f"trial, scene {seed}", unit="action", disable=not progress,
               file=sys.stderr)  # fmt: skip
    outcome = run_trial(_Watched(policy, recorder, bar), world, seed, blocks, goal, max_actions, break_loops)
    bar.total = bar.n
    bar.refresh()
    bar.close()
    if recorder is not None:
        recorder.stop()
    if outcome.success:
        print(f"scene {seed}: reached the goal ({goal}) in {outcome.actions} actions")
    elif outcome.actions >= max_actions:
        print(f"scene {seed}: stopped at the {max_actions}-action cap; best progress {outcome.max_progress}")
    else:
        print(f"scene {seed}: ended after {outcome.actions} actions with too few blocks left on the table "
              f"for the goal; best progress {outcome.max_progress}")  # fmt: skip
    return outcome


def plot_training_curves(summary: dict, window: int = 200, title: str = "") -> Figure:
    """Trial success and action efficiency over a sliding ``window`` of training actions, axes labelled.

    Both are shares (0 to 1): successes among the trials that started in the window, and
    successes x 6 / actions of those trials (:func:`~lgm_lite.spotq.curves.sliding_window_curves`).
    """
    curves = sliding_window_curves(summary, window=window)
    if not len(curves["actions"]):
        raise ValueError(f"the run has {summary.get('actions')} actions; expected at least window={window}")
    series = {"trial success": curves["trial_success"], "action efficiency": curves["action_efficiency"]}
    return plot_curves(np.asarray(curves["actions"]), series, xlabel="training actions taken (count)",
                       ylabel=f"share over the last {window} actions (0-1)", title=title)  # fmt: skip
