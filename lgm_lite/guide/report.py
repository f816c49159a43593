"""Table 2 (§5.1) and App. B.3's failure analysis, ours beside the paper's, from ``data/results``.

Each cell is ``data/results/table2_{task}_{model}.json``, written by
``python -m lgm_lite guide --task T --model M --trials 100 --seed S --results ...``.
A cell whose file is missing is shown as not run.
"""

from __future__ import annotations

from pathlib import Path

from lgm_lite.guide import TABLE2_MODELS
from lgm_lite.paper import PAPER_B3_FAILURES, PAPER_B3_WRONG_GRASPS, PAPER_TABLE2
from lgm_lite.provenance import RESULTS_DIR, read_results

MODEL_LABELS = {"rl-only": "RL only", "unet": "UNet", "transformer": "TFMR", "reference": "reference masks"}
TASK_LABELS = {"rows": "Rows", "stacks": "Stacks"}
DIAGNOSTIC_MODELS = ("reference",)
"""Shown under a cell's task when their results file exists: masks computed from the simulator's true poses
(not part of the paper's table); perfect *where* information for stacks, one slot per command for rows."""


def table2_path(task: str, model: str, results_dir: Path = RESULTS_DIR) -> Path:
    return Path(results_dir) / f"table2_{task}_{model}.json"


def load_table2(results_dir: Path = RESULTS_DIR, models=TABLE2_MODELS) -> dict[tuple[str, str], dict]:
    """The results records of every Table 2 cell that has been run, by ``(task, model)``."""
    cells = {}
    for task in TASK_LABELS:
        for model in models:
            path = table2_path(task, model, results_dir)
            if path.is_file():
                cells[(task, model)] = read_results(path)
    return cells


def _pct(value: float | None) -> str:
    return "NaN" if value is None else f"{100 * value:.1f}%"


def _actions(value: float | None) -> str:
    return "NaN" if value is None else f"{value:.1f}"


def _causes(metrics: dict) -> str:
    causes = {k: v for k, v in metrics.get("failure_causes", {}).items() if v}
    return ", ".join(f"{k} {v}" for k, v in causes.items()) or "none"


def table2_markdown(results_dir: Path = RESULTS_DIR, models=TABLE2_MODELS) -> str:
    """Table 2 as Markdown: task success, colour success and mean actions, ours beside the paper's."""
    cells = load_table2(results_dir, models)
    diagnostics = load_table2(results_dir, DIAGNOSTIC_MODELS)
    lines = [
        "| task | model | trials | task % | paper | colour % | paper | actions | paper | failures (ours) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for task, task_label in TASK_LABELS.items():
        for model in (*models, *(m for m in DIAGNOSTIC_MODELS if (task, m) in diagnostics)):
            paper = PAPER_TABLE2.get((task, model), (None, None, None))
            paper_cols = (_pct(paper[0]) if paper[0] is not None else "-", _pct(paper[1]) if paper[1] is not None
                          else "-", _actions(paper[2]) if paper[0] is not None else "-")  # fmt: skip
            record = cells.get((task, model)) or diagnostics.get((task, model))
            if record is None:
                lines.append(f"| {task_label} | {MODEL_LABELS[model]} | not run | - | {paper_cols[0]} | - | "
                             f"{paper_cols[1]} | - | {paper_cols[2]} | - |")  # fmt: skip
                continue
            m = record["metrics"]
            lines.append(
                f"| {task_label} | {MODEL_LABELS[model]} | {m['trials']} | {_pct(m['task_success'])} | {paper_cols[0]} "
                f"| {_pct(m['color_success'])} | {paper_cols[1]} | {_actions(m['mean_actions'])} | {paper_cols[2]} "
                f"| {_causes(m)} |"
            )
    if cells:
        first = next(iter(cells.values()))
        seeds = sorted({r["seed"] for r in cells.values()})
        commits = sorted({r["git_commit"][:12] for r in cells.values()})
        lines.append("")
        lines.append(
            f"Scene seeds {', '.join(str(s) for s in seeds)} (+ trial index) for every cell; commit "
            f"{', '.join(f'`{c}`' for c in commits)}; {first['machine']}; "
            f"{sum(r['wall_seconds'] for r in cells.values()) / 60:.1f} min wall for the "
            f"{len(cells)} cells of the paper's table."
        )
    if diagnostics:
        lines.append("")
        lines.append(
            "*reference masks* (a diagnostic, not in the paper): the §4.1 targets computed from the simulator's "
            "true block poses, one block-sized slot in line with *b*'s row, or beside a lone *b* on its freest "
            "side. For stacks that is perfect *where* information. For rows it is not an upper bound: the slot "
            "beside a lone block is chosen for one block's room, not the whole row's, and when it leaves no room "
            "the row-room rule moves the place to the band beside *b*, as for any masker."
        )
    return "\n".join(lines)


def b3_markdown(results_dir: Path = RESULTS_DIR, task: str = "stacks", model: str = "transformer") -> str:
    """App. B.3's failure shares for one cell (TFMR stacks by default) beside the paper's."""
    path = table2_path(task, model, results_dir)
    if not path.is_file():
        return f"`{path.name}` has not been run yet."
    m = read_results(path)["metrics"]
    failures = m["trials"] - round(m["task_success"] * m["trials"])
    lines = [f"| failure ({failures} failed trials) | ours | paper |", "|---|---|---|"]
    for group, share in m["failure_groups_b3"].items():
        paper = PAPER_B3_FAILURES.get(group)
        lines.append(f"| {group} | {_pct(share) if failures else '-'} | {_pct(paper) if paper is not None else '-'} |")
    wrong = 1 - m["color_success"] if m["successful_grasps"] else None
    paper_wrong = _pct(PAPER_B3_WRONG_GRASPS)
    lines.append(f"| grasps of the wrong block (share of successful grasps) | {_pct(wrong)} | {paper_wrong} |")
    return "\n".join(lines)
