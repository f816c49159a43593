"""Pictures of the shifted (simulated) camera (:mod:`lgm_lite.world.domain`, issue 28) for notebook 10.

* :func:`effect_views`: one scene through the training renderer, through each group of effects alone, and
  through the whole shifted camera;
* :func:`show_domains`: the two domains side by side, colour and heightmap;
* :func:`show_effects`: what each group of effects does to the image, the heightmap and, given a masker and a
  command, to the masks it predicts;
* :func:`spotq_transfer_markdown` and :func:`guided_transfer_markdown`: SPOT-Q, then the guided agent (App. B.4),
  through the shifted camera, read from their results files.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from lgm_lite.viz.plots import DPI, overlay_mask, pyplot
from lgm_lite.world.camera import Observation
from lgm_lite.world.domain import LABEL, ShiftedDomain
from lgm_lite.world.scene import BlockWorld

EFFECT_GROUPS: dict[str, tuple[str, ...]] = {
    "depth noise": ("quantisation", "speckle"),
    "holes": ("holes",),
    "plane": ("plane",),
    "colour": ("lighting", "vignetting", "sensor-noise", "blur", "table"),
    "pose (calibrated)": ("pose",),
    "arm": ("arm",),
}
"""The groups of :data:`~lgm_lite.world.domain.EFFECTS` the pictures show one at a time (the per-effect ablation's)."""
HEIGHT_RANGE = (0.0, 0.12)
"""The heightmaps' colour scale (m): three blocks high."""


def effect_views(seed: int, blocks: int = 4, groups: dict[str, tuple[str, ...]] | None = None,
                 calibrate: bool = True) -> dict[str, Observation]:  # fmt: skip
    """Scene ``seed`` as the training renderer sees it (``"sim"``), through each group of effects alone, and
    through the whole shifted camera (``"shifted"``): the same blocks at the same poses, first frame of each.
    ``calibrate=False`` shows the rig's views uncalibrated (:mod:`lgm_lite.world.calibration`)."""
    groups = EFFECT_GROUPS if groups is None else groups
    views = {}
    with BlockWorld(seed=seed, num_blocks=blocks) as world:
        views["sim"] = world.observe()
    for name, effects in {**groups, "shifted": None}.items():
        rig = ShiftedDomain(calibrate=calibrate)
        domain = rig if effects is None else rig.only(effects)
        with BlockWorld(seed=seed, num_blocks=blocks, domain=domain) as world:
            views[name] = world.observe()
    return views


def show_domains(views: dict[str, Observation]) -> Figure:
    """The training renderer's view and the shifted camera's, colour above and heightmap below."""
    fig, axes = pyplot().subplots(2, 2, figsize=(8, 8), dpi=DPI, layout="constrained")
    for j, (name, title) in enumerate((("sim", "training renderer (sim)"), ("shifted", LABEL))):
        axes[0, j].imshow(views[name].color, interpolation="nearest")
        axes[0, j].set_title(title)
        image = axes[1, j].imshow(views[name].depth, cmap="viridis", vmin=HEIGHT_RANGE[0], vmax=HEIGHT_RANGE[1],
                                  interpolation="nearest")  # fmt: skip
        axes[1, j].set_title("heightmap (m)")
    for ax in axes.flat:
        ax.axis("off")
    fig.colorbar(image, ax=axes[1, :], shrink=0.8, label="height above the table (m)")
    return fig


def show_effects(views: dict[str, Observation], masks: dict[str, np.ndarray] | None = None,
                 command: str | None = None) -> Figure:  # fmt: skip
    """One row per view of :func:`effect_views`: colour, heightmap, the heightmap's change from the training
    renderer's (red up, blue down, holes read as down), and, when ``masks`` (view name to a place mask, e.g.
    from :class:`~lgm_lite.guide.maskers.NetworkMasks`) is given, the mask over the colour image."""
    names = [n for n in views if n != "sim"]
    columns = 3 + (masks is not None)
    fig, axes = pyplot().subplots(len(names) + 1, columns, figsize=(2.6 * columns, 2.6 * (len(names) + 1)), dpi=DPI,
                                  layout="constrained", squeeze=False)  # fmt: skip
    sim = views["sim"]
    for i, name in enumerate(["sim", *names]):
        obs = views[name]
        axes[i, 0].imshow(obs.color, interpolation="nearest")
        axes[i, 0].set_ylabel(name, fontsize=9)
        axes[i, 1].imshow(obs.depth, cmap="viridis", vmin=HEIGHT_RANGE[0], vmax=HEIGHT_RANGE[1],
                          interpolation="nearest")  # fmt: skip
        axes[i, 2].imshow(obs.depth - sim.depth, cmap="coolwarm", vmin=-0.02, vmax=0.02, interpolation="nearest")
        if masks is not None:
            overlay_mask(axes[i, 3], obs.color, masks[name] > 0.5)
        for ax in axes[i]:
            ax.set_xticks([])
            ax.set_yticks([])
    titles = ["colour", "heightmap", "height change (±2 cm)", f"place mask: {command}" if command else "place mask"]
    for ax, title in zip(axes[0], titles):
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"One scene through each group of the {LABEL} camera's effects alone", fontsize=10)
    return fig


