"""SPOT reward shaping (Hundt et al. 2020, "Good Robot!", §III; this paper's App. A.3).

* **Progress reward**: a step's base reward (1 for a successful grasp, 1 for a
  place that raised progress, else 0) times the task progress after the step,
  i.e. the stack height or the row length. An action that *reverses* progress
  (a grasp that takes a block off the stack or out of the row) earns nothing:
  SPOT rewards only progress, and the trial ends there (situation removal).
* **SPOT trial reward**: once a trial ends, rewards flow backwards through its
  chain of successful steps, ``R_trial(t) = R(t) + gamma * R_trial(t + 1)``,
  and the chain resets to zero at every failed step, so only actions that led
  to later progress inherit its value.
"""

from __future__ import annotations

from collections.abc import Sequence

GAMMA = 0.65
"""The discount factor of Good Robot and of this paper."""


def base_reward(primitive: str, success: bool, progress_before: int, progress_after: int) -> float:
    """Good Robot's base reward: 1 for a successful grasp that keeps progress, 1 for a place that made progress."""
    if primitive == "grasp":
        return 1.0 if success and progress_after >= progress_before else 0.0
    if primitive == "place":
        return 1.0 if progress_after > progress_before else 0.0
    raise ValueError(f"unknown primitive {primitive!r}; expected 'grasp' or 'place'")


def progress_reward(base: float, progress: int) -> float:
    """The progress reward: the base reward times the task progress after the action."""
    return base * float(progress)


def trial_rewards(rewards: Sequence[float], gamma: float = GAMMA) -> list[float]:
    """SPOT trial rewards for one finished trial's per-step progress rewards.

    Walks the trial backwards: a step with zero reward (a failure) resets the
    chain, so its trial reward is 0 and nothing behind it inherits the future.
    """
    out = [0.0] * len(rewards)
    future = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        future = 0.0 if rewards[t] <= 0 else rewards[t] + gamma * future
        out[t] = future
    return out
