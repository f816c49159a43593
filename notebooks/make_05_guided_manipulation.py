# ruff: noqa: E501
"""Writes ``05_guided_manipulation.ipynb`` (outputs cleared): ``python notebooks/make_05_guided_manipulation.py``."""

from pathlib import Path

from _make import write

CELLS = [
    ("md", """# 05 · Guided manipulation: Q' = M ⊙ Q

The paper's payoff (§5.1, App. B.1–B.3). SPOT-Q (notebook 02) learned *how* to grasp and place **without any language**; the masker (notebook 04) predicts *where* a command means to act. Multiplying the two,

$$Q' = \\hat M \\odot Q,$$

lets a person's step-by-step commands, *"stack the red block on the blue block"*, build a stack or a row in a specified colour order with a policy that never saw a word. This notebook takes the fusion apart step by step, gives you a panel to drive it, and compares our Table 2 with the paper's."""),
    ("code", """import numpy as np
import torch
from IPython.display import Markdown, display

import lgm_lite
from lgm_lite.guide.agent import GuidedAgent, load_policies
from lgm_lite.guide.fusion import row_place_band
from lgm_lite.guide.maskers import NetworkMasks, masker_checkpoint
from lgm_lite.guide.plots import fusion_figure
from lgm_lite.guide.report import b3_markdown, table2_markdown
from lgm_lite.guide.trials import evaluate_guided, trial_goal
from lgm_lite.guide.widgets import GuidePanel
from lgm_lite.masker.model import load_masker
from lgm_lite.spotq.segments import segment_blocks
from lgm_lite.viz import MeshcatMirror, overlay_mask, pyplot
from lgm_lite.world import BlockWorld

LEVEL = lgm_lite.run_level()
TRIALS = {"quick": 1, "default": 5, "full": 100}[LEVEL]
torch.set_num_threads(1)
print(f"run level {LEVEL}: {TRIALS} live guided trial(s) per task")"""),
    ("md", """## 1 · The models

Two shipped SPOT-Q policies (stacking and row-making, `data/checkpoints/spotq_{stack,row}.safetensors`) and the guided agent's shipped Transformer masker, trained on both tasks and on templates mixed with paraphrases (`data/checkpoints/masker_transformer_language.safetensors`; notebook 09 tells its story; Table 1's template-only model is `masker_transformer`). If the masker checkpoint is not there (a fresh clone before it was shipped), a tiny stand-in is trained on the spot for a few steps: everything below still runs, but its masks are poor."""),
    ("code", """policies = load_policies()
path, shipped = masker_checkpoint("transformer")
masker, card = load_masker(path)
print("masker:", path, "(shipped)" if shipped else "(a tiny stand-in: the shipped checkpoint is missing)")
print("trained by:", card.get("command", "masker_checkpoint()"), "| tasks:", card.get("tasks"))"""),
    ("md", """## 2 · The fusion, step by step: a grasp

App. B.1: for grasps (and for places when stacking) take the mask's maximum, $s^* = \\arg\\max \\hat M$. The Transformer's reconstruction $R$ copies one value over each patch, so $s^*$ is a whole patch of tied pixels. Intersect it with the **common-sense mask** (only pixels on a block) and keep the **single block** with the highest mask value; $M$ is that block's pixels. Blocks are segmented from the observation alone: connected pixels above the table that share a colour and height."""),
    ("code", """world = BlockWorld(seed=2024, num_blocks=8)
agent = GuidedAgent(world, policies, NetworkMasks(masker))
goal = trial_goal(world, "stacks", 2024)
command = f"stack the {goal[1]} block on the {goal[0]} block"
obs = world.observe()
segments = segment_blocks(obs.color, obs.depth)
fig, axes = pyplot().subplots(1, 2, figsize=(8, 4), layout="constrained")
axes[0].imshow(obs.color)
axes[0].set_title(f"scene: {', '.join(world.colors)}", fontsize=9)
axes[1].imshow(np.where(segments >= 0, segments, np.nan), cmap="tab10", interpolation="nearest")
axes[1].set_title(f"{segments.max() + 1} blocks segmented from colour + height")
for ax in axes:
    ax.axis("off")
print(command)"""),
    ("code", """task, obs, masks, grasp = agent.plan(command)
fusion_figure(obs.color, grasp, title=f"{command!r}: grasp");"""),
    ("md", """From left to right: the masker's probability of *act here*, the common-sense mask, the binary $M$ (one block), SPOT-Q's grasp Q (the best of its 8 rotations at each pixel), and $Q'$ with the chosen action (the red cross). $Q$ can be negative, so $Q'$ is $Q$ inside $M$ and $-\\infty$ outside: the same argmax as $M \\odot Q$ whenever $Q > 0$, and never an action outside $M$. Everything is decided on SPOT-Q's 56 × 56 grid (a cell acts at its centre pixel); the pictures are at 224 × 224."""),
    ("code", """step = agent.step(command)
print(step.primitive, step.result.color, "ok" if step.result.success else "failed")
task, obs, masks, place = agent.plan(command)
fusion_figure(obs.color, place, title=f"{command!r}: place");"""),
    ("md", """The place uses the place mask predicted with the grasp (the masker was trained on the scene before the grasp), with the common-sense mask and segments of the scene as it is now. For a stack place, $M$ keeps the inner part of the target's top face: a block set down on the edge of another falls off."""),
    ("code", """step = agent.step(command)
print(step.primitive, step.result.color, "on", step.placed_on, "ok" if step.result.success else "failed")"""),
    ("md", """## 3 · Rows: a thresholded place mask

For row places App. B.1 simply thresholds the mask. lgm_lite reads the common-sense *empty location* as a spot where a whole block fits: 3.5 to 5 cm from the nearest block (the band SPOT-Q's row policy was trained to place in)."""),
    ("code", """row_world = BlockWorld(seed=2025, num_blocks=4)
row_agent = GuidedAgent(row_world, policies, NetworkMasks(masker))
row_goal = trial_goal(row_world, "rows", 2025)
row_command = f"move the {row_goal[1]} block next to the {row_goal[0]} block"
row_agent.step(row_command)
_, row_obs, row_masks, row_place = row_agent.plan(row_command)
fig = fusion_figure(row_obs.color, row_place, title=f"{row_command!r}: place")
fig, ax = pyplot().subplots(figsize=(3.5, 3.5))
overlay_mask(ax, row_obs.color, row_place_band(row_obs.depth), color="cyan", alpha=0.4)
ax.set_title("where a block fits beside another", fontsize=9)
ax.axis("off");"""),
    ("md", """## 4 · RL only

The paper's baseline: SPOT-Q with all-ones masks, i.e. only its own common-sense mask. It builds *a* stack, but not the one asked for."""),
    ("code", """_, obs, _, rl = GuidedAgent(world, policies, None).plan(command)
fusion_figure(obs.color, rl, title="RL only: place");"""),
    ("md", """## 5 · Drive it yourself

Type a command, or pick a verb and two colours, then **Step** (one grasp or place), **Run** (until the command is done) or **Reset** (a new seeded scene). The meshcat view follows the arm; each step's masks appear below. The buttons call plain methods (`panel.step()`, `panel.run()`, `panel.reset()`), which the cells below also call."""),
    ("code", """panel_world = BlockWorld(seed=2026, num_blocks=8)
mirror = MeshcatMirror(panel_world).attach()
panel = GuidePanel(GuidedAgent(panel_world, policies, NetworkMasks(masker)), task="stacks", seed=2026, mirror=mirror)
panel.widget()"""),
    ("code", """panel.first.value, panel.second.value = panel_world.colors[1], panel_world.colors[0]
print(panel.command())
steps = panel.run()
print(panel.message)"""),
    ("md", """## 6 · Guided trials

§5.1's protocol: stacks start from 8 blocks with a random goal order of 4 of them; rows from 4. The commands come one at a time; a trial succeeds only with the specified order (a row may read backwards: it has no front). It ends at 30 actions or, for stacks, as soon as the goal is out of reach (a wrong block on the stack or on a block still needed, a toppled stack; App. B.2). `python -m lgm_lite guide --task stacks --model transformer --trials 100 --seed 0 --json` runs the full protocol."""),
    ("code", """for task in ("stacks", "rows"):
    trial_world = BlockWorld(seed=3000, num_blocks=8 if task == "stacks" else 4)
    metrics = evaluate_guided(GuidedAgent(trial_world, policies, NetworkMasks(masker)), task, TRIALS, seed=3000)
    print(task, {k: metrics[k] for k in ("task_success", "color_success", "mean_actions", "failure_causes")})
    trial_world.close()"""),
    ("md", """## 7 · Table 2 against the paper

Read from `data/results/table2_{task}_{model}.json`, each written by `python -m lgm_lite guide --task T --model M --trials 100 --seed 0 --results ...` with its command, seed, commit and wall time. The paper's numbers are beside ours. Ours come from a different simulator, robot and much smaller networks (README, "Differences from the paper")."""),
    ("code", """display(Markdown(table2_markdown()))
display(Markdown("**App. B.3, the TFMR stacking failures:**\\n\\n" + b3_markdown()))"""),
    ("code", """mirror.close()
for w in (world, row_world, panel_world):
    w.close()"""),
    ("md", """## What next

* Try a command in your own words in the panel (*"put the red one on top of the blue block"*), or one that cannot be carried out (a colour that is not on the table): the line under the text box says what was understood, or what is wrong, and nothing moves. Notebook **09** is about such commands.
* Run a whole cell of Table 2 from the command line, or `--model reference` for the simulator's own masks: what SPOT-Q and the fusion achieve with perfect masks.
* Notebook **06** asks whether the masker generalises to colour pairs it never saw (Table 3)."""),
]


if __name__ == "__main__":
    write(CELLS, Path(__file__).with_name("05_guided_manipulation.ipynb"))
