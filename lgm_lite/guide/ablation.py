"""What each of lgm_lite's fusion additions carries in Table 2 (§5.1, App. B.1): the ablation runs, gathered.

App. B.1's fusion is block selection (grasps, stack places) or a thresholded mask (row places) times SPOT-Q's Q.
lgm_lite adds three rules (:data:`~lgm_lite.guide.fusion.RULES`): the revisit memory, the inner part of the chosen
block's face, and room to finish a row. Each ablation run is Table 2's protocol (100 trials, scene seeds 0-99)
with one rule turned off, written by::

    python -m lgm_lite guide --task T --model M --trials 100 --seed 0 --without R \\
        --results data/results/ablation_T_M_without_R.json

and compared with the cell of Table 2 that has every rule on (``data/results/table2_T_M.json``). Because both
runs use the same scene seeds, a trial can be compared one to one: :func:`ablation_rows` counts the scenes that
turning the rule off lost (won with it, lost without) and gained.

:func:`ablation_rows` gathers the files into table rows (a missing file is listed with the command that makes
it), :func:`ablation_markdown` renders them, :func:`ablation_figure` draws task success per rule turned off, and
:func:`ablation_reading` says in a few sentences what the numbers show. :func:`ceiling_rows` sets the learned
maskers beside the reference masks (perfect *where* for stacks), the ceiling of the fusion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lgm_lite.guide.fusion import RULES
from lgm_lite.provenance import RESULTS_DIR, display_path, read_results

ABLATION_TASKS = ("stacks", "rows")
ABLATION_MODELS = ("reference", "transformer")
"""The masks the ablations were run with: the simulator's reference masks and the shipped TFMR."""
TASK_RULES = {"stacks": ("revisit-memory", "inner-face"), "rows": ("revisit-memory", "inner-face", "row-room")}
"""The rules turned off per task: ``row-room`` acts on row places only."""
TRIALS = 100
SEED = 0
BASELINE = "none"
"""The ``rule`` of a row with every rule on (Table 2's own cell)."""


def ablation_path(task: str, model: str, rule: str, results_dir: str | Path = RESULTS_DIR) -> Path:
    """``results_dir/ablation_{task}_{model}_without_{rule}.json``, or Table 2's cell for ``rule`` ``"none"``."""
    if rule != BASELINE and rule not in RULES:
        raise ValueError(f"unknown fusion rule {rule!r}; expected {BASELINE!r} or one of {', '.join(RULES)}")
    name = f"table2_{task}_{model}.json" if rule == BASELINE else f"ablation_{task}_{model}_without_{rule}.json"
    return Path(results_dir) / name


def ablation_command(task: str, model: str, rule: str) -> str:
    """The command that writes the results file of one ablation (or of Table 2's cell, for ``"none"``)."""
    without = "" if rule == BASELINE else f" --without {rule}"
    path = ablation_path(task, model, rule, "data/results")
    return (f"python -m lgm_lite guide --task {task} --model {model} --trials {TRIALS} --seed {SEED}{without} "
            f"--results {path}")


@dataclass
class AblationRow:
    """One run: which masks, which task, which rule was off, and what it did to task success."""

    model: str
    task: str
    rule: str
    """The rule turned off, or ``"none"`` (every rule on: Table 2's cell)."""
    task_success: float
    change: float | None
    """Task success minus the baseline's (None for the baseline itself, or when the baseline is missing)."""
    main_failure: str
    """The most frequent failure cause and its count, e.g. ``"toppled 12"``, or ``"none"``."""
    trials: int
    lost: int | None = None
    """Scenes won with every rule on and lost with this one off (None when a file lacks per-trial records)."""
    gained: int | None = None
    """Scenes lost with every rule on and won with this one off."""


def main_failure(metrics: dict) -> str:
    """The most frequent failure cause of a run and its count (``"none"`` when every trial succeeded)."""
    causes = {k: int(v) for k, v in metrics.get("failure_causes", {}).items() if v}
    if not causes:
        return "none"
    cause = max(causes, key=lambda k: causes[k])
    return f"{cause} {causes[cause]}"


def _wins(metrics: dict) -> dict[int, bool] | None:
    trials = metrics.get("per_trial")
    return None if not trials else {int(t["seed"]): bool(t["success"]) for t in trials}


def _check(record: dict, path: Path, rule: str) -> dict:
    metrics = record["metrics"]
    without = sorted(metrics.get("without") or [])
    expected = [] if rule == BASELINE else [rule]
    if without != expected:
        raise ValueError(f"{path} was run without {without or 'no rule'}; expected without {expected or 'no rule'}")
    return metrics


