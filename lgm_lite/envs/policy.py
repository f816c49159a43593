"""The guided SPOT-Q agent behind the environments' API (§5.1, App. B.1).

:class:`GuidedPolicy` maps an observation of :class:`~lgm_lite.envs.guided.GuidedEnv` (colour, heightmap,
command, the block held) to an action, chosen exactly as :meth:`lgm_lite.guide.agent.GuidedAgent.step` chooses
it: the masker's masks fused with SPOT-Q's Q maps (Q' = M ⊙ Q), the revisit memory, and the put-back of a block
the command does not move. It owns a :class:`~lgm_lite.guide.agent.GuidedAgent` whose world is only what the
observations show (:class:`ObservedWorld`); ``env.step`` then carries the choice out.

>>> env = gymnasium.make("lgm_lite/GuidedStack-v0")
>>> policy = GuidedPolicy.shipped()
>>> obs, info = env.reset(seed=0); policy.reset(info)
>>> obs, reward, terminated, truncated, info = env.step(policy(obs))
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lgm_lite.envs import spaces
from lgm_lite.guide.agent import Choice, GuidedAgent, load_policies
from lgm_lite.guide.commands import GuideError
from lgm_lite.guide.trials import GOAL_LENGTH
from lgm_lite.spotq.network import DOWNSAMPLE, NUM_ROTATIONS
from lgm_lite.world.camera import Observation
from lgm_lite.world.colors import COLOR_NAMES

REFUSE = np.array([spaces.PRIMITIVES.index("refuse"), 0, 0, 0], dtype=np.int64)
"""The action for a command the agent refuses."""


@dataclass
class HeldBlock:
    """The block in the gripper, as the observation's ``held`` names it."""

    color: str


class ObservedWorld:
    """What :class:`GuidedAgent` reads of its world, taken from the environment's observations alone: the
    view (:meth:`observe`), the block held, and the scene's colours (from ``reset``'s info)."""

    def __init__(self) -> None:
        self.colors: list[str] = list(COLOR_NAMES)
        self.held: HeldBlock | None = None
        self._view: Observation | None = None

    def show(self, obs: dict[str, Any]) -> None:
        """Take in one observation of the environment."""
        color = np.asarray(obs["color"])
        self._view = Observation(color, np.asarray(obs["heightmap"]), np.full(color.shape[:2], -1, dtype=np.int16))
        name = spaces.held_color(obs["held"])
        self.held = None if name is None else HeldBlock(name)

    def observe(self) -> Observation:
        if self._view is None:
            raise RuntimeError("the policy has seen no observation; expected policy(obs) after env.reset()")
        return self._view

    def block_pixel(self, color: str) -> tuple[int, int]:
        raise RuntimeError(f"holding the {color} block without a grasp the policy saw; expected policy.reset(info) "
                           "at each env.reset() and every action from the policy")  # fmt: skip


class GuidedPolicy:
    """SPOT-Q policies plus a mask source (as :class:`GuidedAgent` takes them), choosing the environments'
    actions. Call :meth:`reset` with ``reset``'s info at each episode, then ``policy(obs)`` each turn."""

    def __init__(self, policies: dict, masks, without: tuple[str, ...] = ()) -> None:
        for task, policy in policies.items():
            if policy.num_rotations != NUM_ROTATIONS:
                raise ValueError(f"the {task} policy has {policy.num_rotations} rotations; expected {NUM_ROTATIONS}, "
                                 "the environments' action grid")  # fmt: skip
        self.world = ObservedWorld()
        self.agent = GuidedAgent(self.world, policies, masks, without)
        self.row_goal: int | None = None
        self.last: Choice | None = None
        """The last choice, until the next observation says how a grasp went."""

    @classmethod
    def shipped(cls, model: str = "transformer", world=None) -> GuidedPolicy:
        """The shipped SPOT-Q policies and ``model``'s shipped mask source (``guide --model``'s; ``reference``
        needs the environment's ``world``, whose true poses it reads)."""
        from lgm_lite.guide.maskers import load_mask_source

        return cls(load_policies(), load_mask_source(model, world))

    def reset(self, info: dict) -> None:
        """A new episode: its scene's colours and task from ``reset``'s ``info``; the memory emptied."""
        self.world.colors = list(info["colors"])
        self.row_goal = None if info["task"] != "rows" else len(info.get("goal") or ()) or GOAL_LENGTH
        self.agent.forget()
        self.last = None

    def __call__(self, obs: dict[str, Any]) -> np.ndarray:
        """The action for ``obs`` (``int64[4]``: primitive, rotation, row, col)."""
        self.world.show(obs)
        if self.last is not None:  # how the last grasp went: a block in hand now
            self.agent.grasped(self.last, self.world.held is not None)
        try:
            self.last = self.agent.choose(str(obs["command"]), row_goal=self.row_goal)
        except GuideError:
            self.last = None
            return REFUSE.copy()
        return choice_action(self.last)


def choice_action(choice: Choice) -> np.ndarray:
    """The environment's action for a :class:`Choice`: its primitive, rotation and grid cell."""
    if choice.fusion is not None:
        action = choice.fusion.action
        primitive = "grasp" if action.primitive == "grasp" else f"place_{choice.anchor}"
        return np.array([spaces.PRIMITIVES.index(primitive), action.rotation, action.row, action.col], np.int64)
    row, col = (int(v) // DOWNSAMPLE for v in choice.pixel)  # a put-back: where its block was grasped
    if spaces.cell_pixel(row, col) != tuple(choice.pixel):
        raise ValueError(f"put-back pixel {choice.pixel} is no cell centre; expected one of SPOT-Q's grid")
    rotation = next((k for k in range(NUM_ROTATIONS) if spaces.rotation_angle(k) == choice.angle), None)
    if rotation is None:
        raise ValueError(f"put-back angle {choice.angle} is no rotation; expected k * pi / {NUM_ROTATIONS}")
    return np.array([spaces.PRIMITIVES.index("place_gripper"), rotation, row, col], np.int64)
