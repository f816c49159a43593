"""Gymnasium environments of the guided trials (§5.1, App. A.3, App. B.2); docs/envs.md.

Importing this package registers

* ``lgm_lite/GuidedStack-v0``: the guided stacking trial (8 blocks, a goal stack of 4), and
* ``lgm_lite/GuidedRow-v0``: the guided row-making trial (4 blocks, a goal row of 4),

so that ``gymnasium.make("lgm_lite/GuidedStack-v0")`` (keywords: ``language``, ``render_mode``) works after
``import lgm_lite.envs``. The parts:

* :mod:`~lgm_lite.envs.spaces`: the observation (colour, heightmap, command, block held) and the action
  (primitive, rotation, row, col on SPOT-Q's 56 x 56 grid);
* :mod:`~lgm_lite.envs.guided`: :class:`GuidedEnv`, one trial of :func:`lgm_lite.guide.trials.run_guided_trial`
  an action at a time, with SPOT's progress reward;
* :mod:`~lgm_lite.envs.policy`: :class:`GuidedPolicy`, the guided SPOT-Q agent choosing the environments' actions;
* :mod:`~lgm_lite.envs.match`: the check that the agent through the environment plays each trial exactly as
  ``guide`` does (``python -m lgm_lite envs check``), and a random agent's episode.

The environment and policy classes load on first use (they bring torch and PyBullet); registering needs only
gymnasium.
"""

from __future__ import annotations

import gymnasium

ENV_IDS = {"stacks": "lgm_lite/GuidedStack-v0", "rows": "lgm_lite/GuidedRow-v0"}
"""The registered id of each task's environment."""
ENTRY_POINT = "lgm_lite.envs.guided:GuidedEnv"


def register_envs() -> None:
    """Register :data:`ENV_IDS` with gymnasium (once: a second call leaves them as they are)."""
    for task, env_id in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=ENTRY_POINT, kwargs={"task": task})


register_envs()

_LAZY = {"GuidedEnv": "lgm_lite.envs.guided", "GuidedPolicy": "lgm_lite.envs.policy"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'lgm_lite.envs' has no attribute {name!r}")


__all__ = ["ENV_IDS", "GuidedEnv", "GuidedPolicy", "register_envs"]
