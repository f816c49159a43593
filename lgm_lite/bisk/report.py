"""Table 6 (App. C.2) rendered from ``data/results/bisk_table6.json``, beside the paper's numbers."""

from __future__ import annotations

from pathlib import Path

from lgm_lite.paper import BISK_REMOVED, BISK_TABLE6

RESULTS_NAME = "bisk_table6.json"
ROWS = (
    ("all", "all moves", "bisk"),
    ("single_block", "one block moved (App. C.1)", None),
    ("feasible", "physically feasible", "feasible"),
)
"""(key in our results, label, key in :data:`lgm_lite.paper.BISK_TABLE6` or None)."""


def _cells(row: dict) -> str:
    return f"{row['configs']} | {row['types']:,} | {row['tokens']:,} | {row['utterances']:,} | {row['mean_length']:.1f}"


def table6_markdown(results_dir: str | Path) -> str:
    """Table 6 as markdown: our rows from the results file, the paper's beside them, then the removal per split."""
    from lgm_lite.provenance import read_results, short_commit

    record = read_results(Path(results_dir) / RESULTS_NAME)
    metrics = record["metrics"]
    ours = metrics["table6"]
    lines = ["| data | source | configs | types | tokens | utterances | mean length |", "|---|---|---|---|---|---|---|"]
    for key, label, paper_key in ROWS:
        if key in ours:
            lines.append(f"| {label} | lgm_lite | {_cells(ours[key])} |")
        if paper_key is not None:
            lines.append(f"| {label} | paper | {_cells(BISK_TABLE6[paper_key])} |")
    lines += ["", "| split | usable moves | kept | removed | paper removed |", "|---|---|---|---|---|"]
    for split, figures in metrics.get("filter", {}).items():
        removed = figures["removed_fraction"]
        paper = BISK_REMOVED.get(split)
        paper_text = "-" if paper is None else f"{paper:.2%}"
        lines.append(f"| {split} | {figures['total']} | {figures['kept']} | {removed:.2%} | {paper_text} |")
    commit = short_commit(record.get("git_commit", ""))
    wall = f"{record['wall_seconds']:.0f} s wall"
    lines += ["", f"From `{RESULTS_NAME}`: commit `{commit}`, {wall}, {record['machine']}."]
    return "\n".join(lines) + "\n"
