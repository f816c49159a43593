"""Tables of measured figures, rendered from results files (DESIGN.md, "Files").

Every number a table shows is read from ``data/results/*.json``; nothing is
typed in by hand. :func:`update_readme` rewrites the README's marked sections
(``<!-- NAME:start -->`` ... ``<!-- NAME:end -->``) from the same files, and
a test checks that the README and the results agree.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from lgm_lite.paper import GOOD_ROBOT_SPOTQ
from lgm_lite.provenance import RESULTS_DIR, atomic_write_text, read_results

README = Path(__file__).resolve().parent.parent / "README.md"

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
        f"seed {record['seed']}, commit `{record['git_commit'][:12]}`, {record['wall_seconds']:.0f} s wall, "
        f"{record['machine']}."
    )
    return "\n".join(lines)


SPOTQ_EVALS = [
    # (results file, label, bar as text, the paper's / Good Robot's figure)
    ("spotq_stack_eval", "stack, 4 blocks", ">= 0.90", GOOD_ROBOT_SPOTQ["stack"]),
    ("spotq_stack_eval_8blocks", "stack, 8 blocks, goal height 4", "reported", "-"),
    ("spotq_row_eval", "row, 4 blocks", ">= 0.90", GOOD_ROBOT_SPOTQ["row"]),
]


def spotq_table(results_dir: Path = RESULTS_DIR) -> str:
    """SPOT-Q under Good Robot's test protocol, from ``spotq_*_eval*.json`` and the training logs."""
    lines = [
        "| policy | trials | trial success | bar | action efficiency | mean actions | s/action | Good Robot |",
        "|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    for name, label, bar, paper in SPOTQ_EVALS:
        path = results_dir / f"{name}.json"
        if not path.is_file():
            lines.append(f"| {label} | not yet run | | {bar} | | | | {paper} |")
            continue
        rec = read_results(path)
        m = rec["metrics"]
        lines.append(
            f"| {label} | {m['trials']} | {m['trial_success']:.2f} | {bar} | {m['action_efficiency']:.3f} | "
            f"{m['mean_actions']:.1f} | {m['seconds_per_action']:.3f} | {paper} |"
        )
        notes.append(f"`{name}`: seed {rec['seed']}, commit `{rec['git_commit'][:12]}`")
    for task in ("stack", "row"):
        path = results_dir / f"spotq_{task}_train.json"
        if path.is_file():
            rec = read_results(path)
            notes.append(
                f"{task} policy trained for {rec['metrics']['actions']} actions in "
                f"{rec['wall_seconds'] / 60:.1f} min (`{rec['command']}`, commit `{rec['git_commit'][:12]}`)"
            )
    return "\n".join(lines + [""] + [f"* {n}" for n in notes])


SECTIONS: dict[str, Callable[[], str]] = {"world_bench": world_bench_table, "spotq": spotq_table}


def render_sections(text: str) -> str:
    """Replace every marked README section with its freshly rendered table."""
    for name, render in SECTIONS.items():
        pattern = re.compile(rf"(<!-- {name}:start -->\n).*?(<!-- {name}:end -->)", re.S)
        text = pattern.sub(lambda mt, r=render: mt.group(1) + r() + "\n" + mt.group(2), text)
    return text


def update_readme(path: Path = README) -> bool:
    """Rewrite the README's marked sections; returns whether anything changed."""
    old = path.read_text()
    new = render_sections(old)
    if new != old:
        atomic_write_text(path, new)
    return new != old


def print_tables() -> None:
    for name, render in SECTIONS.items():
        print(f"## {name}\n")
        try:
            print(render())
        except (FileNotFoundError, ValueError) as exc:
            print(f"(not yet run: {exc})")
        print()
