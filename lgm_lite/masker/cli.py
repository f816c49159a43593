"""``python -m lgm_lite masker train|eval``: the masker from the command line (issue: Table 1 and Table 3).

* ``masker train --model {transformer,unet} --data DIR --out PATH [--embed {learned,static,contextual}]
  [--config {cpu,paper}] [--minutes M]`` trains on ``DIR``'s train split, validates on dev after each
  epoch and keeps the best checkpoint at ``PATH`` (.safetensors + .json).
* ``masker eval --checkpoint PATH --data DIR --split test --json`` prints ``block_accuracy``, ``ies``
  and ``ms_per_example``.
* ``masker row-sides --checkpoint PATH --data DIR --json`` splits the rows IES by *b*'s row context
  (:mod:`lgm_lite.masker.row_sides`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from lgm_lite.cli_support import (
    _emit_json,
    _Parser,
    _positive_int,
    add_data_argument,
    add_task_argument,
    fail,
    minutes_number,
    number_in,
    seed_number,
    shorten,
)
from lgm_lite.masker import EMBEDDINGS, MODELS
from lgm_lite.masker.transfer_cli import add_verbs as add_transfer_verbs
from lgm_lite.parallel import ray_help
from lgm_lite.provenance import claim_results_option

EFFICIENCY_FRACTIONS = (0.05, 0.1, 0.25, 0.5, 1.0)
EFFICIENCY_SEEDS = (0, 1, 2)
"""``masker efficiency``'s defaults, as :mod:`lgm_lite.masker.experiments` has them (spelt out: the parser imports
no torch)."""

LANGUAGES = ("template", "seen", "heldout", "side")
"""As :data:`lgm_lite.commands.paraphrase.LANGUAGES` (spelt out, so the parser imports no numpy)."""
TASKS = ("rows", "stacks")
"""As :data:`lgm_lite.commands.templates.TASKS`, in its order."""
MINILM_LAYERS = 6
"""MiniLM's last layer (as :mod:`lgm_lite.masker.embeddings` says; not imported here, so the parser needs no torch)."""

DATA_HELP = ("a folder holding one `commands build` per task (DIR/rows, DIR/stacks), or one build; "
             "default: the cached builds, made first if needed")


def read_card_first(checkpoint: str) -> dict:
    """A masker checkpoint's checked card, read before its data and its model (issue 27, point 5).

    The card alone says which tasks to load; a missing or unreadable checkpoint is refused here, before any
    data is read or built, and the model (MiniLM, for MiniLM embeddings) waits until the data has been read.
    """
    from lgm_lite.masker.model import read_masker_card

    return read_masker_card(checkpoint)


def cmd_masker_train(args: argparse.Namespace) -> int:
    from lgm_lite.run_folders import check_checkpoint_path

    claim_results_option(args.results)  # first: before the imports of torch, the data and the models
    check_checkpoint_path(args.out, args.force)  # an earlier checkpoint is replaced only with --force

    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.experiments import dataset_folders, tasks_of
    from lgm_lite.masker.train import MaskerConfig, train_masker
    from lgm_lite.provenance import results_record, write_results

    config = MaskerConfig(model=args.model, embed=args.embed, config=args.config, minutes=args.minutes,
                          epochs=args.epochs, seed=args.seed, max_steps=args.steps, threads=args.threads,
                          dropout=args.dropout, language=args.language, minilm_layer=args.minilm_layer,
                          init=args.init, **({} if args.warmup is None else {"warmup": args.warmup}),
                          **({} if args.batch is None else {"batch": args.batch}))  # fmt: skip
    start = time.perf_counter()
    try:
        folders = dataset_folders(args.data, tasks_of(args.train_on), progress=not args.no_progress)
        summary = train_masker(list(folders.values()), args.out, config, progress=not args.no_progress)
    except (DatasetError, ValueError, OSError) as exc:
        return fail(exc)
    if args.results is not None:
        write_results(args.results, results_record(summary, args.seed, time.perf_counter() - start))
    best = max(summary["history"], key=lambda h: (h["block_accuracy"], -h["ies"]))
    metrics = {"dev_block_accuracy": best["block_accuracy"], "dev_ies": best["ies"], "steps": summary["steps"],
               "wall_seconds": round(summary["wall_seconds"], 1)}  # fmt: skip
    _emit_json(metrics) if args.json else print(metrics)
    return 0


