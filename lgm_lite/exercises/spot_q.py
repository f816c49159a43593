"""Checks of notebook 02's exercises (SPOT-Q, §3 and App. A.3; Hundt et al. 2020): each tries a student's
function against the library's own and says what is wrong.

* 2.1 :func:`progress_reward`: one step's SPOT progress reward, from its primitive, success and the task
  progress before and after (:func:`lgm_lite.spotq.rewards.base_reward` times the progress,
  :func:`lgm_lite.spotq.rewards.progress_reward`), on every plausible transition of a 4-block task.
* 2.2 :func:`one_step_target`: the Q-learning target ``y = R + gamma * max over the mask of Q(s', a')``, or
  ``y = R`` when the trial ended, checked on transitions of a short real training run against the target
  :class:`lgm_lite.spotq.train.Trainer` itself trained on (read off by listening to its learning calls).
* 2.3 :func:`action_efficiency`: successes x 6 / actions over a list of trials, against
  :func:`lgm_lite.spotq.curves.sliding_window_curves` (one window over all the trials), on seeded trial lists.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from lgm_lite.exercises import close, open_first, verdict
from lgm_lite.spotq import rewards
from lgm_lite.spotq.evaluate import IDEAL_ACTIONS, TrialOutcome
from lgm_lite.spotq.network import DOWNSAMPLE, NUM_ROTATIONS
from lgm_lite.world.geometry import IMAGE_SIZE

TARGET_ACTIONS = 6
"""Actions of each of the two short training runs (stack, row) 2.2 takes its transitions from."""
TARGET_TRIAL_ACTIONS = 2
"""Their trials end after this many actions, so that some transitions end a trial."""
TRIAL_LISTS = 6
"""Seeded lists of trials 2.3 tries."""


# -- 2.1 the progress reward ---------------------------------------------------------------------
def transitions(goal: int = 4) -> list[tuple[str, bool, int, int]]:
    """``(primitive, success, progress_before, progress_after)`` of every plausible step of a ``goal``-block task:
    progress (at least 1 while a block stands on the table, below the goal before the step) moves by at
    most one block, and a failed action never raises it."""
    cases = []
    for primitive in ("grasp", "place"):
        for success in (True, False):
            for before in range(1, goal):
                for after in (before - 1, before, before + 1):
                    if after >= 1 and not (after > before and not success):
                        cases.append((primitive, success, before, after))
    return cases


def library_progress_reward(primitive: str, success: bool, before: int, after: int) -> float:
    """The library's progress reward of one step: the base reward times the progress after it."""
    return rewards.progress_reward(rewards.base_reward(primitive, success, before, after), after)


def _try_progress_reward(answer: Callable[[str, bool, int, int], float]) -> tuple[bool, str]:
    cases = transitions()
    for primitive, success, before, after in cases:
        got = float(answer(primitive, success, before, after))
        want = library_progress_reward(primitive, success, before, after)
        if not close(got, want):
            what = f"a {'successful' if success else 'failed'} {primitive} taking progress {before} -> {after}"
            base = rewards.base_reward(primitive, success, before, after)
            why = (f"its base reward is {base:.0f}, times the progress after it, {after}" if base
                   else "its base reward is 0: " + ("a grasp that lowers progress is a reversal, not progress"
                                                    if primitive == "grasp" and success
                                                    else "nothing was gained"))  # fmt: skip
            return False, f"for {what} you gave {got:g}, expected {want:g} ({why})."
    return True, f"all {len(cases)} kinds of step (grasp and place, success or not, progress -1/0/+1) agree."


def progress_reward(answer: Callable[[str, bool, int, int], float]) -> bool:
    """Exercise 2.1: ``answer(primitive, success, progress_before, progress_after)`` -> the progress reward."""
    return verdict("2.1", lambda: _try_progress_reward(answer))


# -- 2.2 the one-step target ----------------------------------------------------------------------
@dataclass(frozen=True)
class TargetCase:
    """One transition a :class:`~lgm_lite.spotq.train.Trainer` learned from, and the target it used."""

    task: str
    reward: float
    q_next: np.ndarray
    """``(R, 2, 56, 56)`` Q maps of the next state, as the trainer computed them."""
    depth_next: np.ndarray
    primitive_next: str
    ended: bool
    target: float


