"""Notebook 02's exercise checkers (lgm_lite.exercises.spot_q): a right answer passes, plausible wrong answers
fail, and an unanswered one (still raising NotImplementedError) is "not answered yet", never True."""

from __future__ import annotations

import numpy as np

from lgm_lite.exercises import spot_q as check
from lgm_lite.spotq.policy import small_mask


def unanswered(*args):
    raise NotImplementedError


# -- 2.1 the progress reward ---------------------------------------------------------------------
def right_progress_reward(primitive, success, before, after):
    if primitive == "grasp":
        return float(after) if success and after >= before else 0.0
    return float(after) if after > before else 0.0


def test_progress_reward_accepts_the_spot_rule(capsys):
    assert check.progress_reward(right_progress_reward)
    assert "✓" in capsys.readouterr().out


def test_progress_reward_rejects_plausible_mistakes(capsys):
    any_success = lambda p, s, b, a: float(a) if s else 0.0  # noqa: E731  rewards reversals and idle places
    base_only = lambda p, s, b, a: 1.0 if right_progress_reward(p, s, b, a) else 0.0  # noqa: E731
    for wrong in (any_success, base_only):
        assert not check.progress_reward(wrong)
        assert "✗" in capsys.readouterr().out


def test_progress_reward_unanswered_is_false(capsys):
    assert not check.progress_reward(unanswered)
    assert "not answered yet" in capsys.readouterr().out


# -- 2.2 the one-step target ----------------------------------------------------------------------
def right_target(reward, q_next, depth_next, primitive_next, task, ended, gamma):
    if ended:
        return reward
    channel = 0 if primitive_next == "grasp" else 1
    allowed = small_mask(depth_next, primitive_next, task)
    best = float(q_next[:, channel][:, allowed].max()) if allowed.any() else 0.0
    return reward + gamma * best


def test_the_target_cases_hold_both_tasks_and_trial_ends():
    cases = check.target_cases()
    assert {c.task for c in cases} == {"stack", "row"}
    assert any(c.ended for c in cases) and not all(c.ended for c in cases)


def test_one_step_target_accepts_the_masked_bellman_target(capsys):
    assert check.one_step_target(right_target)
    assert "✓" in capsys.readouterr().out


def test_one_step_target_rejects_no_mask_no_end_and_the_wrong_channel(capsys):
    def unmasked(r, q, d, p, t, e, g):
        return r if e else r + g * float(q[:, 0 if p == "grasp" else 1].max())

    def never_ends(r, q, d, p, t, e, g):
        return right_target(r, q, d, p, t, False, g)

    def other_channel(r, q, d, p, t, e, g):
        return right_target(r, q[:, ::-1], d, p, t, e, g)

    for wrong, why in ((unmasked, "mask"), (never_ends, "y = R"), (other_channel, "channel")):
        assert not check.one_step_target(wrong)
        assert why in capsys.readouterr().out


def test_one_step_target_unanswered_is_false(capsys):
    assert not check.one_step_target(unanswered)
    assert "not answered yet" in capsys.readouterr().out


# -- 2.3 action efficiency --------------------------------------------------------------------------
def test_action_efficiency_accepts_successes_times_six_over_actions(capsys):
    assert check.action_efficiency(lambda trials: 6 * sum(t.success for t in trials) / sum(t.actions for t in trials))
    assert "✓" in capsys.readouterr().out


def test_action_efficiency_rejects_a_mean_over_successful_trials(capsys):
    def per_success(trials):
        wins = [6 / t.actions for t in trials if t.success]
        return float(np.mean(wins)) if wins else 0.0

    assert not check.action_efficiency(per_success)
    assert "failed ones too" in capsys.readouterr().out


def test_action_efficiency_unanswered_is_false(capsys):
    assert not check.action_efficiency(unanswered)
    assert "not answered yet" in capsys.readouterr().out
