"""A guided trial as a Gymnasium environment (§5.1, App. A.3, App. B.2).

One episode is one trial of :func:`lgm_lite.guide.trials.run_guided_trial`: the scene of the seed
(``world.reset(seed, TASK_BLOCKS[task])``), the goal of :func:`~lgm_lite.guide.trials.trial_goal`, one command per
turn for the goal step under way (:class:`~lgm_lite.guide.trials.TrialTracker`), and the trial's ending rules:

* **reward**: SPOT's progress reward (App. A.3; :mod:`lgm_lite.spotq.rewards`): the base reward (1 for a
  successful grasp that keeps progress, 1 for a place that raised it) times the progress after the action, the
  stack height or row length of :func:`lgm_lite.world.tasks.progress`; 0 for a refusal or an action that moved
  nothing;
* **terminated**: the goal is built, or (App. B.2) it can no longer be: stacks end early on a wrong block, a
  toppled or unstacked stack, or the base moved; both tasks on a goal block out of view;
* **truncated**: 30 actions (Good Robot's limit, App. B.2) without either.

The spaces are :mod:`lgm_lite.envs.spaces`'. A grasp with a block in hand, or a place with none, moves nothing and
uses its turn (``info["moved"]`` is False).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import gymnasium
import numpy as np

from lgm_lite.commands.templates import SPOTQ_TASK
from lgm_lite.envs import spaces
from lgm_lite.guide.trials import MAX_ACTIONS, TASK_BLOCKS, TrialTracker, Turn, trial_goal
from lgm_lite.spotq import rewards
from lgm_lite.world import tasks
from lgm_lite.world.scene import ActionResult, BlockWorld

TASKS = ("stacks", "rows")
LANGUAGES = ("template", "seen", "heldout")
"""The trial languages (:func:`lgm_lite.guide.trials.trial_command`)."""
SEED_RANGE = 2**31
"""A scene seed drawn for ``reset()`` without a seed lies in ``[0, SEED_RANGE)``."""


class GuidedEnv(gymnasium.Env):
    """The guided stacking (``task="stacks"``, 8 blocks) or row-making (``"rows"``, 4 blocks) trial (§5.1).

    ``language`` words the commands: ``"template"`` (§4.1's), or a paraphrase split (``"seen"``, ``"heldout"``;
    :mod:`lgm_lite.commands.paraphrase`). ``render_mode`` is ``"rgb_array"`` (the colour image beside the
    heightmap) or ``"human"`` (a live meshcat view, :class:`lgm_lite.viz.MeshcatMirror`, served on localhost).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 2}

    def __init__(self, task: str = "stacks", language: str = "template", render_mode: str | None = None,
                 max_actions: int = MAX_ACTIONS) -> None:  # fmt: skip
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
        if language not in LANGUAGES:
            raise ValueError(f"unknown language {language!r}; expected one of {', '.join(LANGUAGES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; expected one of human, rgb_array or None")
        if int(max_actions) < 1:
            raise ValueError(f"max_actions {max_actions!r} is not a positive count; expected e.g. {MAX_ACTIONS}")
        self.task, self.language, self.render_mode, self.max_actions = task, language, render_mode, int(max_actions)
        self.observation_space = spaces.observation_space()
        self.action_space = spaces.action_space()
        self.world: BlockWorld | None = None
        self.trial: TrialTracker | None = None
        self.mirror = None
        self._obs: dict[str, Any] | None = None
        self._progress = 0
        self._ended = False
        self._over_at_start = False

    # -- episodes ------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """A new trial in the scene of ``seed`` (run_guided_trial's scene seed), or of a seed drawn from the
        environment's generator. ``options`` takes none (a dict of them is refused)."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; expected none")
        scene_seed = int(seed) if seed is not None else int(self.np_random.integers(SEED_RANGE))
        if self.world is None:
            self.world = BlockWorld(seed=scene_seed, num_blocks=TASK_BLOCKS[self.task])
        self.world.reset(scene_seed, TASK_BLOCKS[self.task])
        goal = trial_goal(self.world, self.task, scene_seed)
        self.trial = TrialTracker(self.task, scene_seed, goal, self.language, self.max_actions)
        self._progress = self._task_progress()
        self._ended = False
        self._over_at_start = not self.trial.going_on(self.world)  # a goal block out of view from the start
        self._obs = self._observe(self.trial.command())
        if self.render_mode == "human":
            self.render()
        return self._obs, {**self._status(), "scene_seed": scene_seed, "goal": list(goal),
                           "colors": list(self.world.colors), "task": self.task, "language": self.language}

    def step(self, action) -> tuple[dict, float, bool, bool, dict]:
        """Carry out ``action`` (primitive, rotation, row, col; :mod:`lgm_lite.envs.spaces`) for this turn's
        command; the SPOT progress reward and App. B.2's ending (module notes)."""
        if self.trial is None:
            raise RuntimeError("step() called before reset(); expected env.reset(seed=...) first")
        primitive, rotation, row, col = spaces.check_action(action)
        if self._ended:
            raise RuntimeError("step() called after the episode ended; expected env.reset() first")
        if self._over_at_start:  # the trial ended before its first turn: nothing is done, the episode ends
            return self._finish({"primitive": primitive, "moved": False}, 0.0)
        command = self.trial.give()
        result = self._act(primitive, rotation, row, col)
        info: dict[str, Any] = {"primitive": primitive, "command": command, "moved": result is not None}
        reward = 0.0
        if result is None:
            (self.trial.refuse if primitive == "refuse" else self.trial.idle)()
        else:
            kind = "grasp" if primitive == "grasp" else "place"
            self.trial.record(self.world, Turn(kind, result))
            before, self._progress = self._progress, self._task_progress()
            reward = rewards.progress_reward(rewards.base_reward(kind, result.success, before, self._progress),
                                             self._progress)  # fmt: skip
            info.update(success=bool(result.success), color=result.color, pixel=list(result.pixel),
                        angle=float(result.angle))  # fmt: skip
        return self._finish(info, reward, command)

    def _finish(self, info: dict, reward: float, command: str | None = None):
        going = self.trial.going_on(self.world)
        self._obs = self._observe(self.trial.command() if going else command or self._obs["command"])
        terminated = truncated = False
        if not going:
            self._ended = True
            result = self.trial.result(self.world)
            truncated = not result.success and result.failure == "timeout" and self.trial.actions >= self.max_actions
            terminated = not truncated
            info["trial"] = asdict(result)
        if self.render_mode == "human":
            self.render()
        return self._obs, float(reward), terminated, truncated, {**info, **self._status()}

    def _act(self, primitive: str, rotation: int, row: int, col: int) -> ActionResult | None:
        """The world's result of the primitive, or None when it moves nothing (a refusal, a grasp with a block in
        hand, a place with none)."""
        holding = self.world.held is not None
        if primitive == "refuse" or holding != (primitive != "grasp"):
            return None
        pixel, angle = spaces.cell_pixel(row, col), spaces.rotation_angle(rotation)
        if primitive == "grasp":
            return self.world.grasp(pixel, angle)
        return self.world.place(pixel, angle, anchor=spaces.PLACE_ANCHORS[primitive])

    def _task_progress(self) -> int:
        return tasks.progress(SPOTQ_TASK[self.task], self.world.block_states())

    def _observe(self, command: str) -> dict[str, Any]:
        obs = self.world.observe()
        held = self.world.held.color if self.world.held is not None else None
        return {"color": obs.color, "heightmap": obs.depth, "command": command, "held": spaces.held_index(held)}

    def _status(self) -> dict[str, Any]:
        t = self.trial
        return {"level": t.level, "actions": t.actions, "progress": self._progress, "failure": t.failure}

    # -- rendering -----------------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """``rgb_array``: the last observation's colour image beside its heightmap (224 x 448 x 3 uint8);
        ``human``: the meshcat view brought up to date (made at the first call; its address is
        :meth:`viewer_url`)."""
        if self._obs is None:
            raise RuntimeError("render() called before reset(); expected env.reset(seed=...) first")
        if self.render_mode == "rgb_array":
            return side_by_side(self._obs["color"], self._obs["heightmap"])
        if self.render_mode == "human":
            if self.mirror is None:
                from lgm_lite.viz import MeshcatMirror

                self.mirror = MeshcatMirror(self.world).attach()
            self.mirror.update()
        return None

    def viewer_url(self) -> str | None:
        """The meshcat page's address in ``human`` mode once rendered (None before)."""
        return None if self.mirror is None else self.mirror.url()

    def close(self) -> None:
        """Stop the meshcat server (if any) and disconnect PyBullet."""
        if self.mirror is not None:
            self.mirror.close()
            self.mirror = None
        if self.world is not None:
            self.world.close()
            self.world = None
        self.trial, self._obs = None, None


HEIGHT_SHOWN = 0.25
"""Metres shown white in :func:`side_by_side`'s heightmap (the common-sense mask's robot height)."""


def side_by_side(color: np.ndarray, heightmap: np.ndarray) -> np.ndarray:
    """The colour image with the heightmap beside it, in grey from 0 (black) to :data:`HEIGHT_SHOWN` m (white)."""
    grey = (np.clip(heightmap / HEIGHT_SHOWN, 0.0, 1.0) * 255).astype(np.uint8)
    return np.concatenate([color, np.repeat(grey[..., None], 3, axis=2)], axis=1)