def _listen(trainer, cases: list[TargetCase]) -> None:
    """Note every target ``trainer`` fits its last action to, without changing what it does."""
    learn, fit_terminal = trainer._learn, trainer._fit_terminal
    ended: list[float] = []  # the reward of a trial's last action, waiting for the next scene's maps

    def on_learn(x_now, q_now, depth_now, primitive_now):
        task = trainer.config.task
        if trainer.pending is not None:
            idx, target = trainer.pending
            reward = float(trainer.replay.meta["reward"][idx])
            cases.append(TargetCase(task, reward, q_now.copy(), depth_now.copy(), primitive_now, False, target))
        elif ended:  # after a trial's end: the new scene is what a learner that ignores the end would use
            reward = ended.pop()
            cases.append(TargetCase(task, reward, q_now.copy(), depth_now.copy(), primitive_now, True, reward))
        return learn(x_now, q_now, depth_now, primitive_now)

    def on_terminal(idx, reward):
        ended.append(float(reward))
        return fit_terminal(idx, reward)

    trainer._learn, trainer._fit_terminal = on_learn, on_terminal


@cache
def target_cases(actions: int = TARGET_ACTIONS) -> tuple[TargetCase, ...]:
    """Transitions of two short seeded training runs (stack and row, trials of at most
    :data:`TARGET_TRIAL_ACTIONS` actions so that some end), each with the target the trainer fitted.
    Some seconds of physics, with a progress bar; built once per session."""
    import sys

    import torch
    from tqdm import tqdm

    from lgm_lite.provenance import idle_cores
    from lgm_lite.spotq.train import TrainConfig, Trainer

    threads = torch.get_num_threads()  # the Trainer sets its own thread count; give the notebook's back after
    cases: list[TargetCase] = []
    bar = tqdm(total=2 * actions, desc="exercise 2.2: two short training runs", unit="action", file=sys.stderr)
    try:
        for task in ("stack", "row"):
            with tempfile.TemporaryDirectory(prefix="lgm_ex22_") as out:
                config = TrainConfig(task=task, actions=actions, seed=3, max_trial_actions=TARGET_TRIAL_ACTIONS,
                                     checkpoint_every=10**9, threads=idle_cores())  # fmt: skip
                trainer = Trainer(config, out, progress=False)
                _listen(trainer, cases)
                for _ in range(actions):
                    trainer.step()
                    bar.update(1)
                trainer.world.close()
    finally:
        bar.close()
        torch.set_num_threads(threads)
    return tuple(cases)


def _describe(case: TargetCase) -> str:
    end = "the trial ended there" if case.ended else f"next primitive {case.primitive_next}"
    return f"a {case.task} transition with reward {case.reward:g} ({end})"


def _best(q_next: np.ndarray, channel: int, allowed: np.ndarray | None) -> float:
    """The largest Q of one channel over every rotation, within ``allowed`` cells (0 when none is)."""
    maps = q_next[:, channel]
    if allowed is None:
        return float(maps.max())
    return float(maps[:, allowed].max()) if allowed.any() else 0.0


def _why_target(case: TargetCase, got: float) -> str:
    from lgm_lite.spotq.policy import small_mask

    text = f"for {_describe(case)} you gave {got:.5f}, the trainer used {case.target:.5f}"
    if case.ended:
        return text + " (a trial's last action has no next state in its trial: y = R, nothing bootstrapped)"
    channel = 0 if case.primitive_next == "grasp" else 1
    allowed = small_mask(case.depth_next, case.primitive_next, case.task)
    if close(got, case.reward + rewards.GAMMA * _best(case.q_next, channel, None), 1e-5):
        return text + " (you took the max over every cell: only cells the common-sense mask allows count)"
    if close(got, case.reward + rewards.GAMMA * _best(case.q_next, 1 - channel, allowed), 1e-5):
        return text + f" (that is the other primitive's channel; in s' the robot will {case.primitive_next})"
    if close(got, case.reward, 1e-5):
        return text + " (you left out gamma times the best masked Q of the next state)"
    return text + "."