def evaluate_checkpoint(checkpoint: str, data: str | None, split: str, task: str | None,
                        language: str = "template", seed: int = 0, progress: bool = True) -> dict:  # fmt: skip
    """Block accuracy, IES and ms per example of a checkpoint on ``split`` of each task it is asked about.

    ``language`` re-words every command (:class:`~lgm_lite.commands.language.LanguageDataset`, seeded by
    ``seed``); ``side`` keeps the rows examples whose place is on a clear side of *b*. One task gives flat
    metrics; several give their means plus ``per_task``.
    """
    import numpy as np

    from lgm_lite.commands.dataset import load_split
    from lgm_lite.commands.language import LanguageDataset
    from lgm_lite.masker.experiments import dataset_folders, dataset_task
    from lgm_lite.masker.model import load_masker
    from lgm_lite.masker.train import evaluate_masker, not_empty

    card = read_card_first(checkpoint)  # the data first, the model (MiniLM) once the data has been read
    if "bisk_run" in card:  # the Bisk grids' maskers read 64 x 64 states or pooled images, not the block world's
        from lgm_lite.masker.model import MaskerError

        raise MaskerError(f"checkpoint {checkpoint} is a masker of the Bisk data ({card['bisk_run'].get('input')} "
                          "input); expected a block-world masker here, or `python -m lgm_lite bisk eval --checkpoint "
                          f"{checkpoint} --split test` for it")  # fmt: skip
    tasks = [task] if task else list(card.get("tasks") or ["rows", "stacks"])
    single = dataset_task(data) if data is not None and task is None else None
    if single is not None:
        tasks = [single]
    if language == "side":
        tasks = [t for t in tasks if t == "rows"]
        if not tasks:
            raise ValueError("side commands are row commands; expected a checkpoint or --task that covers rows")
    folders = dataset_folders(data, tasks, progress=progress)
    splits = {t: not_empty(load_split(f, split, augment=False), f) for t, f in folders.items()}
    if language != "template":
        splits = {t: LanguageDataset(d, language, seed) for t, d in splits.items()}
    masker, _ = load_masker(checkpoint)
    per_task = {t: evaluate_masker(masker, d) for t, d in splits.items()}
    if len(per_task) == 1:
        return {"task": tasks[0], "language": language, **next(iter(per_task.values()))}
    mean = {k: float(np.mean([m[k] for m in per_task.values()])) for k in ("block_accuracy", "ies", "ms_per_example")}
    return {**mean, "language": language, "per_task": per_task}


def cmd_masker_eval(args: argparse.Namespace) -> int:
    claim_results_option(args.results)  # first: before the imports of torch, the data and the models

    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.model import MaskerError
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        metrics = evaluate_checkpoint(args.checkpoint, args.data, args.split, args.task, args.language, args.seed,
                                      progress=not getattr(args, "no_progress", False))
    except (MaskerError, DatasetError, ValueError, OSError) as exc:
        return fail(exc)
    if args.results is not None:
        write_results(args.results, results_record(metrics, args.seed, time.perf_counter() - start))
    _emit_json(metrics) if args.json else print(metrics)
    return 0


def cmd_masker_row_sides(args: argparse.Namespace) -> int:
    """``masker row-sides``: the rows IES by *b*'s row context, and the sides the policy chose."""
    claim_results_option(args.results)  # first: before the imports of torch, the data and the models

    from lgm_lite.commands.dataset import check_split_name, load_split
    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.experiments import dataset_folders
    from lgm_lite.masker.model import MaskerError, load_masker
    from lgm_lite.masker.row_sides import row_sides_report
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        check_split_name(args.split)  # before the default data, which a fresh cache would build first
        read_card_first(args.checkpoint)  # the data first, the model (MiniLM) once the data has been read
        folder = dataset_folders(args.data, ["rows"])["rows"]
        train, test = load_split(folder, "train", augment=False), load_split(folder, args.split, augment=False)
        masker, _ = load_masker(args.checkpoint)
        report = row_sides_report(masker, train, test)
    except (MaskerError, DatasetError, ValueError, OSError) as exc:
        return fail(exc)
    metrics = {"checkpoint": args.checkpoint, "split": args.split, **report}
    if args.results is not None:
        write_results(args.results, results_record(metrics, None, time.perf_counter() - start))
    _emit_json(metrics) if args.json else print(json.dumps(metrics, indent=2))
    return 0


