"""``python -m lgm_lite demo``: the language-guided demo (§5.1, Fig. 1).

In a seeded scene of eight blocks, the shipped models build a 4-block stack in
a named order from step-by-step commands, ``stack the {goal[i]} block on the
{goal[i-1]} block``: the Transformer masker says where to act, the SPOT-Q
stacking policy (trained without language) how, and Q' = M ⊙ Q picks each
action. It prints every step (command, grasped colour, placed on, success)
and writes under ``./lgm_out/``: ``replay.html``, an offline 3D replay;
``observation.png`` and ``final.png``; and ``step_NN_{grasp,place}.png``, each
step's masks, Q and Q'.

``--command`` (repeatable) replaces the stack with commands in a person's own
words ("put the red one on top of the blue block", "Red beside green!"): the
demo prints what it understood of each (task, block, target) and carries them
out in order, in a scene holding the colours they name.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from lgm_lite.guide.agent import GuidedAgent, Step, load_policies, run_commands, scene_colors_for
from lgm_lite.guide.commands import goal_commands
from lgm_lite.guide.maskers import load_mask_source
from lgm_lite.guide.trials import TASK_BLOCKS, run_guided_trial, trial_goal
from lgm_lite.world.colors import check_colors
from lgm_lite.world.domain import domain_label
from lgm_lite.world.errors import WorldError
from lgm_lite.world.scene import BlockWorld


def _describe(index: int, step: Step) -> str:
    s = step.summary()
    where = f" on {s['placed_on']}" if step.primitive == "place" else ""
    mark = "ok" if s["success"] else "FAILED"
    return f"{index:2d}. [{step.command}] {step.primitive:5s} {s['color'] or 'nothing'}{where}: {mark}"


def demo_scene(seed: int, order: list[str] | None, blocks: int = TASK_BLOCKS["stacks"],
               domain: str = "sim") -> tuple[BlockWorld, list[str]]:  # fmt: skip
    """The demo's world and goal: the named order plus seeded other blocks, or a seeded order of 4, seen
    through the camera ``domain`` (``"sim"`` or ``"shifted"``)."""
    if order is None:
        world = BlockWorld(seed=seed, num_blocks=blocks, domain=domain)
        return world, trial_goal(world, "stacks", seed)
    order = check_colors(order)
    if len(order) < 2:
        raise WorldError(f"--order {','.join(order)} names {len(order)} colour; expected at least 2, bottom to top")
    colors = scene_colors_for(goal_commands("stacks", order), max(blocks, len(order)), seed)
    return BlockWorld(seed=seed, colors=colors, domain=domain), order


def run_demo(
    seed: int = 7,
    order: list[str] | None = None,
    out_dir: Path = Path("lgm_out"),
    as_json: bool = False,
    model: str = "transformer",
    masker: str | Path | None = None,
    blocks: int = TASK_BLOCKS["stacks"],
    commands: list[str] | None = None,
    domain: str = "sim",
) -> dict:
    """Build the stack ``order`` (bottom to top) from commands, or carry out ``commands`` (any words); write the
    replay and PNGs; return a summary. A command that cannot be read raises a one-line ``GuideError``.

    ``domain="shifted"`` is App. B.4's proof of concept: the scene is seen through the shifted (simulated)
    camera of :mod:`lgm_lite.world.domain`, and the checkpoints shipped for it act unless ``masker`` is given."""
    import torch

    from lgm_lite.guide.commands import parse_guide_command
    from lgm_lite.guide.plots import save_fusion_png
    from lgm_lite.viz import ReplayRecorder, save_observation_png

    torch.set_num_threads(1)
    start = time.perf_counter()
    tasks_needed = ("stacks",)
    if commands:
        readings = [parse_guide_command(c) for c in commands]  # refuses before the scene is built
        tasks_needed = tuple(sorted({r[0] for r in readings}))
        world = BlockWorld(seed=seed, colors=scene_colors_for(commands, blocks, seed), domain=domain)
        order = []
    else:
        world, order = demo_scene(seed, order, blocks, domain)
    try:
        agent = GuidedAgent(world, load_policies(tasks_needed=tasks_needed, domain=domain),
                            load_mask_source(model, world, masker, domain))  # fmt: skip
    except BaseException:
        world.close()
        raise
    out_dir.mkdir(parents=True, exist_ok=True)
    png = save_observation_png(world.observe(), out_dir / "observation.png", colors=world.colors)
    goal = f"; goal stack bottom to top: {', '.join(order)}" if order else ""
    print(f"scene seed {seed}: blocks {', '.join(world.colors)}{goal}")
    camera = "" if domain == "sim" else f"; camera: {domain_label(domain)}"
    print(f"masks: {model}; actions: SPOT-Q {' and '.join(tasks_needed)} policy; Q' = M * Q{camera}")
    recorder = ReplayRecorder(world)
    recorder.start()
    steps: list[dict] = []
    mask_pngs: list[str] = []

    def report(step: Step) -> None:
        recorder.record_action(step.result)
        steps.append(step.summary())
        print(_describe(len(steps), step), flush=True)
        path = out_dir / f"step_{len(steps):02d}_{step.primitive}.png"
        if step.fusion is not None:
            mask_pngs.append(str(save_fusion_png(step.observation.color, step.fusion, path, f"{step.command}: "
                                                 f"{step.primitive}")))  # fmt: skip

    if commands:
        return _demo_commands(agent, commands, report, recorder, out_dir, png, mask_pngs, steps, start, as_json,
                              seed, model, domain)  # fmt: skip
    result = run_guided_trial(agent, "stacks", seed, goal=order, on_step=report, reset=False)
    recorder.stop()
    html = recorder.to_html(out_dir / "replay.html", title=f"lgm_lite guided demo, seed {seed}")
    final_png = save_observation_png(world.observe(), out_dir / "final.png", colors=world.colors)
    world.close()
    verdict = "built" if result.success else f"did not build ({result.failure})"
    print(f"the guided policy {verdict} the stack {', '.join(order)} in {result.actions} actions; "
          f"final stack: {', '.join(result.final)}")  # fmt: skip
    print(f"wrote {html}, {png}, {final_png} and {len(mask_pngs)} mask PNGs in {out_dir}")
    summary = {
        "seed": seed,
        "goal": order,
        "model": model,
        "domain": domain_label(domain),
        "success": result.success,
        "failure": result.failure,
        "final_stack": result.final,
        "actions": result.actions,
        "steps": steps,
        "replay": str(html),
        "observation_png": str(png),
        "mask_pngs": mask_pngs,
        "wall_seconds": round(time.perf_counter() - start, 2),
    }
    if as_json:
        sys.stdout.write(json.dumps(summary) + "\n")
    return summary


def _demo_commands(agent, commands, report, recorder, out_dir, png, mask_pngs, steps, start, as_json, seed,
                   model, domain) -> dict:  # fmt: skip
    """The ``--command`` demo: each command's reading, then its actions; the same files as the stack demo."""
    from lgm_lite.viz import save_observation_png

    world = agent.world
    done = []
    for command in commands:
        print(f"{command!r}: understood as {agent.understand(command).describe()}")
        done += run_commands(agent, [command], on_step=report)
    recorder.stop()
    html = recorder.to_html(out_dir / "replay.html", title=f"lgm_lite guided demo, seed {seed}")
    final_png = save_observation_png(world.observe(), out_dir / "final.png", colors=world.colors)
    world.close()
    print("; ".join(f"{r['command']!r}: {'done' if r['done'] else 'not done'}" for r in done))
    print(f"wrote {html}, {png}, {final_png} and {len(mask_pngs)} mask PNGs in {out_dir}")
    summary = {"seed": seed, "model": model, "domain": domain_label(domain), "commands": done,
               "success": all(r["done"] for r in done),
               "steps": steps, "replay": str(html), "observation_png": str(png), "mask_pngs": mask_pngs,
               "wall_seconds": round(time.perf_counter() - start, 2)}  # fmt: skip
    if as_json:
        sys.stdout.write(json.dumps(summary) + "\n")
    return summary
