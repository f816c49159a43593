"""The guided agent through the environments' API against ``guide``'s own trials (§5.1, Table 2's protocol).

:func:`check_envs` plays each scene seed twice: once as ``python -m lgm_lite guide --task T --model M`` does
(:func:`lgm_lite.guide.trials.run_guided_trial` with a :class:`~lgm_lite.guide.agent.GuidedAgent` in its own
:class:`~lgm_lite.world.scene.BlockWorld`), and once through ``gymnasium.make`` and
:class:`~lgm_lite.envs.policy.GuidedPolicy`, each path with its own world and models. A trial matches when both
end alike (success, actions, failure, grasps, the final stack or row: the whole
:class:`~lgm_lite.guide.trials.TrialResult`) and took the same actions (primitive, pixel, angle) in the same order.
It also runs gymnasium's ``check_env`` on each environment. :func:`random_episode` is a random agent's episode.
"""

from __future__ import annotations

import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import asdict

import numpy as np
from tqdm import tqdm

from lgm_lite.envs import ENV_IDS
from lgm_lite.guide.trials import TASK_BLOCKS

TRIAL_FIELDS = ("success", "actions", "failure", "grasps", "correct_grasps", "final", "commands", "refused", "goal")
"""What both paths must agree on, of each trial's :class:`~lgm_lite.guide.trials.TrialResult`."""


def _action(primitive: str, pixel: Sequence[int], angle: float) -> list:
    return [primitive, int(pixel[0]), int(pixel[1]), round(float(angle), 6)]


def guide_trial(agent, task: str, seed: int, language: str = "template") -> dict:
    """One trial as ``guide`` runs it: its :class:`TrialResult` and the actions the world took."""
    from lgm_lite.guide.trials import run_guided_trial

    taken: list[list] = []
    result = run_guided_trial(agent, task, seed, language=language,
                              on_step=lambda s: taken.append(_action(s.primitive, s.result.pixel, s.result.angle)))
    return {**asdict(result), "taken": taken}


def env_trial(env, policy, seed: int) -> dict:
    """One episode of ``env`` (from ``gymnasium.make``) with ``policy`` choosing: the trial as the environment
    ended it, the actions the world took, the return, and the commands the observations gave."""
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    taken, commands, total = [], [obs["command"]], 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += reward
        if info["moved"]:
            taken.append(_action("grasp" if info["primitive"] == "grasp" else "place", info["pixel"], info["angle"]))
        if terminated or truncated:
            break
        commands.append(obs["command"])
    return {**info["trial"], "taken": taken, "return": total, "terminated": terminated, "truncated": truncated,
            "observed_commands": commands}  # fmt: skip


def compare_trial(guide: dict, env: dict) -> dict:
    """One seed's two trials side by side, and whether they match (module notes)."""
    differ = [k for k in TRIAL_FIELDS if guide[k] != env[k]]
    same_actions = guide["taken"] == env["taken"]
    keep = ("success", "actions", "failure")
    return {"seed": guide["seed"], "matched": not differ and same_actions, "same_actions": same_actions,
            "differ": differ, "guide": {k: guide[k] for k in keep},
            "env": {**{k: env[k] for k in keep}, "return": round(env["return"], 4), "terminated": env["terminated"],
                    "truncated": env["truncated"], "commands": _in_turn(env.get("observed_commands", []))}}  # fmt: skip


def _in_turn(commands: Sequence[str]) -> list[str]:
    """The commands in the order they came, each once per run of turns."""
    return [c for i, c in enumerate(commands) if i == 0 or commands[i - 1] != c]