def cmd_masker_table(args: argparse.Namespace) -> int:
    """``masker table1`` / ``masker table3``: every run of the table, then one results file."""
    from lgm_lite.provenance import CHECKPOINTS_DIR, RESULTS_DIR, claim_results, results_record, write_results
    from lgm_lite.run_folders import check_outputs

    results_path = claim_results(args.results or RESULTS_DIR / f"masker_{args.verb}.json")  # before the runs
    check_outputs(args.out, [], args.force)  # a path that cannot be a folder, before the data

    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker import experiments as ex

    start = time.perf_counter()
    if args.verb == "table1":
        runs = ex.table1_runs(args.steps, args.minutes, args.seed)
    elif args.verb == "efficiency":
        runs = ex.efficiency_runs(args.steps, args.minutes, args.fractions, args.seeds)
    else:
        runs = ex.table3_runs(args.steps, args.minutes, args.seed, args.folds)
    if args.only:  # every name must be one of the table's runs, checked before the data
        names = [r.name for r in runs]
        unknown = [n for n in args.only if n not in names]
        if unknown:
            return fail(ValueError(f"--only {shorten(unknown[0])} is not a run of masker {args.verb}; expected "
                                    f"some of {shorten(', '.join(names))}"))  # fmt: skip
        runs = [r for r in runs if r.name in args.only]
    try:
        folders = ex.dataset_folders(args.data, list(ex.TASKS), progress=not args.no_progress)
    except (DatasetError, ValueError, OSError) as exc:
        return fail(exc)
    data = ex.describe_data(folders)
    try:
        reused, parts = ex.reuse_runs(runs, data, [_table_record(path, args.verb) for path in args.extend or ()])
    except (ValueError, OSError) as exc:
        return fail(exc)
    if args.extend:
        print(f"reusing {len(reused)} of {len(runs)} runs from {len(parts)} earlier record(s)", file=sys.stderr)
    check_outputs(args.out, [f"{r.name}.safetensors" for r in runs if r.name not in reused], args.force)
    ship = None
    if args.verb == "table1" and args.ship:
        def ship(result: dict) -> None:
            _ship_both_task_checkpoint(result, CHECKPOINTS_DIR)

    from lgm_lite.parallel import ParallelError, backend

    try:
        where = backend(args.jobs, 1, args.ray)
        fresh = iter(ex.run_table([r for r in runs if r.name not in reused], folders, Path(args.out),
                                  jobs=args.jobs, on_result=ship, ray=args.ray))  # fmt: skip
    except ParallelError as exc:
        return fail(exc)
    results = [reused[r.name] if r.name in reused else next(fresh) for r in runs]
    tabulate = {"table1": ex.table1_cells, "table3": ex.table3_cells, "efficiency": ex.efficiency_cells}[args.verb]
    cells = tabulate(results)
    wall = time.perf_counter() - start
    metrics = {"cells": cells, "runs": results, "jobs": args.jobs, "data": data, "table_minutes": round(wall / 60, 1)}
    if parts:
        metrics["extends"] = parts
    if args.verb == "efficiency":
        metrics["seeds"] = args.seeds
    record = results_record(metrics, getattr(args, "seed", None), wall)
    write_results(results_path, record if where.serial else {**record, "backend": where.describe()})
    summary = {"cells": cells, "table_minutes": metrics["table_minutes"], "results": str(results_path)}
    _emit_json(summary) if args.json else print(json.dumps(summary, indent=1))
    return 0


