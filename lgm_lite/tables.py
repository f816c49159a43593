"""Tables of measured figures, rendered from results files (docs/design.md, "Files").

Every number a table shows is read from ``data/results/*.json`` (the paper's
from :mod:`lgm_lite.paper`); nothing is typed in by hand. :func:`update_readme`
rewrites the marked sections (``<!-- NAME:start -->`` ... ``<!-- NAME:end -->``)
of every page in :data:`PAGES`, the README and ``docs/*.md``, from the same
files, and a test checks that the pages and the results agree.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from lgm_lite.bisk.seeds import seed_means
from lgm_lite.bisk.subsets import DEFAULT_FEASIBLE_SET, results_stem
from lgm_lite.paper import (
    BISK_TABLE6,
    GOOD_ROBOT_SPOTQ,
    PAPER_B3_FAILURES,
    PAPER_TABLE1,
    PAPER_TABLE2,
    PAPER_TABLE3,
    PAPER_TABLE4,
    PAPER_TABLE5,
    PAPER_TABLE7,
    PAPER_TABLE8,
)
from lgm_lite.provenance import REPO_ROOT, RESULTS_DIR, atomic_write_text, read_results, short_commit
from lgm_lite.records import language_guide_record, language_masker_record, row_start_record  # re-exported

README = REPO_ROOT / "README.md"
DOCS = REPO_ROOT / "docs"
PAGES = [README, *sorted(DOCS.glob("*.md"))]
"""Every page whose marked sections :func:`update_readme` renders: the README, then ``docs/*.md``."""

WORLD_BENCH_BARS = [
    # (metric, label, bar as text, test)
    ("oracle_stack_success", "oracle 4-block stack success", ">= 0.95", lambda v: v >= 0.95),
    ("oracle_row_success", "oracle 4-block row success", ">= 0.95", lambda v: v >= 0.95),
    ("grasp_success", "oracle grasp success", ">= 0.97", lambda v: v >= 0.97),
    ("seconds_per_action_median", "s per grasp or place (median, with physics)", "<= 0.15", lambda v: v <= 0.15),
    ("render_ms_median", "ms to render the 224 x 224 observation (median)", "<= 25", lambda v: v <= 25),
    ("peak_rss_mb", "peak resident memory, MB", "<= 1000", lambda v: v <= 1000),
]


def _fmt(value: float) -> str:
    return f"{value:.3f}" if abs(value) < 10 else f"{value:.0f}"


def world_bench_table(results_dir: Path = RESULTS_DIR) -> str:
    """The foundation issue's bars against ``world_bench.json``, as a Markdown table."""
    record = read_results(results_dir / "world_bench.json")
    m = record["metrics"]
    lines = ["| measure | bar | measured | met |", "|---|---|---|---|"]
    for key, label, bar, ok in WORLD_BENCH_BARS:
        lines.append(f"| {label} | {bar} | {_fmt(m[key])} | {'yes' if ok(m[key]) else 'no'} |")
    lines.append("")
    lines.append(
        f"{m['trials']} seeded trials of each task, {m['grasps']} grasps, {m['actions']} actions; "
        f"seed {record['seed']}, commit `{short_commit(record['git_commit'])}`, {record['wall_seconds']:.0f} s wall, "
        f"{record['machine']}."
    )
    return "\n".join(lines)


SPOTQ_EVALS = [
    # (results file, label, bar as text, the paper's / Good Robot's figure)
    ("spotq_stack_eval", "stack, 4 blocks", ">= 0.90", GOOD_ROBOT_SPOTQ["stack"]),
    ("spotq_stack_eval_8blocks", "stack, 8 blocks, goal height 4", "reported", "-"),
    ("spotq_row_eval", "row, 4 blocks", ">= 0.90", GOOD_ROBOT_SPOTQ["row"]),
    ("spotq_stack_eval_plain", "stack, 4 blocks", "reported", "-"),
    ("spotq_stack_eval_8blocks_plain", "stack, 8 blocks, goal height 4", "reported", "-"),
    ("spotq_row_eval_plain", "row, 4 blocks", "reported", "-"),
    ("spotq_row_eval_seed2000", "row, 4 blocks, fresh scenes 2000-2099", "reported", "-"),
    ("spotq_row_eval_seed2000_plain", "row, 4 blocks, fresh scenes 2000-2099", "reported", "-"),
]


def spotq_table(results_dir: Path = RESULTS_DIR) -> str:
    """SPOT-Q under Good Robot's test protocol, from ``spotq_*_eval*.json`` and the training logs.

    The greedy column says whether a choice could repeat itself in a scene seen
    before ("plain", Good Robot's protocol) or not ("loops broken", :mod:`lgm_lite.spotq.revisits`).
    """
    lines = [
        "| policy | greedy | trials | trial success | bar | action efficiency | mean actions | s/action | Good Robot |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    for name, label, bar, paper in SPOTQ_EVALS:
        path = results_dir / f"{name}.json"
        if not path.is_file():
            if not name.endswith(("_plain", "_seed2000")):
                lines.append(f"| {label} | | not yet run | | {bar} | | | | {paper} |")
            continue
        rec = read_results(path)
        m = rec["metrics"]
        greedy = "loops broken" if m.get("break_loops", False) else "plain"
        lines.append(
            f"| {label} | {greedy} | {m['trials']} | {m['trial_success']:.2f} | {bar} | {m['action_efficiency']:.3f} | "
            f"{m['mean_actions']:.1f} | {m['seconds_per_action']:.3f} | {paper} |"
        )
        notes.append(f"`{name}`: seed {rec['seed']}, commit `{short_commit(rec['git_commit'])}`")
    for task in ("stack", "row"):
        path = results_dir / f"spotq_{task}_train.json"
        if path.is_file():
            rec = read_results(path)
            notes.append(
                f"{task} policy trained for {rec['metrics']['actions']} actions in "
                f"{rec['wall_seconds'] / 60:.1f} min (`{rec['command']}`, commit `{short_commit(rec['git_commit'])}`)"
            )
    return "\n".join(lines + [""] + [f"* {n}" for n in notes])


MODEL_LABEL = {"unet": "UNet", "transformer": "TFMR"}
TABLE1_BARS = {("both", "stacks"): (0.95, 0.4), ("both", "rows"): (0.95, 0.6)}
"""TFMR trained on both tasks: (block accuracy at least, IES at most)."""
ROWS_IES_BAR = TABLE1_BARS[("both", "rows")][1]


def _provenance(rec: dict) -> str:
    seed = "" if rec["seed"] is None else f", seed {rec['seed']}"
    return f"`{rec['command']}`{seed}, commit `{short_commit(rec['git_commit'])}`, {rec['machine']}"


def masker_table1(results_dir: Path = RESULTS_DIR) -> str:
    """Table 1 (§5.1) from ``masker_table1.json``: VGP metrics by training and test task, beside the paper's."""
    path = results_dir / "masker_table1.json"
    if not path.is_file():
        return "Table 1 not yet run (`python -m lgm_lite masker table1`)."
    rec = read_results(path)
    cells = rec["metrics"]["cells"]
    lines = ["| model | train | test | block acc. | IES | paper block acc. | paper IES | bar | met | TFMR > UNet |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    unet = {(c["train"], c["test"]): c["block_accuracy"] for c in cells if c["model"] == "unet"}
    for c in cells:
        paper_acc, paper_ies = PAPER_TABLE1[(c["model"], c["train"], c["test"])]
        bar, met, beats = "", "", ""
        if c["model"] == "transformer":
            baseline = unet[(c["train"], c["test"])]
            beats = "yes" if c["block_accuracy"] > baseline else ("tie" if c["block_accuracy"] == baseline else "no")
            if (c["train"], c["test"]) in TABLE1_BARS:
                acc, ies = TABLE1_BARS[(c["train"], c["test"])]
                bar = f"acc >= {acc}, IES <= {ies}"
                met = "yes" if c["block_accuracy"] >= acc and c["ies"] <= ies else "no"
        lines.append(
            f"| {MODEL_LABEL[c['model']]} | {c['train']} | {c['test']} | {c['block_accuracy']:.3f} | {c['ies']:.2f} | "
            f"{paper_acc:.3f} | {paper_ies:.1f} | {bar} | {met} | {beats} |"
        )
    runs = rec["metrics"]["runs"]
    longest = max(runs, key=lambda r: r["seconds"])
    ms = max(c["ms_per_example"] for c in cells if c["model"] == "transformer")
    steps = sorted({r["steps"] for r in runs})
    threads = sorted({r["config"].get("threads", 1) for r in runs})
    each = "one thread" if threads == [1] else f"{'/'.join(map(str, threads))} threads"
    lines += ["", f"* {len(runs)} training runs of {', '.join(map(str, steps))} steps (batch 16), "
              f"{rec['metrics']['jobs']} at a time, {each} each; the whole table took "
              f"{rec['metrics']['table_minutes']:.1f} min; the longest run ({longest['name']}) "
              f"{longest['seconds'] / 60:.1f} min, training and testing.",
              f"* TFMR inference at batch 1: at most {ms:.1f} ms per example.",
              f"* {_provenance(rec)}."]  # fmt: skip
    return "\n".join(lines)


def _facing_centre(sides: dict, context: str) -> str:
    """The share of ``context``'s train places facing the centre in a ``masker row-sides`` record's metrics."""
    facing = sides.get("towards_centre", {}).get("train", {}).get(context)
    return "-" if facing is None else f"{facing:.0%}"


def masker_row_sides(results_dir: Path = RESULTS_DIR) -> str:
    """The rows IES by *b*'s row context, from ``masker_row_sides.json`` (:mod:`lgm_lite.masker.row_sides`)."""
    from lgm_lite.masker.row_sides import CONTEXTS, SIDES

    path = results_dir / "masker_row_sides.json"
    if not path.is_file():
        return "Not yet run (`python -m lgm_lite masker row-sides --results data/results/masker_row_sides.json`)."
    rec = read_results(path)
    m = rec["metrics"]
    lines = [f"| *b* before the move | test examples | IES | on the reference's side | side-blind floor | "
             f"the rule's IES | policy's side in train ({' / '.join(SIDES)}) | train places facing the centre |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for context in CONTEXTS:
        c = m["contexts"].get(context)
        if c is None:
            continue
        sides = m["policy_sides"]["train"].get(context, {})
        counts = " / ".join(str(sides.get(s, 0)) for s in SIDES)
        lines.append(f"| {context} | {c['examples']} | {c['ies']:.2f} | {c['same_side']:.0%} | "
                     f"{c['side_blind_ies']:.2f} | {_rule_cell(c)} | {counts} | "
                     f"{_facing_centre(m, context)} |")  # fmt: skip
    lines += ["", f"* `{Path(m['checkpoint']).stem}` on the rows {m['split']} split: IES {m['ies']:.2f} over "
              f"{m['examples']} examples. Sides are image directions, counted on the unflipped train pairs."]
    if "rule" in m:
        lines.append(f"* {_rule_note(m)}")
    end = m["contexts"].get("end of a row")
    if end:  # the end-of-row IES at which the whole would meet the bar, the other contexts unchanged
        others = sum(c["ies"] * c["examples"] for k, c in m["contexts"].items() if k != "end of a row")
        need = (ROWS_IES_BAR * m["examples"] - others) / end["examples"]
        lines.append(f"* For the rows IES to reach the bar of {ROWS_IES_BAR} with the other contexts as they "
                     f"are, the end-of-row cases would need an IES of at most {need:.2f} (they have {end['ies']:.2f}).")
    lines.append(f"* {_provenance(rec)}.")
    return "\n".join(lines)


ROW_START_LABEL = {"policy": "SPOT-Q's own side (default, the paper's)", "centre": "*b*'s face towards the centre"}
"""How the row-start table names each of :data:`lgm_lite.commands.row_start.ROW_STARTS`."""


def _rule_cell(c: dict, key: str = "rule_ies") -> str:
    """The rule's IES held under ``key`` (a context's ``rule_ies``, a record's ``rule.ies``); "-" in older records."""
    return f"{c[key]:.2f}" if key in c else "-"


def _rule_note(m: dict) -> str:
    """What the rule's IES of a ``masker row-sides`` record is, and its value over the split."""
    alone = ("on *b*'s face towards the centre when *b* stands alone" if m["row_start"] == "centre"
             else "on *b* itself when *b* stands alone, as SPOT-Q's own start names no side")  # fmt: skip
    return (f"The rule's IES: a place {m['rule']['reach_blocks']:.2f} block lengths from *b* (the policy's mean on "
            f"train) away from its neighbour at the end of a row; {alone}; and on *b* itself when *b* has two or "
            f"more neighbours. It is placed exactly, without patches. Over the split: {m['rule']['ies']:.2f}.")


def _context_cell(c: dict | None) -> str:
    return "-" if c is None else f"{c['ies']:.2f} ({c['same_side']:.0%}, {c['examples']})"


def _row_start_runs(results_dir: Path) -> list[tuple[str, dict, dict]]:
    """(start, training record, row-sides record) of every row-start run with both files, start by start, by seed
    (named by :func:`row_start_record`)."""
    from lgm_lite.commands.row_start import ROW_STARTS

    runs = []
    for start in ROW_STARTS:
        trains = [results_dir / f"{row_start_record(start, 0)}_train.json",
                  *results_dir.glob(f"{row_start_record(start, '*')}_train.json")]  # fmt: skip
        found = []
        for train in trains:
            sides = train.with_name(train.name.replace("_train.json", ".json"))
            if train.is_file() and sides.is_file():
                found.append((start, read_results(train), read_results(sides)))
        runs += sorted(found, key=lambda run: run[1]["seed"])
    return runs


def masker_row_start(results_dir: Path = RESULTS_DIR) -> str:
    """The both-task TFMR trained alone on rows recorded with each row start (:mod:`lgm_lite.commands.row_start`).

    Per start and seed, ``masker_row_start_{start}[_seed{S}]_train.json`` (``masker train --results``) gives
    the steps and minutes, and ``masker_row_start_{start}[_seed{S}].json`` (``masker row-sides --results``)
    the rows test IES by *b*'s row context. A start run with several seeds also gets their mean.
    """
    from lgm_lite.masker.row_sides import CONTEXTS

    runs = _row_start_runs(results_dir)
    if not runs:
        return ("Not yet run (per row start: `masker train --train-on both --results "
                "data/results/masker_row_start_START_train.json`, then `masker row-sides --results "
                "data/results/masker_row_start_START.json`).")
    lines = [f"| a row begun beside a lone *b*, on | seed | steps | minutes | rows IES | "
             f"{' | '.join(CONTEXTS)} | lone places facing the centre (train) | the rule's rows IES |",
             "|---|---|---|---|---|" + "---|" * len(CONTEXTS) + "---|---|"]  # fmt: skip
    notes, per_start = [], {}
    for start, train, sides in runs:
        m = sides["metrics"]
        per_start.setdefault(start, []).append(m["ies"])
        lines.append(f"| {ROW_START_LABEL[start]} | {train['seed']} | {train['metrics']['steps']} | "
                     f"{train['metrics']['wall_seconds'] / 60:.1f} | {m['ies']:.2f} | "
                     f"{' | '.join(_context_cell(m['contexts'].get(c)) for c in CONTEXTS)} | "
                     f"{_facing_centre(m, 'alone')} | {_rule_cell(m.get('rule', {}), 'ies')} |")  # fmt: skip
        label = f"{start}, seed {train['seed']}"
        notes += [f"{label}: {_provenance(train)}", f"{label}: {_provenance(sides)}"]
    means = [f"{start} {sum(v) / len(v):.2f} over {len(v)} seeds ({', '.join(f'{x:.2f}' for x in v)})"
             for start, v in per_start.items() if len(v) > 1]  # fmt: skip
    lines += ["", "* Each context: IES (share of places on the reference's side, test examples). "
              f"Bar for the rows IES of the both-task TFMR: at most {ROWS_IES_BAR}."]
    if means:
        lines.append(f"* Mean rows IES: {'; '.join(means)}.")
    lines += ["* Each model is scored on the rows test split of its own recording: the two recordings part "
              "at the first row begun beside a lone block, so their test examples differ.",
              "* The rule's rows IES: the IES of a place that follows the recording's rule exactly, as in the "
              "rows-IES table above. On SPOT-Q's own start the rule names no side for a lone *b*."]
    return "\n".join(lines + [f"* {n}." for n in notes])


def masker_table3(results_dir: Path = RESULTS_DIR) -> str:
    """Table 3 (§4.3) from ``masker_table3.json``: unseen colour pairs against random splits, fold means."""
    path = results_dir / "masker_table3.json"
    if not path.is_file():
        return "Table 3 not yet run (`python -m lgm_lite masker table3`)."
    rec = read_results(path)
    cells = {(c["task"], c["design"]): c for c in rec["metrics"]["cells"]}
    lines = ["| task | split | folds | block acc. | IES | paper block acc. | paper IES |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for task in ("stacks", "rows"):
        for design in ("random", "unseen"):
            c = cells.get((task, design))
            acc, ies = PAPER_TABLE3[(task, design)]
            if c is None:
                lines.append(f"| {task} | {design} | not yet run | | | {acc:.3f} | {ies:.1f} |")
                continue
            lines.append(f"| {task} | {design} | {c['folds']} | {c['block_accuracy']:.3f} | {c['ies']:.2f} | "
                         f"{acc:.3f} | {ies:.1f} |")  # fmt: skip
    notes = []
    for task in ("stacks", "rows"):
        if (task, "random") in cells and (task, "unseen") in cells:
            gap = cells[(task, "random")]["block_accuracy"] - cells[(task, "unseen")]["block_accuracy"]
            side = f"{100 * gap:.1f} points below" if gap >= 0 else f"{-100 * gap:.1f} points above"
            notes.append(f"* {task}: unseen is {side} random (bar: at most 5 below): "
                         f"{'met' if gap <= 0.05 else 'not met'}.")  # fmt: skip
    runs = rec["metrics"]["runs"]
    notes.append(f"* {len(runs)} TFMR runs of {runs[0]['steps']} steps, {rec['metrics']['jobs']} at a time; "
                 f"the whole table took {rec['metrics']['table_minutes']:.1f} min.")  # fmt: skip
    notes.append(f"* {_provenance(rec)}.")
    return "\n".join(lines + [""] + notes)


def guide_ablation(results_dir: Path = RESULTS_DIR) -> str:
    """lgm_lite's fusion rules turned off one at a time on Table 2's protocol (:mod:`lgm_lite.guide.ablation`)."""
    from lgm_lite.guide.ablation import ablation_markdown, ablation_reading, ablation_rows

    rows, missing = ablation_rows(results_dir)
    lines = [ablation_markdown(rows, missing)]
    if rows:
        lines += ["", ablation_reading(rows)]
        commits = sorted({short_commit(read_results(_ablation_file(results_dir, r))["git_commit"]) for r in rows})
        lines += ["", f"Scene seeds 0-99 in every row; commit {', '.join(f'`{c}`' for c in commits)}."]
    return "\n".join(lines)


def _ablation_file(results_dir: Path, row) -> Path:
    from lgm_lite.guide.ablation import ablation_path

    return ablation_path(row.task, row.model, row.rule, results_dir)


def masker_efficiency(results_dir: Path = RESULTS_DIR) -> str:
    """The data-efficiency curve (``masker efficiency``): UNet and TFMR on a share of the training pairs, both tasks'
    test splits, the mean ± standard deviation over seeds."""
    path = results_dir / "masker_efficiency.json"
    if not path.is_file():
        return ("The data-efficiency curve is not yet run "
                "(`python -m lgm_lite masker efficiency --data DIR --steps 400 --jobs 2`).")
    from lgm_lite.masker.plots import efficiency_reading

    rec = read_results(path)
    cells = rec["metrics"]["cells"]
    lines = ["| share of pairs | pairs (rows / stacks) | test | UNet block acc. | TFMR block acc. | UNet IES "
             "| TFMR IES |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    index = {(c["model"], c["fraction"], c["test"]): c for c in cells}
    for fraction in sorted({c["fraction"] for c in cells}):
        for test in ("stacks", "rows"):
            u, t = index.get(("unet", fraction, test)), index.get(("transformer", fraction, test))
            if u is None or t is None:
                continue
            pairs = f"{u['pairs']['rows']} / {u['pairs']['stacks']}"
            lines.append(f"| {100 * fraction:g}% | {pairs} | {test} | {u['block_accuracy']:.3f} ± "
                         f"{u['block_accuracy_std']:.3f} | {t['block_accuracy']:.3f} ± {t['block_accuracy_std']:.3f} | "
                         f"{u['ies']:.2f} ± {u['ies_std']:.2f} | {t['ies']:.2f} ± {t['ies_std']:.2f} |")  # fmt: skip
    runs = rec["metrics"]["runs"]
    seeds = sorted({r["config"]["seed"] for r in runs})
    capped = sum(bool(r.get("capped")) for r in runs)
    lines += ["", efficiency_reading(rec), "",
              f"* {len(runs)} runs of {runs[0]['steps']} steps each (seeds {', '.join(map(str, seeds))}; ± is the "
              f"standard deviation over them), trained on both tasks and tested on each task's test split; "
              f"{capped} stopped early at the time cap.",
              *_efficiency_provenance(rec)]  # fmt: skip
    return "\n".join(lines)


def masker_transfer(results_dir: Path = RESULTS_DIR) -> str:
    """Figure 3 on the shifted (simulated) camera (``masker transfer``): test IES and block accuracy per share of the
    shifted train split, fine-tuned from the simulation TFMR and from scratch, mean ± standard deviation over seeds."""
    path = results_dir / "masker_transfer.json"
    if not path.is_file():
        return ("Figure 3 is not yet run (`python -m lgm_lite masker transfer --data DIR --out RUNDIR`, DIR holding "
                "the `commands build --domain shifted` builds).")  # fmt: skip
    rec = read_results(path)
    m = rec["metrics"]
    index = {(c["mode"], c["fraction"], c["test"]): c for c in m["cells"]}

    def cell(mode: str, fraction: float, test: str) -> str:
        c = index.get((mode, fraction, test))
        if c is None:
            return "-"
        spread = "" if len(c["seeds"]) < 2 else f" ± {c['ies_std']:.2f}"
        return f"{c['ies']:.2f}{spread} ({c['block_accuracy']:.3f})"

    lines = ["| share | pairs (rows / stacks) | rows: fine-tuned | rows: from scratch | stacks: fine-tuned "
             "| stacks: from scratch |", "|---|---|---|---|---|---|"]  # fmt: skip
    for fraction in sorted({c["fraction"] for c in m["cells"]}):
        any_cell = next(c for c in m["cells"] if c["fraction"] == fraction)
        pairs = " / ".join(str(next((c["train_pairs"] for c in m["cells"] if c["fraction"] == fraction
                                     and c["test"] == t), "-")) for t in ("rows", "stacks"))  # fmt: skip
        if any_cell["mode"] == "zero-shot":
            lines.append(f"| 0% (zero-shot) | 0 / 0 | {cell('zero-shot', 0.0, 'rows')} | - | "
                         f"{cell('zero-shot', 0.0, 'stacks')} | - |")  # fmt: skip
            continue
        lines.append(f"| {100 * fraction:g}% | {pairs} | {cell('finetune', fraction, 'rows')} | "
                     f"{cell('scratch', fraction, 'rows')} | {cell('finetune', fraction, 'stacks')} | "
                     f"{cell('scratch', fraction, 'stacks')} |")  # fmt: skip
    sim = m.get("pretrained_sim_test") or {}
    bar = m.get("bar_30pct") or {}
    points = m["points"]
    lines += ["", "Each cell: test IES in blocks (lower is better) ± the standard deviation over seeds, and block "
              f"accuracy in brackets, on the {m['domain']} test split. The simulation TFMR on clean simulated "
              "images: " + ", ".join(f"{t} IES {v['ies']:.2f}" for t, v in sim.items()) + ".", "",
              "* The bar (fine-tuned on 30%, IES within 0.2 of the clean-image IES), against the card's own "
              "simulation test split: " + "; ".join(
                  f"{t} {v['shifted_ies']:.2f} against {v['sim_ies']:.2f}, gap {v['gap']:+.2f}, "
                  f"{'met' if v['met'] else 'not met'}" for t, v in bar.items()) + ".",
              *_twin_bar_line(bar),
              f"* {len(points)} points of {max(p['steps'] for p in points)} steps, seeds "
              f"{', '.join(map(str, sorted({p['seed'] for p in points})))}; the slowest took "
              f"{m['point_seconds_max'] / 60:.1f} min; {sum(bool(p.get('capped')) for p in points)} hit the 5-min cap; "
              "trained at commit " + ", ".join(sorted({str(p.get("git_commit") or "not recorded")[:12]
                                                      for p in points})) + ".",
              f"* {_provenance(rec)}; {rec['wall_seconds'] / 60:.0f} min for this call "
              f"({m['reused']} points reused from earlier calls, {m['sweep_seconds_sum'] / 60:.0f} min of points "
              "in all)."]  # fmt: skip
    return "\n".join(lines)


def _clean_ies(entry: dict) -> str:
    """The clean-image IES of a bar entry: the card's, and the clean twin's when there is one."""
    twin = f", same scenes {entry['twin_ies']:.2f}" if "twin_ies" in entry else ""
    return f"{entry['sim_ies']:.2f}{twin}"


def _twin_bar_line(bar: dict) -> list[str]:
    """The bar against the clean twin: the shifted test scenes rebuilt and seen by the training renderer."""
    if not any("twin_ies" in v for v in bar.values()):
        return []
    return ["* The same bar against the clean twin (the very test scenes, rebuilt from their poses and seen by the "
            "training renderer, so that only the camera differs): " + "; ".join(
                f"{t} {v['shifted_ies']:.2f} against {v['twin_ies']:.2f}, gap {v['twin_gap']:+.2f}, "
                f"{'met' if v['twin_met'] else 'not met'}" for t, v in bar.items() if "twin_ies" in v) + "."]


def _guided_shifted() -> str:
    """The guided agent through the shifted (simulated) camera (App. B.4; ``viz.domains.guided_transfer_markdown``)."""
    from lgm_lite.viz.domains import guided_transfer_markdown

    return guided_transfer_markdown(RESULTS_DIR)


def _spotq_shifted() -> str:
    """SPOT-Q through the shifted (simulated) camera (:func:`lgm_lite.viz.domains.spotq_transfer_markdown`)."""
    from lgm_lite.viz.domains import spotq_transfer_markdown

    return spotq_transfer_markdown(RESULTS_DIR)


def _efficiency_provenance(rec: dict) -> list[str]:
    """The curve's provenance: one line, or with ``--extend`` one line per earlier record whose runs it took over."""
    parts = rec["metrics"].get("extends", [])
    if not parts:
        return [f"* {_provenance(rec)}; {rec['metrics']['table_minutes']:.0f} min for the whole curve."]
    lines = [f"* Assembled by {_provenance(rec)} from the runs of {len(parts)} earlier records (`--extend`):"]
    for part in parts:
        lines.append(f"  * {len(part['runs'])} runs: `{part['command']}`, commit `{short_commit(part['git_commit'])}`, "
                     f"{part['wall_seconds'] / 60:.0f} min")  # fmt: skip
    fresh = len(rec["metrics"]["runs"]) - sum(len(p["runs"]) for p in parts)
    if fresh:
        lines.append(f"  * {fresh} runs trained by the assembling command itself, "
                     f"{rec['metrics']['table_minutes']:.0f} min")  # fmt: skip
    return lines


def notebook_times_table(results_dir: Path = RESULTS_DIR) -> str:
    """Each notebook's measured time at the default level (``notebooks time``), from a warm and an empty cache,
    against issue 26's bars (5 min warm, 12 min empty, each; 25 min warm for 01-08 together)."""
    path = results_dir / "notebook_times.json"
    if not path.is_file():
        return "Not measured yet (`python -m lgm_lite notebooks time`, then `--empty-cache`)."
    rec = read_results(path)
    lines = ["| notebook | warm cache | empty cache (in order) | within 5 / 12 min | commits |",
             "|---|---|---|---|---|"]
    warm_total = 0.0
    for name, entry in rec["metrics"]["notebooks"].items():
        warm, empty = entry.get("warm"), entry.get("empty")
        within = [("yes" if e["passed"] and e["seconds"] <= bar * 60 else "**no**") if e else "—"
                  for e, bar in ((warm, 5), (empty, 12))]  # fmt: skip
        commits = sorted({short_commit(e.get("git_commit", rec["git_commit"]))[:7] for e in (warm, empty) if e})
        lines.append(f"| `{name}` | {_minutes(warm)} | {_minutes(empty)} | {' / '.join(within)} "
                     f"| {', '.join(commits)} |")  # fmt: skip
        if warm and name[:2] <= "08":
            warm_total += warm["seconds"]
    machines = sorted({e.get("machine", rec["machine"]) for entry in rec["metrics"]["notebooks"].values()
                       for e in entry.values()})  # fmt: skip
    lines += ["", f"Notebooks 01-08 from a warm cache: {warm_total / 60:.1f} min together (bar 25). Measured one "
              f"notebook at a time in a fresh kernel on {' and on '.join(machines)} (each notebook's opening line "
              "names its own); the empty cache is one new folder shared by the notebooks in order, as on a fresh "
              "machine (`data/results/notebook_times.json`)."]  # fmt: skip
    return "\n".join(lines)


def _minutes(entry: dict | None) -> str:
    return "—" if entry is None else f"{entry['seconds'] / 60:.1f} min" + ("" if entry["passed"] else " FAILED")


EMBED_LABEL = {"static": "GloVe → MiniLM static", "contextual": "BERT → MiniLM contextual", "learned": "learned"}


def _guide(name: str) -> str:
    from lgm_lite.guide import report

    return getattr(report, name)(RESULTS_DIR)


def _bisk_table6() -> str:
    from lgm_lite.bisk.report import table6_markdown

    return table6_markdown(RESULTS_DIR)


def _bisk_calibration() -> str:
    from lgm_lite.bisk.report import calibration_markdown

    return calibration_markdown(RESULTS_DIR)


def _bisk_cells(results_dir: Path, feasible: bool,
                feasible_set: str = DEFAULT_FEASIBLE_SET) -> tuple[list[dict], dict | None]:  # fmt: skip
    """The cells of a grid's results file (:func:`~lgm_lite.bisk.subsets.results_stem`: Table 7's, or the Table 8
    file of ``feasible_set``) over their seeds (:func:`~lgm_lite.bisk.seeds.seed_means`), and the file's record."""
    path = results_dir / f"{results_stem(feasible, feasible_set)}.json"
    if not path.is_file():
        return [], None
    rec = read_results(path)
    return seed_means(rec["metrics"]["cells"]), rec


def _feasible_subsets(rec: dict | None) -> str:
    """Which calibrations of the feasibility filter a Table 8 file's cells were trained on (issue 30): a cell
    records its ``feasible_set``; one without it predates the calibrated filter and used the first, ``lgm``."""
    if rec is None:
        return "-"
    sets = sorted({cell.get("feasible_set", "lgm") for cell in rec["metrics"]["cells"]})
    return ", ".join(f"`{name}`" for name in sets)


def _bisk_footer(cells: list[dict], rec: dict) -> str:
    """Where a merged grid file's cells came from: each ``bisk grid`` run adds or replaces its own cells."""
    commits = sorted({short_commit(r["git_commit"]) for c in cells for r in c["seed_runs"]})
    return (f"cells merged from `bisk grid` runs (each cell's steps and minutes are in Tables 7-8) at commit "
            f"{', '.join(f'`{c}`' for c in commits)}; the latest: {_provenance(rec)}")  # fmt: skip


def _cell_key(c: dict) -> tuple:
    return (c["model"], c["embed"], c["reconstruction"], c["input"], c["patch"])


def _recipe(c: dict) -> str:
    """The cell's training recipe (:data:`~lgm_lite.bisk.training.RECIPES`); cells run before recipes: paper."""
    return c.get("recipe", "paper")


def _recipe_note(c: dict, form: str = " ({} recipe)") -> str:
    """``form`` filled with the cell's recipe, or nothing for the paper's: how a table marks lgm_lite's cells."""
    return "" if _recipe(c) == "paper" else form.format(_recipe(c))


def _threads(c: dict) -> int:
    """The CPU threads a cell trained with; cells run before they were recorded always had one (``run_grid`` then)."""
    return int(c.get("threads", 1))


def _over_seeds(c: dict, key: str, spec: str) -> str:
    """A test figure of a :func:`~lgm_lite.bisk.seeds.seed_mean` cell: the mean over its seeds, and where
    there are several, each seed's figure after it."""
    mean = format(c["test"][key], spec)
    if len(c["seed_runs"]) == 1:
        return mean
    return f"{mean} ({len(c['seed_runs'])} seeds: {_per_seed(c, lambda r: format(r['test'][key], spec))})"


def _per_seed(c: dict, figure: Callable[[dict], object]) -> str:
    """``figure`` of each seed's run of a cell, comma-separated: steps, minutes and threads in Tables 7-8."""
    return ", ".join(str(figure(r)) for r in c["seed_runs"])


def bisk_grid_table(results_dir: Path = RESULTS_DIR, feasible: bool = False,
                    feasible_set: str = DEFAULT_FEASIBLE_SET) -> str:  # fmt: skip
    """Table 7 (full data) or Table 8 (on ``feasible_set``): every cell of the grid, run or not yet run, then the
    cells run with lgm_lite's recipe, each beside the paper's figures for the same cell."""
    paper = PAPER_TABLE8 if feasible else PAPER_TABLE7
    cells, rec = _bisk_cells(results_dir, feasible, feasible_set)
    ours = {_cell_key(c): c for c in cells if _recipe(c) == "paper"}
    lines = ["| model | embedding | recon. loss | input | k | block acc. | IES | steps | minutes | threads "
             "| paper block acc. | paper IES |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    rows = [(key, ours.get(key), "") for key in paper]
    rows += [(_cell_key(c), c, _recipe_note(c)) for c in cells if _recipe(c) != "paper"]
    for key, c, label in rows:
        model, embed, recon, inp, k = key
        acc, ies = paper[key]
        got = (f"{_over_seeds(c, 'block_accuracy', '.3f')} | {_over_seeds(c, 'ies', '.2f')} | "
               f"{_per_seed(c, lambda r: r['steps'])} | {_per_seed(c, lambda r: format(r['seconds'] / 60, '.1f'))} | "
               f"{_per_seed(c, _threads)}" if c else "not yet run | | | | ")  # fmt: skip
        lines.append(f"| {MODEL_LABEL[model]}{label} | {EMBED_LABEL[embed]} | {'yes' if recon else 'no'} | {inp} | "
                     f"{k} | {got} | {acc:.3f} | {ies:.1f} |")  # fmt: skip
    if rec is not None:
        extra = Counter(_recipe(c) for c in cells if _recipe(c) != "paper")
        recipes = (", and " + ", ".join(f"{n} with the {r} recipe" for r, n in extra.items())
                   + " (see the notes under the comparison)") if extra else ""  # fmt: skip
        lines += ["", f"* {len(ours)} of {len(paper)} cells run{recipes}; {_bisk_footer(cells, rec)}.",
                  *_seeds_note(cells)]
    return "\n".join(lines)


def _seeds_note(cells: list[dict]) -> list[str]:
    """How a table shows a cell with several seeds, when one of ``cells`` (:func:`seed_means`) has them."""
    if all(len(c["seed_runs"]) == 1 for c in cells):
        return []
    return ["* A cell run with several seeds shows the mean of its test figures, then each seed's (steps, minutes "
            "and threads per seed); Tables 4-5 and the comparison choose a cell on its first seed's dev figures "
            "(`lgm_lite.bisk.seeds`)."]  # fmt: skip


def _best(cells: list[dict], **match) -> dict | None:
    """The cell with the best dev block accuracy (then dev IES) among those matching ``match``; for a
    :func:`~lgm_lite.bisk.seeds.seed_mean` cell, those of its first seed."""
    pool = [c for c in cells if all(c[k] == v for k, v in match.items())]
    return max(pool, key=lambda c: (c["dev_block_accuracy"], -c["dev_ies"]), default=None)


def _best_summary(c: dict | None) -> str:
    """``k | block acc. | IES`` of a best cell for Tables 4 and 5; a cell of the lgm recipe says so beside k."""
    if c is None:
        return "not yet run | | "
    return f"{c['patch']}{_recipe_note(c)} | {_over_seeds(c, 'block_accuracy', '.3f')} | {_over_seeds(c, 'ies', '.2f')}"


def bisk_table4(results_dir: Path = RESULTS_DIR) -> str:
    """Table 4 (§5.2): per model, embedding and input, the cell best on dev, its test metrics, full data."""
    cells, rec = _bisk_cells(results_dir, False)
    lines = ["| model | input | k | block acc. | IES | paper k | paper block acc. | paper IES |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for (model, embed, inp), (pk, acc, ies) in PAPER_TABLE4.items():
        c = _best(cells, model=model, embed=embed, input=inp)
        got = _best_summary(c)
        lines.append(f"| {MODEL_LABEL[model]} + {EMBED_LABEL[embed]} | {inp} | {got} | {pk} | {acc:.3f} | {ies:.1f} |")
    if rec is not None:
        lines += ["", "* Best = highest dev block accuracy (then dev IES) among the cells run; test metrics shown.",
                  *_seeds_note(cells), f"* {_bisk_footer(cells, rec)}."]  # fmt: skip
    return "\n".join(lines)


def _beside_paper(results_dir: Path, subset: str, label: str, note: str) -> str:
    """Each cell trained on feasible set ``subset`` beside the same cell (model, embedding, loss, input, k, recipe)
    trained on the first calibrated criteria's (``paper``), its columns headed ``label``."""
    theirs, rec = _bisk_cells(results_dir, True, subset)
    if rec is None:
        flag = "--subset paper-train" if subset == "paper-train" else f"--feasible --calibration {subset}"
        return (f"(not yet run: no {results_stem(True, subset)}.json; `python -m lgm_lite bisk grid {flag} "
                "--only CELL ...`)")  # fmt: skip
    ours = {(_cell_key(c), _recipe(c)): c for c in _bisk_cells(results_dir, True, "paper")[0]}
    lines = [f"| model | embedding | recon. loss | input | k | recipe | block acc. (`paper`) | IES (`paper`) | "
             f"block acc. ({label}) | IES ({label}) | steps (`paper`; {label}) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for c in theirs:
        model, embed, recon, inp, k = _cell_key(c)
        mine = ours.get((_cell_key(c), _recipe(c)))
        left = (f"{_over_seeds(mine, 'block_accuracy', '.3f')} | {_over_seeds(mine, 'ies', '.2f')}" if mine
                else "not yet run | ")  # fmt: skip
        steps = f"{_per_seed(mine, lambda r: r['steps']) if mine else '-'}; {_per_seed(c, lambda r: r['steps'])}"
        lines.append(f"| {MODEL_LABEL[model]} | {EMBED_LABEL[embed]} | {'yes' if recon else 'no'} | {inp} | {k} | "
                     f"{_recipe(c)} | {left} | {_over_seeds(c, 'block_accuracy', '.3f')} | "
                     f"{_over_seeds(c, 'ies', '.2f')} | {steps} |")  # fmt: skip
    lines += ["", f"* {note}", f"* {label[0].upper() + label[1:]} cells: {_bisk_footer(theirs, rec)}.",
              *_seeds_note(theirs)]  # fmt: skip
    return "\n".join(lines)


def bisk_train_subsets(results_dir: Path = RESULTS_DIR) -> str:
    """Issue 30: each cell trained on the authors' own train subset (``paper-train``) beside the same cell trained
    on the calibrated filter's train split (``paper``). Both are chosen on, and tested on, the calibrated filter's
    dev and test splits, so only the training moves differ."""
    return _beside_paper(results_dir, "paper-train", "authors' train",
                         "Both columns are chosen on, and tested on, the `paper` dev and test splits: only the "
                         "train moves differ.")  # fmt: skip


def bisk_convention_subset(results_dir: Path = RESULTS_DIR) -> str:
    """Issue 30: each cell trained, chosen and tested on the ``paper-convention`` subset (a stack limit for each
    height convention) beside the same cell on the ``paper`` subset: each column on its own splits."""
    return _beside_paper(results_dir, "paper-convention", "`paper-convention`",
                         "Each column is trained, chosen on dev and tested on its own subset's splits, so the two "
                         "are on different test sets.")  # fmt: skip


def bisk_support_subset(results_dir: Path = RESULTS_DIR) -> str:
    """Issue 30: each cell trained, chosen and tested on the ``paper-support`` subset (``paper-convention`` with the
    static support check) beside the same cell on the ``paper`` subset: each column on its own splits."""
    return _beside_paper(results_dir, "paper-support", "`paper-support`",
                         "Each column is trained, chosen on dev and tested on its own subset's splits, so the two "
                         "are on different test sets; `paper-support`'s dev and test splits are "
                         "`paper-convention`'s.")  # fmt: skip


TABLE5_SUBSETS = (DEFAULT_FEASIBLE_SET, "paper", "lgm")
"""The feasible subsets Table 5 shows side by side (:data:`~lgm_lite.bisk.subsets.FEASIBLE_SETS`): the default
(``paper-support``), the first calibrated criteria (``paper``), then the first tolerances (``lgm``; issue 30)."""


def bisk_table5(results_dir: Path = RESULTS_DIR) -> str:
    """Table 5 (§5.2): image input on the physically feasible subset, best on dev per model and embedding, on
    each of :data:`TABLE5_SUBSETS` (its own cells, chosen on its own dev split), beside the paper's."""
    subsets = {name: _bisk_cells(results_dir, True, name) for name in TABLE5_SUBSETS}
    heads = " | ".join(f"k (`{n}`) | block acc. (`{n}`) | IES (`{n}`)" for n in subsets)
    lines = [f"| model | {heads} | paper k | paper block acc. | paper IES |",
             "|---|" + "---|---|---|" * len(subsets) + "---|---|---|"]  # fmt: skip
    for (model, embed), (pk, acc, ies) in PAPER_TABLE5.items():
        got = " | ".join(_best_summary(_best(cells, model=model, embed=embed, input="image"))
                         for cells, _ in subsets.values())  # fmt: skip
        lines.append(f"| {MODEL_LABEL[model]} + {EMBED_LABEL[embed]} | {got} | {pk} | {acc:.3f} | {ies:.1f} |")
    notes = [f"* `{name}` subset: {_bisk_footer(cells, rec)}." for name, (cells, rec) in subsets.items() if rec]
    if notes:
        lines += ["", *_seeds_note([c for cells, _ in subsets.values() for c in cells]), *notes]
    return "\n".join(lines)


def _cell_summary(c: dict | None) -> str:
    if c is None:
        return "not yet run | | "
    k = f"k = {c['patch']}, " if c["model"] == "transformer" else ""
    return (f"{EMBED_LABEL[c['embed']].split(' → ')[-1]}, {k}{'recon' if c['reconstruction'] else 'no recon'}"
            f"{_recipe_note(c, ', {} recipe')} | "
            f"{_over_seeds(c, 'block_accuracy', '.3f')} | {_over_seeds(c, 'ies', '.2f')}")  # fmt: skip


def bisk_tfmr_vs_unet(results_dir: Path = RESULTS_DIR) -> str:
    """Issue 7's comparison: per data and input, the UNet and the TFMR cell best on dev, and their test figures."""
    lines = ["| data | input | UNet cell | UNet block acc. | UNet IES | TFMR cell | TFMR block acc. | TFMR IES "
             "| TFMR ahead |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    both = []
    for feasible, subset in ((False, "paper"), *((True, name) for name in TABLE5_SUBSETS)):
        cells, _ = _bisk_cells(results_dir, feasible, subset)
        both += cells
        data = f"feasible (`{subset}`)" if feasible else "full"
        for inp in ("state", "image"):
            unet, tfmr = (_best(cells, model=m, input=inp) for m in ("unet", "transformer"))
            ahead = "" if unet is None or tfmr is None else (
                "yes" if tfmr["test"]["block_accuracy"] > unet["test"]["block_accuracy"] else "no")  # fmt: skip
            lines.append(f"| {data} | {inp} | {_cell_summary(unet)} | {_cell_summary(tfmr)} | {ahead} |")
    files = ", ".join(f"`{results_stem(True, n)}.json` (`{n}`)" for n in TABLE5_SUBSETS)
    lines += ["", "* Each model's cell with the highest dev block accuracy (then dev IES), over embeddings, k, "
              "the reconstruction loss and the recipe, among the cells run; test metrics shown, and TFMR ahead "
              "when its mean over seeds is higher.", *_seeds_note(both), "* From "
              f"`bisk_table7.json` and {files} (provenance under Tables 4 and 5)."]  # fmt: skip
    return "\n".join(lines)


def bisk_role_probe(results_dir: Path = RESULTS_DIR) -> str:
    """Per MiniLM layer, the dev share of commands whose moved block the role probe scores highest
    (:mod:`lgm_lite.masker.role_probe`), from ``bisk_role_probe.json``."""
    path = results_dir / "bisk_role_probe.json"
    if not path.is_file():
        return "Not yet run (`python -m lgm_lite bisk probe`)."
    rec = read_results(path)
    m = rec["metrics"]
    accs = m["dev_accuracy_by_layer"]
    labels = ["input embeddings" if i == 0 else f"layer {i}" + (" (last)" if i == len(accs) - 1 else "")
              for i in range(len(accs))]  # fmt: skip
    lines = ["| MiniLM states | moved block scored highest (dev) |", "|---|---|"]
    lines += [f"| {label}{' **best**' if i == m['best_layer'] else ''} | {a:.3f} |"
              for i, (label, a) in enumerate(zip(labels, accs))]  # fmt: skip
    lines += ["", f"* {m['dev_commands']} dev commands that name two or more blocks, the moved one among them; "
              f"the probe is fit on {m['train_commands']} such train commands. Naming the first block mentioned "
              f"scores {m['first_named_baseline']:.3f}.", f"* {_provenance(rec)}."]  # fmt: skip
    return "\n".join(lines)


LANGUAGE_ORDER = ("template", "seen", "heldout", "side")
LANGUAGE_LABEL = {"template": "templates", "seen": "seen paraphrases", "heldout": "held-out paraphrases",
                  "side": "side commands (rows)"}  # fmt: skip
LANGUAGE_BARS = {"heldout_block_accuracy": 0.97, "side_rows_ies": 0.45, "guide_heldout_task": 0.90,
                 "guide_heldout_color": 0.98, "guide_heldout_refused": 0.02}  # fmt: skip
"""Issue 24's bars: held-out block accuracy, the side split's rows IES, guided held-out TFMR trials."""
GUIDE_MODEL_LABEL = {"transformer": "TFMR", "unet": "UNet", "rl-only": "RL only"}


def _read(results_dir: Path, name: str) -> dict | None:
    path = results_dir / f"{name}.json"
    return read_results(path) if path.is_file() else None


def language_masker_table(results_dir: Path = RESULTS_DIR) -> str:
    """Block accuracy / IES of the shipped maskers on the test pairs, per language split and task."""
    lines = ["| test commands | TFMR stacks | TFMR rows | UNet stacks | UNet rows |", "|---|---|---|---|---|"]
    recs = []
    for language in LANGUAGE_ORDER:
        cells = []
        for model in ("transformer", "unet"):
            rec = _read(results_dir, language_masker_record(model, language))
            recs += [rec] if rec else []
            per = (rec or {}).get("metrics", {}).get("per_task") or {}
            if rec and "task" in rec["metrics"]:
                per = {rec["metrics"]["task"]: rec["metrics"]}
            for task in ("stacks", "rows"):
                m = per.get(task)
                cells.append(f"{m['block_accuracy']:.3f} / {m['ies']:.2f} ({m['examples']})" if m else "-")
        lines.append(f"| {LANGUAGE_LABEL[language]} | " + " | ".join(cells) + " |")
    if not recs:
        return "Not yet run (`python -m lgm_lite masker eval --language L --results ...`)."
    lines += ["", "Block accuracy / IES (block lengths), test examples in brackets. Bars: held-out block accuracy "
              f">= {LANGUAGE_BARS['heldout_block_accuracy']} on both tasks; side commands' rows IES <= "
              f"{LANGUAGE_BARS['side_rows_ies']}.", f"* e.g. {_provenance(recs[-1])}."]  # fmt: skip
    return "\n".join(lines)


def language_guide_table(results_dir: Path = RESULTS_DIR) -> str:
    """Guided trials (Table 2's protocol) with templates, seen and held-out paraphrases, per model and task."""
    head = "| model | task | " + " | ".join(LANGUAGE_LABEL[x] for x in LANGUAGE_ORDER[:3]) + " |"
    lines = [head, "|---|---|---|---|---|"]
    recs = []
    for model in ("transformer", "unet", "rl-only"):
        for task in ("stacks", "rows"):
            cells = []
            for language in LANGUAGE_ORDER[:3]:
                rec = _read(results_dir, language_guide_record(task, model, language))
                if rec is None:
                    cells.append("-")
                    continue
                recs.append(rec)
                m = rec["metrics"]
                refused = m.get("refused")
                cells.append(f"{m['task_success']:.2f} / {m['color_success']:.2f} / "
                             f"{'-' if refused is None else f'{refused:.1%}'}")  # fmt: skip
            lines.append(f"| {GUIDE_MODEL_LABEL[model]} | {task} | " + " | ".join(cells) + " |")
    if not recs:
        return "Not yet run (`python -m lgm_lite guide --task T --model M --language L --results ...`)."
    lines += ["", "Task success / colour success / commands refused, 100 trials each (seed 0). Bars for TFMR on "
              f"held-out paraphrases: task success >= {LANGUAGE_BARS['guide_heldout_task']:.2f} on both tasks, "
              f"colour >= {LANGUAGE_BARS['guide_heldout_color']:.2f}, refused <= "
              f"{LANGUAGE_BARS['guide_heldout_refused']:.0%}.",
              f"* e.g. {_provenance(recs[-1])}."]  # fmt: skip
    return "\n".join(lines)


def language_speed_table(results_dir: Path = RESULTS_DIR) -> str:
    """The refusal file's result and the speed of understanding a new command."""
    refusals, bench = _read(results_dir, "language_refusals"), _read(results_dir, "language_bench")
    lines = ["| measure | bar | measured |", "|---|---|---|"]
    if refusals:
        m = refusals["metrics"]
        lines.append(f"| commands that cannot be carried out, refused in one line | >= 95% | {m['refused']:.0%} "
                     f"({m['refused_count']} of {m['commands']}) |")  # fmt: skip
        lines.append(f"| commands of the file that moved a block (each one not refused) | 0 | {m['moved']} |")
    if bench:
        m = bench["metrics"]
        lines.append(f"| ms to understand a new command and predict its masks, one core (median) | <= 50 | "
                     f"{m['ms_median']:.1f} (read {m['read_ms_median']:.1f} + masks {m['masks_ms_median']:.1f}; "
                     f"90th percentile {m['ms_p90']:.1f}) |")  # fmt: skip
    if not (refusals or bench):
        return "Not yet run (`python -m lgm_lite reader refusals|bench --results ...`)."
    lines.append("")
    lines += [f"* {_provenance(r)}." for r in (refusals, bench) if r]
    return "\n".join(lines)


def language_markdown(results_dir: Path = RESULTS_DIR) -> str:
    """Notebook 09's results: the masker per language, the guided trials per language, refusals and speed."""
    return "\n\n".join([language_masker_table(results_dir), language_guide_table(results_dir),
                          language_speed_table(results_dir)])  # fmt: skip


def _pair(values: list[float | None], spec: str) -> str:
    """``a / b`` of figures, ``-`` for one that is missing."""
    return " / ".join("-" if v is None else format(v, spec) for v in values)


def _from(*recs: dict | None) -> str:
    """The short commits of the records a summary line read (``not yet run`` when none was there)."""
    commits = sorted({short_commit(r["git_commit"]) for r in recs if r})
    return ", ".join(f"`{c}`" for c in commits) if commits else "not yet run"


def _metric(rec: dict | None, key: str) -> float | None:
    return None if rec is None else rec["metrics"][key]


def _test_acc(c: dict | None) -> float | None:
    """A grid cell's test block accuracy (the mean over its seeds)."""
    return None if c is None else c["test"]["block_accuracy"]


def _grid_means(results_dir: Path, feasible: bool) -> tuple[str, str, str, dict | None]:
    """Tables 7-8's headline: our mean test block accuracy over the paper-recipe cells run, the paper's over
    the same cells, and how many of its cells those are."""
    paper = PAPER_TABLE8 if feasible else PAPER_TABLE7
    cells, rec = _bisk_cells(results_dir, feasible)
    ours = {_cell_key(c): c for c in cells if _recipe(c) == "paper" and _cell_key(c) in paper}
    if not ours:
        return f"0 of {len(paper)}", "-", "-", rec
    mean = sum(_test_acc(c) for c in ours.values()) / len(ours)
    paper_mean = sum(paper[k][0] for k in ours) / len(ours)
    return f"{len(ours)} of {len(paper)}", f"{mean:.3f}", f"{paper_mean:.3f}", rec


def summary_table(results_dir: Path = RESULTS_DIR) -> str:
    """The README's summary: one line per table of the paper (and SPOT-Q, App. B.3, the free-form commands),
    the headline figure ours beside the paper's, each line linking to the page that has the whole table."""
    lines = ["| paper | headline figure | ours | paper's | commit | page |", "|---|---|---|---|---|---|"]

    def add(what: str, figure: str, ours: str, paper: str, recs: tuple, page: str) -> None:
        name = page.split("#")[0].removeprefix("docs/").removesuffix(".md")
        lines.append(f"| {what} | {figure} | {ours} | {paper} | {_from(*recs)} | [{name}]({page}) |")

    stack, row = _read(results_dir, "spotq_stack_eval"), _read(results_dir, "spotq_row_eval")
    add("SPOT-Q (App. A.3)", "trial success, 4-block stacks / rows (Good Robot's protocol)",
        _pair([_metric(stack, "trial_success"), _metric(row, "trial_success")], ".2f"),
        " / ".join(GOOD_ROBOT_SPOTQ[k].split()[0] for k in ("stack", "row")) + " (Good Robot)",
        (stack, row), "docs/spotq.md#measured")  # fmt: skip

    t1 = _read(results_dir, "masker_table1")
    c1 = {(c["model"], c["train"], c["test"]): c for c in t1["metrics"]["cells"]} if t1 else {}
    tf = [c1.get(("transformer", "both", test)) for test in ("stacks", "rows")]
    add("Table 1 (§5.1)", "TFMR trained on both tasks: block accuracy, stacks / rows; IES, stacks / rows",
        f"{_pair([c and c['block_accuracy'] for c in tf], '.3f')}; {_pair([c and c['ies'] for c in tf], '.2f')}",
        f"{_pair([PAPER_TABLE1[('transformer', 'both', x)][0] for x in ('stacks', 'rows')], '.3f')}; "
        f"{_pair([PAPER_TABLE1[('transformer', 'both', x)][1] for x in ('stacks', 'rows')], '.1f')}",
        (t1,), "docs/masker.md#table-1-vgp-metrics-by-training-and-test-task-test-splits")  # fmt: skip

    t2 = [_read(results_dir, f"table2_{task}_transformer") for task in ("stacks", "rows")]
    add("Table 2 (§5.1)", "TFMR-guided task success, stacks / rows (100 trials each)",
        _pair([_metric(r, "task_success") for r in t2], ".0%"),
        _pair([PAPER_TABLE2[(task, "transformer")][0] for task in ("stacks", "rows")], ".0%"),
        tuple(t2), "docs/guide.md#table-2-language-guided-trials-100-per-cell-scene-seeds-0-99")  # fmt: skip

    t3 = _read(results_dir, "masker_table3")
    c3 = {(c["task"], c["design"]): c for c in t3["metrics"]["cells"]} if t3 else {}
    add("Table 3 (§5.1)", "TFMR block accuracy on unseen colour pairs, stacks / rows",
        _pair([c3[(x, "unseen")]["block_accuracy"] if (x, "unseen") in c3 else None for x in ("stacks", "rows")],
              ".3f"),
        _pair([PAPER_TABLE3[(x, "unseen")][0] for x in ("stacks", "rows")], ".3f"),
        (t3,), "docs/masker.md#table-3-unseen-colour-pairs-test-splits-means-over-4-folds")  # fmt: skip

    bisk_page = "docs/bisk.md#the-masker-on-the-bisk-data-tables-4-5-7-8"
    full, rec7 = _bisk_cells(results_dir, False)
    add("Table 4 (§5.2)", "full data, state input: block accuracy of the best TFMR / the best UNet",
        _pair([_test_acc(_best(full, model=m, input="state")) for m in ("transformer", "unet")], ".3f"),
        _pair([max(v[1] for k, v in PAPER_TABLE4.items() if k[0] == m and k[2] == "state")
               for m in ("transformer", "unet")], ".3f"),
        (rec7,), bisk_page)  # fmt: skip
    (feas, rec8), *others = (_bisk_cells(results_dir, True, name) for name in TABLE5_SUBSETS)

    def best_pair(cells: list[dict]) -> str:
        return _pair([_test_acc(_best(cells, model=m, input="image")) for m in ("transformer", "unet")], ".3f")

    add("Table 5 (§5.2)", f"feasible subset (filter calibration {_feasible_subsets(rec8)}; in brackets, the earlier "
        f"calibrations', {' and '.join(_feasible_subsets(rec) for _, rec in others)}), image input: block accuracy "
        "of the best TFMR / the best UNet", f"{best_pair(feas)} ({'; '.join(best_pair(c) for c, _ in others)})",
        _pair([max(v[1] for k, v in PAPER_TABLE5.items() if k[0] == m) for m in ("transformer", "unet")], ".3f"),
        (rec8, *(rec for _, rec in others)), bisk_page)  # fmt: skip

    t6 = _read(results_dir, "bisk_table6")
    ours6 = "-" if t6 is None else " / ".join(f"{t6['metrics']['table6'][k]['utterances']:,}"
                                               for k in ("all", "feasible"))  # fmt: skip
    add("Table 6 (App. C.2)", "utterances, all moves / physically feasible", ours6,
        " / ".join(f"{BISK_TABLE6[k]['utterances']:,}" for k in ("bisk", "feasible")),
        (t6,), "docs/bisk.md#table-6-the-data-and-its-feasible-subset")  # fmt: skip

    for number, feasible, data in ((7, False, "full data"), (8, True, "feasible subset")):
        run, ours, paper, rec = _grid_means(results_dir, feasible)
        data = f"{data} ({_feasible_subsets(rec)})" if feasible else data
        add(f"Table {number} (App. C.5)", f"{data}: mean block accuracy over the {run} cells run (the paper's: "
            "the same cells)", ours, paper, (rec,), bisk_page)  # fmt: skip

    b3 = t2[0]
    groups = list(PAPER_B3_FAILURES)
    ours_b3 = "-" if b3 is None else _pair([b3["metrics"]["failure_groups_b3"].get(g) for g in groups], ".0%")
    add("App. B.3", "TFMR stacking failures: " + " / ".join(groups), ours_b3,
        _pair([PAPER_B3_FAILURES[g] for g in groups], ".0%"), (b3,),
        "docs/guide.md#table-2-language-guided-trials-100-per-cell-scene-seeds-0-99")  # fmt: skip

    tr = _read(results_dir, "masker_transfer")
    bar = tr["metrics"].get("bar_30pct", {}) if tr else {}
    ours_tr = "-" if not bar else "; ".join(f"{bar[t]['shifted_ies']:.2f} (clean {_clean_ies(bar[t])})"
                                            for t in ("rows", "stacks") if t in bar)  # fmt: skip
    add("Figure 3 (§5.1), **simulated**", "TFMR fine-tuned on 30% of a shifted simulated camera's data: test IES, "
        "rows; stacks", ours_tr, "real images: diminishing returns after 30%", (tr,),
        "docs/masker.md#figure-3-transfer-to-a-shifted-simulated-camera")  # fmt: skip

    b4 = [_read(results_dir, f"guide_shifted_{task}_transformer") for task in ("stacks", "rows")]
    demo = _read(results_dir, "demo_shifted")
    built = "" if demo is None else "; the demo's stack " + ("built" if demo["metrics"]["success"] else "not built")
    add("App. B.4, **simulated**", "TFMR-guided task success through the shifted simulated camera, stacks / rows "
        "(100 trials each); the demo's stack green, yellow, blue, red",
        _pair([_metric(r, "task_success") for r in b4], ".0%") + built, "real robot: one stack, built",
        (*b4, demo), "docs/guide.md#app-b4-guided-trials-through-a-shifted-simulated-camera")  # fmt: skip

    lang = [_read(results_dir, language_guide_record(task, "transformer", "heldout")) for task in ("stacks", "rows")]
    add("beyond the paper", "commands in held-out paraphrases: TFMR-guided task success, stacks / rows",
        _pair([_metric(r, "task_success") for r in lang], ".0%"), "- (templates only)", tuple(lang),
        "docs/language.md#guided-trials-per-language-table-2s-protocol")  # fmt: skip
    lines += ["", "The commit column is that of each results file read (for the Bisk grids, of the latest run "
              "merged into the file). Each page names the files, with their commands, seeds and machines; the "
              "paper's figures are in `lgm_lite/paper.py`."]  # fmt: skip
    return "\n".join(lines)


def _envs_match() -> str:
    """``envs check``'s match of the guided agent through the Gymnasium environments (docs/envs.md)."""
    from lgm_lite.envs.report import envs_match_markdown

    return envs_match_markdown(RESULTS_DIR)


def reproduce_plan_table(results_dir: Path = RESULTS_DIR) -> str:
    """``reproduce --dry-run --full --machines ...``: the full plan's expected wall time on N machines, its
    critical path, and where it came from (``reproduce_plan.json``; :mod:`lgm_lite.plan_graph`)."""
    path = results_dir / "reproduce_plan.json"
    if not path.is_file():
        return "Not yet run (`python -m lgm_lite reproduce --dry-run --full --machines 1 2 4 8 16 --results ...`)."
    rec = read_results(path)
    m = rec["metrics"]
    lines = ["| machines | expected wall time | hours |", "|---|---|---|"]
    lines += [f"| {n} | {minutes:.1f} min | {minutes / 60:.1f} |" for n, minutes in m["makespan_minutes"].items()]
    lines += ["", f"* {m['steps']} steps of the {m['level']} plan, {m['serial_minutes']:.1f} min one after another; "
              f"critical path {m['critical_path_minutes']:.1f} min ({m['critical_path_minutes'] / 60:.1f} h): "
              f"{' → '.join(f'`{n}`' for n in m['critical_path'])}.",
              f"* From `reproduce_plan.json`: {_provenance(rec)}."]  # fmt: skip
    return "\n".join(lines)


def guide_backends_table(results_dir: Path = RESULTS_DIR) -> str:
    """``guide backends``: Table 2's cells on the process pool and on a local Ray, side by side, with whether their
    trials agree (``guide_backends.json``; :mod:`lgm_lite.guide.backend_bench`)."""
    path = results_dir / "guide_backends.json"
    if not path.is_file():
        return "Not yet run (`python -m lgm_lite guide backends --trials 100 --jobs 2 --json --results ...`)."
    rec = read_results(path)
    m = rec["metrics"]
    lines = ["| task | model | trials | pool (s) | Ray (s) | Ray / pool | first | task success | same trials |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for c in m["cells"]:
        pool, ray = c["seconds"]["pool"], c["seconds"]["ray"]
        lines.append(f"| {c['task']} | {c['model']} | {c['trials']} | {pool:.1f} | {ray:.1f} | {ray / pool:.3f} | "
                     f"{c['first']} | {c['task_success']:.2f} | {'yes' if c['same_results'] else 'no'} |")  # fmt: skip
    lines += ["", f"* In all: pool {m['pool_seconds']:.1f} s, Ray {m['ray_seconds']:.1f} s, Ray / pool "
              f"{m['ray_over_pool']:.3f}, {m['jobs']} processes or CPUs; every cell's trials the same on both: "
              f"{'yes' if m['all_same_results'] else 'no'}.", f"* From `guide_backends.json`: {_provenance(rec)}."]
    return "\n".join(lines)


SECTIONS: dict[str, Callable[[], str]] = {
    "summary": summary_table,
    "world_bench": world_bench_table,
    "spotq": spotq_table,
    "masker_table1": masker_table1,
    "masker_row_sides": masker_row_sides,
    "masker_row_start": masker_row_start,
    "masker_table3": masker_table3,
    "masker_efficiency": masker_efficiency,
    "masker_transfer": masker_transfer,
    "spotq_shifted": lambda: _spotq_shifted(),
    "guide_shifted": lambda: _guided_shifted(),
    "notebook_times": notebook_times_table,
    "guide_table2": lambda: _guide("table2_markdown"),
    "guide_b3": lambda: _guide("b3_markdown"),
    "guide_ablation": guide_ablation,
    "bisk_table6": lambda: _bisk_table6(),
    "bisk_filter_calibration": lambda: _bisk_calibration(),
    "bisk_table4": bisk_table4,
    "bisk_table5": bisk_table5,
    "bisk_tfmr_vs_unet": bisk_tfmr_vs_unet,
    "bisk_role_probe": bisk_role_probe,
    "bisk_table7": bisk_grid_table,
    "bisk_table8": lambda: bisk_grid_table(feasible=True),
    "bisk_table8_paper": lambda: bisk_grid_table(feasible=True, feasible_set="paper"),
    "bisk_table8_lgmfilter": lambda: bisk_grid_table(feasible=True, feasible_set="lgm"),
    "bisk_train_subsets": bisk_train_subsets,
    "bisk_convention_subset": bisk_convention_subset,
    "bisk_support_subset": bisk_support_subset,
    "language_masker": language_masker_table,
    "language_guide": language_guide_table,
    "language_speed": language_speed_table,
    "envs_match": lambda: _envs_match(),
    "reproduce_plan": reproduce_plan_table,
    "guide_backends": guide_backends_table,
}


def render_sections(text: str) -> str:
    """Replace every marked section of ``text`` (any page) with its freshly rendered table."""
    for name, render in SECTIONS.items():
        pattern = re.compile(rf"(<!-- {name}:start -->\n).*?(<!-- {name}:end -->)", re.S)
        text = pattern.sub(lambda mt, r=render: mt.group(1) + r() + "\n" + mt.group(2), text)
    return text


def update_readme(path: Path | None = None) -> bool:
    """Rewrite the marked sections of ``path``, or of every page in :data:`PAGES` (the README and
    ``docs/*.md``); returns whether anything changed."""
    changed = False
    for page in [path] if path is not None else PAGES:
        old = page.read_text()
        new = render_sections(old)
        if new != old:
            atomic_write_text(page, new)
            changed = True
    return changed


def print_tables() -> None:
    for name, render in SECTIONS.items():
        print(f"## {name}\n")
        try:
            print(render())
        except (FileNotFoundError, ValueError) as exc:
            print(f"(not yet run: {exc})")
        print()