def _try_one_step_target(answer: Callable[..., float]) -> tuple[bool, str]:
    cells = (NUM_ROTATIONS, 2, IMAGE_SIZE // DOWNSAMPLE, IMAGE_SIZE // DOWNSAMPLE)
    open_first(lambda: answer(1.0, np.ones(cells, dtype=np.float32), np.full((IMAGE_SIZE, IMAGE_SIZE), 0.05),
                               "grasp", "stack", False, rewards.GAMMA))  # fmt: skip
    cases = target_cases()  # some seconds of training, only once an answer is there
    for case in cases:
        got = float(answer(case.reward, case.q_next.copy(), case.depth_next.copy(), case.primitive_next, case.task,
                           case.ended, rewards.GAMMA))  # fmt: skip
        if not close(got, case.target, 1e-5):
            return False, _why_target(case, got)
    ended = sum(c.ended for c in cases)
    return True, (f"your targets match the trainer's on all {len(cases)} transitions of two short runs "
                  f"({ended} of them a trial's last action).")  # fmt: skip


def one_step_target(answer: Callable[..., float]) -> bool:
    """Exercise 2.2: ``answer(reward, q_next, depth_next, primitive_next, task, ended, gamma)`` -> the target y."""
    return verdict("2.2", lambda: _try_one_step_target(answer))


# -- 2.3 action efficiency --------------------------------------------------------------------------
def trial_lists(count: int = TRIAL_LISTS, seed: int = 0) -> list[list[TrialOutcome]]:
    """Seeded lists of test-trial outcomes: successes take 6 to 30 actions, failures up to the 30-action cap;
    the first list has no success at all."""
    rng = np.random.default_rng(seed)
    lists = []
    for k in range(count):
        trials = []
        for i in range(int(rng.integers(1, 13))):
            success = bool(k > 0 and rng.random() < 0.7)
            actions = int(rng.integers(IDEAL_ACTIONS, 31)) if success else int(rng.choice([30, rng.integers(2, 30)]))
            trials.append(TrialOutcome(seed=i, success=success, actions=actions, max_progress=4 if success else 2))
        lists.append(trials)
    return lists


def library_action_efficiency(outcomes: Sequence[TrialOutcome]) -> float:
    """Action efficiency of ``outcomes`` by the library's training-curve code, one window over all of them."""
    from lgm_lite.spotq.curves import sliding_window_curves

    first = np.cumsum([0] + [o.actions for o in outcomes])[:-1]
    total = int(sum(o.actions for o in outcomes))
    summary = {"trial_first_action": first.tolist(), "trial_actions": [o.actions for o in outcomes],
               "trial_success": [int(o.success) for o in outcomes], "actions": total}  # fmt: skip
    return float(sliding_window_curves(summary, window=total, step=1)["action_efficiency"][0])


def _try_action_efficiency(answer: Callable[[list[TrialOutcome]], float]) -> tuple[bool, str]:
    lists = trial_lists()
    for outcomes in lists:
        got = float(answer(list(outcomes)))
        want = library_action_efficiency(outcomes)
        if not close(got, want):
            wins = sum(o.success for o in outcomes)
            spent = sum(o.actions for o in outcomes)
            return False, (f"for {len(outcomes)} trials ({wins} successes, {spent} actions in all) you gave "
                           f"{got:.4f}, expected {wins} x {IDEAL_ACTIONS} / {spent} = {want:.4f} (every trial's "
                           "actions count, failed ones too)")  # fmt: skip
    return True, f"your efficiency agrees with the library's on all {len(lists)} lists of trials."


def action_efficiency(answer: Callable[[list[TrialOutcome]], float]) -> bool:
    """Exercise 2.3: ``answer(outcomes)`` -> successes x 6 / actions taken, over a list of TrialOutcome."""
    return verdict("2.3", lambda: _try_action_efficiency(answer))