def ablation_rows(
    results_dir: str | Path = RESULTS_DIR,
    models: Sequence[str] = ABLATION_MODELS,
    tasks: Sequence[str] = ABLATION_TASKS,
) -> tuple[list[AblationRow], list[dict]]:
    """Every ablation run that exists as a row, baseline first per (model, task); and the files still missing.

    Each missing file is ``{"file": path, "command": the command that writes it}``. A file that was run
    without other rules than its name says raises ``ValueError`` naming it.
    """
    rows: list[AblationRow] = []
    missing: list[dict] = []
    for model in models:
        for task in tasks:
            if task not in TASK_RULES:
                raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASK_RULES)}")
            base_metrics, base_wins = None, None
            for rule in (BASELINE, *TASK_RULES[task]):
                path = ablation_path(task, model, rule, results_dir)
                if not path.is_file():
                    missing.append({"file": display_path(path), "command": ablation_command(task, model, rule)})
                    continue
                metrics = _check(read_results(path), path, rule)
                success = float(metrics["task_success"])
                row = AblationRow(model, task, rule, success, None, main_failure(metrics), int(metrics["trials"]))
                if rule == BASELINE:
                    base_metrics, base_wins = metrics, _wins(metrics)
                elif base_metrics is not None:
                    row.change = success - float(base_metrics["task_success"])
                    wins = _wins(metrics)
                    if wins is not None and base_wins is not None:
                        shared = set(wins) & set(base_wins)
                        row.lost = sum(base_wins[s] and not wins[s] for s in shared)
                        row.gained = sum(wins[s] and not base_wins[s] for s in shared)
                rows.append(row)
    return rows, missing


def _pct(value: float) -> str:
    return f"{100 * value:.0f}%"


def _points(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:+.0f} pts"