def _table_record(path: str, verb: str) -> dict:
    """An earlier table's results record for ``--extend``, refused with one line unless it holds table runs."""
    from lgm_lite.provenance import read_results

    record = read_results(path)
    metrics = record["metrics"]
    if not isinstance(metrics, dict) or not isinstance(metrics.get("runs"), list):
        raise ValueError(f"results file {path} holds no table runs; expected one that `masker {verb}` wrote")
    return record


def _ship_both_task_checkpoint(result: dict, folder: Path) -> None:
    """Copy a both-task UNet or TFMR checkpoint to ``data/checkpoints/masker_{model}``, its test metrics in the card
    (one file, one rename: :func:`~lgm_lite.masker.model.copy_masker`)."""
    from lgm_lite.masker.model import copy_masker

    if result["name"] not in ("unet_both", "transformer_both"):
        return
    test = {t: {k: m[k] for k in ("block_accuracy", "ies")} for t, m in result["test"].items()}
    copy_masker(result["checkpoint"], folder / f"masker_{result['model']}",
                {"test": test, "command": "python -m lgm_lite masker table1 --ship (run " + result["name"] + ")"})


_fraction = number_in("a share of the pairs", 0, 1, low_open=True)
"""``--fractions``: a share of the training pairs, in (0, 1]."""
_dropout_rate = number_in("a dropout rate", 0, 1, high_open=True)
"""``--dropout``: in [0, 1)."""


def _minilm_layer(text: str) -> int:
    if not text.strip().isdigit() or not 0 <= int(text) <= MINILM_LAYERS:
        raise argparse.ArgumentTypeError(f"MiniLM layer {shorten(text)} does not exist; expected an integer from 0 to "
                                         f"{MINILM_LAYERS}")  # fmt: skip
    return int(text)


