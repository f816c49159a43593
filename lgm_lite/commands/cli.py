"""``python -m lgm_lite commands build|stats``: the template-command dataset from the command line.

* ``commands build --task {rows,stacks} --out DIR --seed S [--source {spotq,oracle}] [--pairs N] [--force]
  [--row-start {policy,centre}] [--domain {sim,shifted}]``
  records, splits and writes the dataset (§4.1, §4.3); it refuses a non-empty ``DIR`` without ``--force``.
* ``commands stats --data DIR [--json]`` (or ``commands stats DIR``): counts per split (base and augmented),
  the colour-pair histograms, the vocabulary, the held-out pairs of each fold and the label check.

As everywhere in lgm_lite (docs/design.md, "Command line"), progress bars go to
stderr, ``--json`` makes the last stdout line one JSON object, and a bad
argument exits with status 2 and one line naming the value and what was expected.
Wire it into ``lgm_lite/cli.py`` by calling :func:`add_parser` on the stages subparsers.
"""

from __future__ import annotations

import argparse
import sys

from lgm_lite.cli_support import (
    _emit_json,
    _Parser,
    _positive_int,
    add_data_argument,
    add_task_argument,
    fail,
    seed_number,
    shorten,
)
from lgm_lite.commands.recording import SOURCES, RecordingError
from lgm_lite.commands.row_start import ROW_STARTS
from lgm_lite.commands.storage import DatasetError
from lgm_lite.commands.templates import TASKS, CommandError

ERRORS = (RecordingError, DatasetError, CommandError, OSError)


def _print_splits(stats: dict) -> None:
    print(f"{stats['task']}: {stats['pairs_total']} base pairs from {stats['source']}, seed {stats['seed']}")
    print(f"{'split':16s} {'base':>6s} {'augmented':>10s}")
    for name, counts in stats["splits"].items():
        print(f"{name:16s} {counts['base']:6d} {counts['augmented']:10d}")
    check = stats.get("label_check")
    if check:
        print(
            f"label check: {check['label_accuracy']:.4f} of {check['samples_checked']} samples "
            f"(grasp {check['grasp_label_accuracy']:.4f}, place {check['place_label_accuracy']:.4f}); "
            f"poses {check['pose_check_accuracy']:.4f}"
        )


def cmd_commands_build(args: argparse.Namespace) -> int:
    from lgm_lite.commands.build import BuildError, build_dataset
    from lgm_lite.provenance import usable_cores
    from lgm_lite.spotq.checkpoint import CheckpointError
    from lgm_lite.world.errors import WorldError

    try:
        summary = build_dataset(
            args.task, args.out, args.seed, args.source, args.pairs, force=args.force,
            progress=not args.no_progress, row_start=args.row_start, jobs=args.jobs or usable_cores(),
            domain=args.domain,
        )  # fmt: skip
    except (BuildError, CheckpointError, WorldError, *ERRORS) as exc:
        return fail(exc)
    print(f"wrote {args.out} in {summary['wall_seconds']:.1f} s", file=sys.stderr)
    if args.json:
        _emit_json(summary)
    else:
        _print_splits(summary)
    return 0


def cmd_commands_stats(args: argparse.Namespace) -> int:
    from lgm_lite.commands.build import BuildError, dataset_stats

    if args.directory and args.data and args.directory != args.data:
        return fail(ValueError(f"two dataset folders, {shorten(args.directory)} and --data {shorten(args.data)}; "
                                "expected one"))  # fmt: skip
    folder = args.data or args.directory
    if not folder:
        return fail(ValueError("no dataset folder; expected --data DIR (or DIR), a folder written by "
                                "`commands build`"))
    try:
        stats = dataset_stats(folder, check=not args.no_check)
    except (BuildError, *ERRORS) as exc:
        return fail(exc)
    if args.json:
        _emit_json(stats)
        return 0
    _print_splits(stats)
    if "colour_pairs" in stats:
        pairs = ", ".join(f"{k} {v}" for k, v in stats["colour_pairs"].items())
        print(f"colour pairs ({len(stats['colour_pairs'])}): {pairs}")
        print(f"vocabulary ({len(stats['vocabulary'])}): {' '.join(stats['vocabulary'])}")
    for index, fold in stats["folds"].items():
        print(f"fold {index}: holds out {', '.join(fold['heldout_pairs'])} ({fold['heldout_fraction']:.0%} of pairs)")
    return 0


def add_parser(stages: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``commands`` stage, with its verbs ``build`` and ``stats``, to ``python -m lgm_lite``'s stages."""
    commands = stages.add_parser("commands", help="template commands and the mask dataset (paper §4.1, §4.3)")
    verbs = commands.add_subparsers(dest="verb", required=True, parser_class=_Parser)

    build = verbs.add_parser("build", help="record grasp/place pairs, annotate them and write the splits")
    add_task_argument(build, names=TASKS, required=True, help="the task whose pairs to record")
    build.add_argument("--out", required=True, help="output folder (new or empty, or use --force)")
    build.add_argument("--seed", type=seed_number, required=True)
    build.add_argument(
        "--source", choices=SOURCES, default=None,
        help="whose trajectories (default: spotq when data/checkpoints/spotq_{stack,row}.safetensors exists, "
        "else oracle)",
    )  # fmt: skip
    build.add_argument(
        "--pairs", type=_positive_int, default=None, help="base pairs (default: the paper's, 460 rows or 748 stacks)"
    )
    build.add_argument(
        "--row-start", choices=ROW_STARTS, default="policy",
        help="rows from SPOT-Q: a row begun beside a lone block goes where SPOT-Q puts it (default), or on the "
        "block's face towards the workspace centre (lgm_lite/commands/row_start.py)",
    )  # fmt: skip
    build.add_argument("--domain", choices=("sim", "shifted"), default="sim",
                       help="the camera the pairs are recorded through: the training renderer, or the shifted "
                       "(simulated) one, with SPOT-Q's fine-tune on it (default pairs there: 748 per task)")
    build.add_argument("--force", action="store_true", help="write into a non-empty output folder")
    build.add_argument("--jobs", type=_positive_int, default=None,
                       help="processes recording episodes (default: one per usable core); the files do not depend "
                       "on it")  # fmt: skip
    build.add_argument("--json", action="store_true")
    build.add_argument("--no-progress", action="store_true")
    build.set_defaults(func=cmd_commands_build)

    stats = verbs.add_parser("stats", help="split sizes, colour pairs, vocabulary, folds and the label check")
    add_data_argument(stats, default=None, help="a folder written by `commands build`")
    stats.add_argument("directory", nargs="?", default=None, metavar="DIR", help="the same as --data DIR")
    stats.add_argument("--json", action="store_true")
    stats.add_argument("--no-check", action="store_true", help="skip the label check")
    stats.set_defaults(func=cmd_commands_stats)
    return commands