def ablation_markdown(rows: Sequence[AblationRow], missing: Sequence[dict] = ()) -> str:
    """The ablation rows as a Markdown table, then the missing files with the commands that make them."""
    from lgm_lite.guide.report import MODEL_LABELS

    lines = ["| masks | task | rule off | trials | task success | change | scenes lost / gained | main failure |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        flips = "-" if r.lost is None else f"{r.lost} / {r.gained}"
        lines.append(f"| {MODEL_LABELS.get(r.model, r.model)} | {r.task} | {r.rule} | {r.trials} | "
                     f"{_pct(r.task_success)} | {_points(r.change)} | {flips} | {r.main_failure} |")  # fmt: skip
    if missing:
        lines += ["", f"Not run yet ({len(missing)} file(s)):", ""]
        lines += [f"* `{m['file']}`: `{m['command']}`" for m in missing]
    return "\n".join(lines)


def ablation_figure(rows: Sequence[AblationRow]):
    """Bars of task success per rule turned off, one panel per task, one bar colour per masks; the baseline
    (every rule on) of each masks as a dashed line. A run not made yet is marked "not run"."""
    from lgm_lite.guide.report import MODEL_LABELS
    from lgm_lite.viz import pyplot

    plt = pyplot()
    tasks = [t for t in ABLATION_TASKS if any(r.task == t for r in rows)] or list(ABLATION_TASKS)
    models = [m for m in ABLATION_MODELS if any(r.model == m for r in rows)] or list(ABLATION_MODELS)
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.2 * len(tasks), 3.6), dpi=90, layout="constrained",
                             squeeze=False)  # fmt: skip
    width = 0.8 / len(models)
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, task in zip(axes[0], tasks):
        rules = TASK_RULES[task]
        for j, model in enumerate(models):
            got = {r.rule: r for r in rows if r.task == task and r.model == model}
            colour = palette[j % len(palette)]
            label = MODEL_LABELS.get(model, model)
            for i, rule in enumerate(rules):
                x = i + (j - (len(models) - 1) / 2) * width
                if rule in got:
                    ax.bar(x, 100 * got[rule].task_success, width, color=colour, label=label if i == 0 else None)
                else:
                    ax.text(x, 2, "not run", rotation=90, ha="center", va="bottom", fontsize=7, color=colour)
            if BASELINE in got:
                ax.axhline(100 * got[BASELINE].task_success, color=colour, linestyle="--", linewidth=1.2,
                           label=f"{label}, every rule on")  # fmt: skip
        ax.set_xticks(range(len(rules)), [f"without\n{r}" for r in rules], fontsize=8)
        ax.set_xlim(-0.5, len(rules) - 0.5)
        ax.set_ylim(0, 135)  # room above 100% for the legend
        ax.set_yticks(range(0, 101, 20))
        ax.set_ylabel("task success (% of 100 trials)", fontsize=8)
        ax.set_xlabel("fusion rule turned off", fontsize=8)
        ax.set_title(f"{task}: one rule off at a time", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", ncol=2)
    return fig


def ablation_reading(rows: Sequence[AblationRow], threshold: float = 0.05) -> str:
    """A few sentences on the rows: per task and masks, which rules carry Table 2 (turning them off costs more
    than ``threshold`` of task success) and which do not; built from the numbers, never typed."""
    from lgm_lite.guide.report import MODEL_LABELS

    sentences = []
    for model in ABLATION_MODELS:
        for task in ABLATION_TASKS:
            runs = [r for r in rows if r.model == model and r.task == task and r.change is not None]
            if not runs:
                continue
            base = next(r for r in rows if r.model == model and r.task == task and r.rule == BASELINE)
            carries = [r for r in runs if r.change <= -threshold]
            rest = [r for r in runs if r.change > -threshold]
            who = f"{MODEL_LABELS.get(model, model)} {task} ({_pct(base.task_success)} with every rule on)"
            parts = [f"without {r.rule} {_pct(r.task_success)} ({_points(r.change)}, mostly {r.main_failure})"
                     for r in sorted(carries, key=lambda r: r.change)]  # fmt: skip
            carry = "this rule carries it" if len(parts) == 1 else "these rules carry it"
            text = f"**{who}**: " + ("; ".join(parts) + f": {carry}" if parts else "no rule carries it alone")
            if rest:
                text += "; within " + f"{100 * threshold:.0f} points without " + ", ".join(r.rule for r in rest)
            sentences.append(text + ".")
    return "\n\n".join(sentences) if sentences else "No ablation run has been made yet (see the commands above)."


def ceiling_rows(results_dir: str | Path = RESULTS_DIR, models: Sequence[str] = ("unet", "transformer"),
                 tasks: Sequence[str] = ABLATION_TASKS) -> list[dict]:  # fmt: skip
    """Table 2's learned maskers beside the reference masks (what the fusion does with perfect *where*):
    per task and model, task success, the reference's, and the gap (None where a file is missing)."""
    out = []
    for task in tasks:
        ceiling = ablation_path(task, "reference", BASELINE, results_dir)
        top = read_results(ceiling)["metrics"] if ceiling.is_file() else None
        for model in models:
            path = ablation_path(task, model, BASELINE, results_dir)
            metrics = read_results(path)["metrics"] if path.is_file() else None
            success = None if metrics is None else float(metrics["task_success"])
            reference = None if top is None else float(top["task_success"])
            gap = None if success is None or reference is None else success - reference
            out.append({"task": task, "model": model, "task_success": success, "reference": reference, "gap": gap,
                        "main_failure": "-" if metrics is None else main_failure(metrics),
                        "reference_failure": "-" if top is None else main_failure(top)})  # fmt: skip
    return out


def ceiling_markdown(rows: Sequence[dict]) -> str:
    """:func:`ceiling_rows` as Markdown."""
    from lgm_lite.guide.report import MODEL_LABELS

    def pct(v: float | None) -> str:
        return "not run" if v is None else _pct(v)

    lines = ["| task | masks | task success | reference masks | gap | main failure | reference's main failure |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['task']} | {MODEL_LABELS.get(r['model'], r['model'])} | {pct(r['task_success'])} | "
                     f"{pct(r['reference'])} | {_points(r['gap'])} | {r['main_failure']} | "
                     f"{r['reference_failure']} |")  # fmt: skip
    return "\n".join(lines)



def unet_tfmr_markdown(results_dir: str | Path = RESULTS_DIR) -> str:
    """UNet beside TFMR, ours and the paper's: Table 1's block accuracy and IES (both trained on both tasks)
    and Table 2's task and colour success, per task; the numbers behind "why our UNet equals our TFMR"."""
    from lgm_lite.paper import PAPER_TABLE1, PAPER_TABLE2

    table1_path = Path(results_dir) / "masker_table1.json"
    table1 = {}
    if table1_path.is_file():
        table1 = {(c["model"], c["train"], c["test"]): c for c in read_results(table1_path)["metrics"]["cells"]}
    lines = ["| task | model | block accuracy (T1) | paper | IES (T1, blocks) | paper | task success (T2) | paper | "
             "colour success (T2) | paper |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for task in ABLATION_TASKS:
        for model, label in (("unet", "UNet"), ("transformer", "TFMR")):
            t1 = table1.get((model, "both", task))
            p1 = PAPER_TABLE1[(model, "both", task)]
            path = ablation_path(task, model, BASELINE, results_dir)
            t2 = read_results(path)["metrics"] if path.is_file() else None
            p2 = PAPER_TABLE2[(task, model)]
            acc = "not run" if t1 is None else f"{t1['block_accuracy']:.3f}"
            ies = "not run" if t1 is None else f"{t1['ies']:.2f}"
            success = "not run" if t2 is None else _pct(t2["task_success"])
            colour = "not run" if t2 is None else _pct(t2["color_success"])
            lines.append(f"| {task} | {label} | {acc} | {p1[0]:.3f} | {ies} | {p1[1]:.1f} | {success} | "
                         f"{_pct(p2[0])} | {colour} | {_pct(p2[1])} |")  # fmt: skip
    return "\n".join(lines)