def add_parser(stages) -> None:
    masker = stages.add_parser("masker", help="the masker: where to act, from image + command")
    verbs = masker.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    train = verbs.add_parser("train", help="train a Transformer or UNet masker")
    train.add_argument("--model", choices=MODELS, required=True)
    add_task_argument(train, "--train-on", names=TASKS, others=("both",), required=True,
                      help="the task(s) to train on: rows, stacks or both")
    add_data_argument(train, default=None, help=DATA_HELP)
    train.add_argument("--out", required=True, help="checkpoint path (.safetensors + .json)")
    train.add_argument("--force", action="store_true", help="replace a checkpoint already at --out")
    train.add_argument("--embed", choices=EMBEDDINGS, default="learned")
    train.add_argument("--config", choices=("cpu", "paper"), default="cpu")
    train.add_argument("--steps", type=_positive_int, default=None, help="stop after this many steps")
    train.add_argument("--minutes", type=minutes_number, default=10.0, help="wall-clock budget")
    train.add_argument("--epochs", type=_positive_int, default=30)
    train.add_argument("--seed", type=seed_number, default=0)
    train.add_argument("--threads", type=_positive_int, default=2, help="torch threads")
    train.add_argument("--batch", type=_positive_int, default=None, help="examples per step (default 16)")
    train.add_argument("--dropout", type=_dropout_rate, default=None,
                       help="the network's dropout rate (default: the config's, 0.1)")
    train.add_argument("--language", choices=("template", "mixed"), default="template",
                       help="training commands: the two templates (the paper's), or templates mixed with seen "
                       "paraphrases and side commands (lgm_lite/commands/language.py)")
    train.add_argument("--warmup", type=_positive_int, default=None,
                       help="Transformer: Noam warm-up steps (default 400)")
    train.add_argument("--init", default=None,
                       help="a masker checkpoint of the same model to start from (tensors of matching shape)")
    train.add_argument("--minilm-layer", type=_minilm_layer, default=MINILM_LAYERS,
                       help="contextual embeddings: the MiniLM layer (0-6, default 6, the last)")
    train.add_argument("--results", default=None)
    train.add_argument("--json", action="store_true")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(func=cmd_masker_train)
    ev = verbs.add_parser("eval", help="block accuracy, IES and inference time on a split")
    ev.add_argument("--checkpoint", required=True)
    add_data_argument(ev, default=None, help=DATA_HELP)
    ev.add_argument("--split", default="test")
    add_task_argument(ev, names=TASKS, default=None,
                      help="the task to test on (default: the checkpoint's training tasks)")
    ev.add_argument("--language", choices=LANGUAGES, default="template",
                    help="the test commands: templates, seen or held-out paraphrases, or side commands (rows)")
    ev.add_argument("--seed", type=seed_number, default=0, help="seeds the paraphrases")
    ev.add_argument("--results", default=None)
    ev.add_argument("--json", action="store_true")
    ev.add_argument("--no-progress", action="store_true", help="no progress bars, MiniLM's loading bar included")
    ev.set_defaults(func=cmd_masker_eval)
    sides = verbs.add_parser("row-sides", help="rows IES by how much of a row the named block already has")
    sides.add_argument("--checkpoint", required=True)
    add_data_argument(sides, default=None, help=DATA_HELP)
    sides.add_argument("--split", default="test")
    sides.add_argument("--results", default=None)
    sides.add_argument("--json", action="store_true")
    sides.add_argument("--no-progress", action="store_true", help="no progress bars, MiniLM's loading bar included")
    sides.set_defaults(func=cmd_masker_row_sides)
    for verb, steps, what in (("table1", 2000, "Table 1: UNet and TFMR trained on rows, stacks and both"),
                              ("table3", 800, "Table 3: TFMR on unseen colour pairs vs random splits"),
                              ("efficiency", 400, "data efficiency: UNet and TFMR on 5-100%% of the training pairs")):
        table = verbs.add_parser(verb, help=what)
        add_data_argument(table, default=None, help=DATA_HELP)
        table.add_argument("--out", default=f"runs/masker_{verb}", help="folder for the runs' checkpoints")
        table.add_argument("--force", action="store_true",
                           help="replace checkpoints that an earlier run left in --out (else refused)")
        table.add_argument("--steps", type=_positive_int, default=steps, help="training steps per run")
        table.add_argument("--minutes", type=minutes_number, default=10.0, help="wall-clock cap per run")
        table.add_argument("--jobs", type=_positive_int, default=2,
                           help="runs trained at once, 1 thread each; with 1, each run alone uses every core")
        table.add_argument("--ray", default=None, metavar="ADDRESS", help=ray_help("the runs", "--jobs CPUs, "
                           "one per run"))  # fmt: skip
        if verb != "efficiency":  # the curve takes its seeds from --seeds
            table.add_argument("--seed", type=seed_number, default=0)
        table.add_argument("--extend", nargs="+", default=None, metavar="RESULTS",
                           help="earlier results files of this verb: their finished runs with the same name, data "
                           "and config are kept, not rerun; the new record lists each in `extends`")  # fmt: skip
        table.add_argument("--only", nargs="+", default=None, help="run only these runs (by name)")
        table.add_argument("--results", default=None, help=f"default: data/results/masker_{verb}.json")
        if verb == "efficiency":
            table.add_argument("--fractions", type=_fraction, nargs="+", default=list(EFFICIENCY_FRACTIONS),
                               help="shares of the training pairs (default: 0.05 0.1 0.25 0.5 1)")  # fmt: skip
            table.add_argument("--seeds", type=seed_number, nargs="+", default=list(EFFICIENCY_SEEDS),
                               help="seeds per share (default: 0 1 2)")
        if verb == "table1":
            table.add_argument("--folds", type=_positive_int, default=None, help=argparse.SUPPRESS)
            table.add_argument("--ship", action="store_true",
                               help="copy the both-task checkpoints to data/checkpoints/masker_{model}")
        elif verb == "table3":
            table.add_argument("--folds", type=_positive_int, default=4, help="compositional folds to run")
        table.add_argument("--json", action="store_true")
        table.add_argument("--no-progress", action="store_true")
        table.set_defaults(func=cmd_masker_table)
    add_transfer_verbs(verbs)  # finetune and transfer: Figure 3 (lgm_lite/masker/transfer.py)
