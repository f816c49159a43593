"""Training curves in Good Robot's style: trial success and action efficiency over a sliding window.

Both are computed over the trials that *started* in the last ``window``
actions: trial success is their share that reached the goal, and action
efficiency is successes x 6 (the ideal actions for a 4-block stack or row)
over the actions those trials took.
"""

from __future__ import annotations

import numpy as np

from lgm_lite.spotq.evaluate import IDEAL_ACTIONS


def sliding_window_curves(summary: dict, window: int = 200, step: int = 50) -> dict[str, np.ndarray]:
    """``{"actions", "trial_success", "action_efficiency"}`` from a training summary (see ``training_summary``)."""
    start = np.asarray(summary["trial_first_action"])
    length = np.asarray(summary["trial_actions"])
    success = np.asarray(summary["trial_success"])
    total = int(summary["actions"])
    xs, rate, eff = [], [], []
    for end in range(window, total + 1, step):
        inside = (start >= end - window) & (start < end)
        if not inside.any():
            continue
        xs.append(end)
        rate.append(success[inside].mean())
        eff.append(success[inside].sum() * IDEAL_ACTIONS / max(int(length[inside].sum()), 1))
    return {"actions": np.asarray(xs), "trial_success": np.asarray(rate), "action_efficiency": np.asarray(eff)}
