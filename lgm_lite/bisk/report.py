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


CALIBRATION_FILES = {"lgm": "bisk_filter_lgm.json", "paper": "bisk_filter_paper.json",
                     "paper-convention": "bisk_filter_paper-convention.json",
                     "paper-support": "bisk_filter_paper-support.json"}
"""The results of ``bisk filter --calibration C --subset paper-train --results data/results/<file>``, by calibration."""


def _calibration_records(results_dir: Path) -> dict:
    from lgm_lite.provenance import read_results

    records = {}
    for name, file in CALIBRATION_FILES.items():
        path = Path(results_dir) / file
        if path.is_file():
            records[name] = read_results(path)
    return records


def calibration_markdown(results_dir: str | Path) -> str:
    """The filter's calibrations side by side with the paper (App. C.2): the share of each split's single-block
    moves removed, the train agreement with the authors' subset, and the disagreements by reason."""
    from lgm_lite.provenance import short_commit

    records = _calibration_records(Path(results_dir))
    if not records:
        names = " and ".join(CALIBRATION_FILES.values())
        return f"(not yet run: no {names}; `python -m lgm_lite bisk filter --subset paper-train --results ...`)\n"
    names = list(records)
    metrics = {n: r["metrics"] for n, r in records.items()}
    head = " | ".join(f"removed by `{n}`" for n in names)
    lines = [f"| split | usable moves | {head} | removed by the paper |", "|---|---|" + "---|" * len(names) + "---|"]
    for split, paper in BISK_REMOVED.items():
        first = metrics[names[0]].get(split, {})
        cells = " | ".join(f"{metrics[n][split]['removed_fraction']:.2%}" if split in metrics[n] else "-"
                           for n in names)  # fmt: skip
        lines.append(f"| {split} | {first.get('total', '-')} | {cells} | {paper:.2%} |")
    lines += ["", "| calibration | train precision | train recall | train Jaccard | kept / authors' kept / both |",
              "|---|---|---|---|---|"]  # fmt: skip
    for n in names:
        a = metrics[n].get("paper_train", {}).get("agreement")
        if a:
            lines.append(f"| {n} | {a['precision']:.3f} | {a['recall']:.3f} | {a['jaccard']:.3f} | "
                         f"{a['kept']} / {a['paper_kept']} / {a['both_kept']} of {a['usable']} |")  # fmt: skip
    lines += ["", "| calibration | removed here, kept by the authors (our reason) | kept here, removed by the authors "
              "(nearest check) |", "|---|---|---|"]  # fmt: skip
    for n in names:
        d = metrics[n].get("paper_train", {}).get("disagreements")
        if d:
            cells = [", ".join(f"{k} {v}" for k, v in d[side].items()) or "none"
                     for side in ("filter_removes_paper_keeps", "filter_keeps_paper_removes")]  # fmt: skip
            lines.append(f"| {n} | {cells[0]} | {cells[1]} |")
    report = metrics.get("paper", {}).get("paper_train", {})
    if "configurations_with_a_final_move_kept_by_the_authors" in report:
        lines += ["", f"The authors keep a move into the final state in "
                  f"{report['configurations_with_a_final_move_kept_by_the_authors']} of the {report['configurations']} "
                  "train configurations."]  # fmt: skip
    runs = report.get("kept_runs")
    if runs:
        here, theirs, cuts = runs["here"], runs["authors"], runs["cuts"]
        lines += ["", f"Kept moves as a prefix of each configuration's sequence (kept up to the first drop, none "
                  f"after): here in {here['prefix']} of {here['configurations']} train configurations, by the authors "
                  f"in {theirs['prefix']}. Where the kept moves end: the same move count in {cuts['same']}, more kept "
                  f"here in {cuts['more_here']}, fewer in {cuts['fewer_here']}."]  # fmt: skip
    ceiling = report.get("stack_limit_ceiling")
    if ceiling:
        limits = ", ".join(f"{k} in {v}" for k, v in ceiling["limits"].items())
        lines += ["", f"A ceiling, not a filter: the `paper` criteria with the stack limit chosen for each "
                  f"configuration from the authors' labels reach a train Jaccard of "
                  f"{ceiling['agreement']['jaccard']:.3f} (limits: {limits} configurations)."]  # fmt: skip
    replay = report.get("replay")
    if replay:
        alone, both = replay["alone"], replay["with_criteria"]
        lines += ["", f"Sequential replay (`lgm_lite/bisk/replay.py`, each state settled from the one before): "
                  f"alone its best tolerances {alone['best']} give a train Jaccard of "
                  f"{alone['agreement']['jaccard']:.3f}; on top of the `paper` criteria, {both['best']} give "
                  f"{both['agreement']['jaccard']:.3f}."]  # fmt: skip
    fit = report.get("fit")
    if fit:
        lines += ["", f"Grid search on train ({fit['combinations']} combinations of {', '.join(fit['grid'])}): best "
                  f"{fit['best']} (Jaccard {fit['best_agreement']['jaccard']:.3f}); the committed `paper` criteria "
                  f"rank {fit['committed_rank']} (Jaccard {fit['committed_agreement']['jaccard']:.3f})."]  # fmt: skip
        if "profile" in fit:
            lines += ["", "| criterion | values | best train Jaccard at each value (the rest of the grid free) |",
                      "|---|---|---|"]  # fmt: skip
            for name, scores in fit["profile"].items():
                off = "same" if name == "stacked_limit_top" else "off"  # None: as stacked_limit
                values = ", ".join(off if v is None else f"{v:g}" if not isinstance(v, bool) else str(v).lower()
                                   for v in fit["grid"][name])  # fmt: skip
                lines.append(f"| `{name}` | {values} | {', '.join(f'{j:.3f}' for j in scores)} |")
    cross = report.get("cross_validation")
    if cross:
        one, by = cross["one_stack_limit"], cross["stack_limit_by_convention"]
        tops = cross.get("top_convention")
        if tops is not None:
            lines += ["", f"Height conventions (`lgm_lite/bisk/port.py`, `ground_level`): heights are block tops in "
                      f"{tops} of the {cross['configurations']} train configurations, centres in the other "
                      f"{cross['configurations'] - tops}."]  # fmt: skip
        lines += ["", f"Leave one configuration out (`lgm_lite/bisk/calibration.py`, `cross_validate`): the grid "
                  f"fitted on {cross['configurations'] - 1} train configurations judges the last, pooled over all "
                  f"{cross['configurations']}. With one stack limit ({one['combinations']} combinations) the "
                  f"held-out Jaccard is {one['agreement']['jaccard']:.3f}; with a stack limit for each height "
                  f"convention ({by['combinations']}), {by['agreement']['jaccard']:.3f}"]  # fmt: skip
        support = cross.get("with_support_margin")
        lines[-1] += (f"; with the support margin searched as well ({support['combinations']}), "
                      f"{support['agreement']['jaccard']:.3f}." if support else ".")
    lines.append("")
    for n, r in records.items():
        lines.append(f"* {n}: `{r['command']}`, commit `{short_commit(r.get('git_commit', ''))}`, "
                     f"{r['wall_seconds']:.0f} s wall, {r['machine']}.")  # fmt: skip
    return "\n".join(lines) + "\n"