def block_offsets(views: dict[str, Observation]) -> dict[str, float]:
    """Per view, the median distance (mm) of the blocks' centres from where the training renderer shows them."""
    sim = views["sim"].ids
    out = {}
    for name, obs in views.items():
        gaps = [float(np.linalg.norm(np.argwhere(obs.ids == k).mean(0) - np.argwhere(sim == k).mean(0))) * 2.0
                for k in np.unique(sim[sim >= 0]) if (obs.ids == k).any()]  # fmt: skip
        out[name] = float(np.median(gaps)) if gaps else float("nan")
    return out


def spotq_transfer_markdown(results_dir) -> str:
    """SPOT-Q through the shifted camera, read from the results files ``spotq eval`` wrote: the simulation
    policy on clean images and zero-shot on the shifted camera, each group of effects alone, and the policy
    fine-tuned on the shifted camera. A file that is missing shows as "not run"."""
    import json
    from pathlib import Path

    results_dir = Path(results_dir)

    def cell(name: str) -> str:
        path = results_dir / f"{name}.json"
        if not path.is_file():
            return "not run"
        record = json.loads(path.read_text())
        m = record["metrics"]
        return f"{m['trial_success']:.2f} ({m['trials']} trials, {record['git_commit'][:7]})"

    rows = [("simulation policy, clean images", "spotq_{t}_eval"),
            ("simulation policy, shifted camera (zero-shot)", "spotq_{t}_eval_shifted"),
            *((f"simulation policy, {group} alone", "spotq_{t}_eval_shifted_only_" + effects[0])
              for group, effects in EFFECT_GROUPS.items()),
            ("fine-tuned on the shifted camera (1,500 actions)", "spotq_{t}_shifted_eval")]  # fmt: skip
    lines = ["| SPOT-Q | stacks | rows |", "|---|---|---|"]
    for label, pattern in rows:
        lines.append(f"| {label} | {cell(pattern.format(t='stack'))} | {cell(pattern.format(t='row'))} |")
    return "\n".join(lines)


GUIDED_TRANSFER_BARS = {"stacks": 0.80, "rows": 0.85}
"""App. B.4's bars for the TFMR-guided task success through the shifted camera (issue 28)."""


def _guided_cell(record: dict) -> str:
    m = record["metrics"]
    commit = record["git_commit"][:7]
    return f"{m['task_success']:.2f} ({m['trials']} trials, {m['mean_actions']:.1f} actions, {commit})"


GUIDED_TRANSFER_ROWS = (
    ("TFMR, simulation camera (Table 2)", "table2_{task}_transformer", False),
    ("TFMR, shifted camera, the shipped shifted masker", "guide_shifted_{task}_transformer", True),
    ("TFMR, shifted camera, Table 1's TFMR fine-tuned instead (superseded)",
     "guide_shifted_{task}_transformer_table1_masker", False),
)
"""The rows of :func:`guided_transfer_markdown`: a label, the results file's name and whether the bar applies."""


def guided_transfer_markdown(results_dir) -> str:
    """Table 2's protocol through the shifted camera (``guide --domain shifted``) beside the same agent in
    simulation, read from the files of :data:`GUIDED_TRANSFER_ROWS`, then the demo's stack
    (``demo --domain shifted``, ``demo_shifted.json``). A missing file shows as "not run" (the superseded
    row is left out)."""
    import json
    from pathlib import Path

    results_dir = Path(results_dir)

    def read(name: str) -> dict | None:
        path = results_dir / f"{name}.json"
        return json.loads(path.read_text()) if path.is_file() else None

    lines = ["| task | agent | task success | bar | failures |", "|---|---|---|---|---|"]
    for task in ("stacks", "rows"):
        for label, name, judged in GUIDED_TRANSFER_ROWS:
            record = read(name.format(task=task))
            if record is None and "superseded" in label:
                continue
            bar = f"≥ {GUIDED_TRANSFER_BARS[task]:.2f}" if judged else "-"
            if record is None:
                lines.append(f"| {task} | {label} | not run | {bar} | - |")
                continue
            m = record["metrics"]
            if judged:
                bar += ": met" if m["task_success"] >= GUIDED_TRANSFER_BARS[task] else ": not met"
            causes = ", ".join(f"{k} {v}" for k, v in m["failure_causes"].items() if v) or "none"
            lines.append(f"| {task} | {label} | {_guided_cell(record)} | {bar} | {causes} |")
    demo = read("demo_shifted")
    if demo is not None:
        m = demo["metrics"]
        verdict = "built" if m["success"] else f"not built ({m['failure']})"
        lines += ["", f"The demo's stack through the shifted camera, {', '.join(m['goal'])} from the bottom "
                  f"(scene seed {m['seed']}): {verdict} in {m['actions']} actions; final stack "
                  f"{', '.join(m['final_stack'])} ({demo['git_commit'][:7]})."]  # fmt: skip
    return "\n".join(lines)