def check_envs(tasks: Sequence[str] = ("stacks", "rows"), trials: int = 10, seed: int = 0,
               model: str = "transformer", language: str = "template", progress: bool = True,
               env_checks: bool = True) -> dict:  # fmt: skip
    """Scene seeds ``seed .. seed + trials - 1`` of each task, both ways (module notes); plus ``check_env``."""
    out: dict = {"model": model, "language": language, "seed": seed, "trials": trials, "tasks": {}}
    for task in tasks:
        out["tasks"][task] = _check_task(task, trials, seed, model, language, progress)
    if env_checks:
        out["check_env"] = {task: run_check_env(task) for task in tasks}
    out["all_matched"] = all(t["matched"] == t["trials"] for t in out["tasks"].values())
    return out


def _check_task(task: str, trials: int, seed: int, model: str, language: str, progress: bool) -> dict:
    import gymnasium

    from lgm_lite.envs.policy import GuidedPolicy
    from lgm_lite.guide.agent import GuidedAgent, load_policies
    from lgm_lite.guide.maskers import load_mask_source
    from lgm_lite.world.scene import BlockWorld

    seeds = range(seed, seed + trials)
    world = BlockWorld(seed=seed, num_blocks=TASK_BLOCKS[task])
    agent = GuidedAgent(world, load_policies(), load_mask_source(model, world))
    start = time.perf_counter()
    guide = [guide_trial(agent, task, s, language) for s in _bar(seeds, f"guide {task}", progress)]
    guide_seconds = time.perf_counter() - start
    world.close()
    env = gymnasium.make(ENV_IDS[task], language=language)
    env.reset(seed=seed)  # builds the world, which a reference mask source reads
    policy = GuidedPolicy(load_policies(), load_mask_source(model, env.unwrapped.world))
    start = time.perf_counter()
    played = [env_trial(env, policy, s) for s in _bar(seeds, f"env {task}", progress)]
    env_seconds = time.perf_counter() - start
    env.close()
    rows = [compare_trial(g, e) for g, e in zip(guide, played)]
    return {"trials": trials, "matched": sum(r["matched"] for r in rows),
            "same_actions": sum(r["same_actions"] for r in rows),
            "guide_success": sum(g["success"] for g in guide) / trials,
            "env_success": sum(e["success"] for e in played) / trials,
            "env_mean_return": round(float(np.mean([e["return"] for e in played])), 4),
            "guide_seconds": round(guide_seconds, 1), "env_seconds": round(env_seconds, 1),
            "per_trial": rows}  # fmt: skip


def _bar(seeds, label: str, progress: bool):
    return tqdm(seeds, desc=label, unit="trial", disable=not progress, file=sys.stderr)


def run_check_env(task: str, render: bool = True) -> dict:
    """gymnasium's ``check_env`` on ``task``'s environment (its render modes too, unless ``render`` is False):
    whether it passed, and the warnings gymnasium gave."""
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(ENV_IDS[task], render_mode="rgb_array")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped, skip_render_check=not render)
        found = {str(w.message) for w in caught if "gymnasium" in w.filename}
        return {"passed": True, "render_checked": render, "warnings": sorted(found)}
    except (AssertionError, ValueError, RuntimeError, TypeError) as exc:
        return {"passed": False, "error": str(exc).splitlines()[0] if str(exc) else type(exc).__name__}
    finally:
        env.close()


def random_episode(env, seed: int, max_steps: int | None = None) -> dict:
    """A random agent's episode: actions drawn from ``env.action_space`` (seeded by ``seed``) until the episode
    ends or ``max_steps`` actions; the return, the actions that moved something, and how it ended."""
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    total, steps, moved, info_end = 0.0, 0, 0, info
    terminated = truncated = False
    while not (terminated or truncated) and (max_steps is None or steps < max_steps):
        obs, reward, terminated, truncated, info_end = env.step(env.action_space.sample())
        total, steps, moved = total + reward, steps + 1, moved + bool(info_end["moved"])
    return {"seed": seed, "steps": steps, "moved": moved, "return": total, "terminated": terminated,
            "truncated": truncated, "failure": info_end.get("failure"), "goal": info["goal"]}  # fmt: skip
