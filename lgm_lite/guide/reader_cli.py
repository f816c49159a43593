"""``python -m lgm_lite reader train|read|bench|refusals``: the command reader from the command line.

* ``reader train --out PATH --seed S [--count N] --json [--results R]`` fits the reader's two heads
  (:func:`~lgm_lite.guide.reader.train_reader`) and scores it on fresh template, seen and held-out
  commands of another seed.
* ``reader read "put the red one on the blue block" [--colors red,blue,...] --json`` prints what it
  understood, or its one-line refusal (exit 2).
* ``reader bench --json [--masker PATH] [--commands N]``: milliseconds, on one core, to understand a
  command never seen before and predict its masks (the reader's MiniLM pass is shared with the masker).
* ``reader refusals --file F --json``: the commands of a file that cannot be carried out, each given to
  the guided agent in a scene of the file's colours; the share refused with one line, and whether any
  block moved.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from lgm_lite.cli_support import _emit_json, _Parser, _positive_int, fail, seed_number
from lgm_lite.provenance import claim_results_option

REFUSALS_FILE = Path(__file__).resolve().parents[2] / "tests" / "data" / "unexecutable_commands.json"
NO_PROGRESS = "no progress bars, MiniLM's loading bar included"


def cmd_reader_train(args: argparse.Namespace) -> int:
    from lgm_lite.run_folders import check_checkpoint_path

    claim_results_option(args.results)  # first: before the imports of torch, the data and the models
    check_checkpoint_path(args.out, args.force)  # an earlier reader is replaced only with --force

    import torch

    from lgm_lite.commands.templates import TASKS, TEMPLATES
    from lgm_lite.guide.reader import CommandReader, reader_accuracy, save_reader, train_reader, training_commands
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.world.colors import COLOR_NAMES

    torch.set_num_threads(args.threads)
    start = time.perf_counter()
    heads, summary = train_reader(args.count, args.seed, progress=not args.no_progress)
    reader = CommandReader(heads)
    templates = [(TEMPLATES[t].format(a=a, b=b), t, a, b) for t in TASKS for a in COLOR_NAMES for b in COLOR_NAMES
                 if a != b]  # fmt: skip
    scores = {"template": reader_accuracy(reader, templates)}
    for language in ("seen", "heldout"):
        scores[language] = reader_accuracy(reader, training_commands(args.eval_count, args.seed + 1, language))
    wall = time.perf_counter() - start
    card = {"train": summary, "seed": args.seed, "scores": scores,
            "command": "python -m lgm_lite " + " ".join(sys.argv[1:])}  # fmt: skip
    save_reader(heads, args.out, card)
    metrics = {**summary, "scores": scores, "wall_seconds": round(wall, 1), "checkpoint": str(args.out)}
    if args.results is not None:
        write_results(args.results, results_record(metrics, args.seed, wall))
    _emit_json(metrics) if args.json else print(json.dumps(metrics, indent=1))
    return 0


def cmd_reader_read(args: argparse.Namespace) -> int:
    from lgm_lite.guide.commands import GuideError, read_in_scene
    from lgm_lite.guide.reader import check_not_empty, default_reader, load_reader

    try:
        check_not_empty(args.command)  # before MiniLM loads
        reader = load_reader(args.reader) if args.reader else default_reader()
        reading = read_in_scene(args.command, args.colors, reader) if args.colors else reader.read(args.command)
    except GuideError as exc:
        return fail(exc)
    out = {"command": args.command, "task": reading.task, "a": reading.a, "b": reading.b,
           "task_confidence": round(reading.task_confidence, 4), "role_confidence": round(reading.role_confidence, 4),
           "colour_words": {m.word: m.colour for m in reading.mentions}}  # fmt: skip
    _emit_json(out) if args.json else print(f"understood: {reading.describe()}")
    return 0


def cmd_reader_bench(args: argparse.Namespace) -> int:
    claim_results_option(args.results)  # first: before the imports of torch, the data and the models

    from lgm_lite.guide.bench import understanding_benchmark
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.masker.model import MaskerError
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        metrics = understanding_benchmark(args.masker, args.commands, args.seed)
    except (GuideError, MaskerError) as exc:
        return fail(exc)
    if args.results is not None:
        write_results(args.results, results_record(metrics, args.seed, time.perf_counter() - start))
    _emit_json(metrics) if args.json else print(json.dumps(metrics, indent=1))
    return 0


def cmd_reader_refusals(args: argparse.Namespace) -> int:
    claim_results_option(args.results)  # first: before the imports of torch, the data and the models

    from lgm_lite.guide.bench import refusal_benchmark
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.masker.model import MaskerError
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        metrics = refusal_benchmark(Path(args.file), args.model, args.seed)
    except (GuideError, MaskerError, OSError, ValueError) as exc:
        return fail(exc)
    if args.results is not None:
        write_results(args.results, results_record(metrics, args.seed, time.perf_counter() - start))
    shown = {k: v for k, v in metrics.items() if k != "per_command"}
    _emit_json(metrics if args.json else shown) if args.json else print(json.dumps(shown, indent=1))
    return 0


def _colors(text: str) -> list[str]:
    from lgm_lite.guide.cli import _colors as parse

    return parse(text)


def add_parser(stages) -> None:
    reader = stages.add_parser("reader", help="the command reader: free-form commands to task, block and target")
    verbs = reader.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    train = verbs.add_parser("train", help="fit the task and role heads on the seen paraphrases")
    train.add_argument("--out", required=True, help="checkpoint path (.safetensors + .json)")
    train.add_argument("--force", action="store_true", help="replace a checkpoint already at --out")
    train.add_argument("--seed", type=seed_number, default=0)
    train.add_argument("--count", type=_positive_int, default=4000, help="training commands")
    train.add_argument("--eval-count", type=_positive_int, default=1000, help="commands per scored language")
    train.add_argument("--threads", type=_positive_int, default=1)
    train.add_argument("--results", default=None)
    train.add_argument("--json", action="store_true")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(func=cmd_reader_train)
    read = verbs.add_parser("read", help="what the reader understands of one command")
    read.add_argument("command")
    read.add_argument("--colors", type=_colors, default=None, help="the scene's blocks, e.g. red,blue,green")
    read.add_argument("--reader", default=None, help="reader checkpoint (default: the shipped one)")
    read.add_argument("--json", action="store_true")
    read.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)
    read.set_defaults(func=cmd_reader_read)
    bench = verbs.add_parser("bench", help="ms to understand a new command and predict its masks, one core")
    bench.add_argument("--masker", default=None, help="masker checkpoint (default: the shipped Transformer)")
    bench.add_argument("--commands", type=_positive_int, default=50, help="fresh commands timed")
    bench.add_argument("--seed", type=seed_number, default=0)
    bench.add_argument("--results", default=None)
    bench.add_argument("--json", action="store_true")
    bench.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)
    bench.set_defaults(func=cmd_reader_bench)
    refusals = verbs.add_parser("refusals", help="commands that cannot be carried out: refused, and nothing moved")
    refusals.add_argument("--file", default=str(REFUSALS_FILE), help="JSON list of {command, colors, why}")
    refusals.add_argument("--model", choices=("transformer", "unet", "reference"), default="transformer")
    refusals.add_argument("--seed", type=seed_number, default=0)
    refusals.add_argument("--results", default=None)
    refusals.add_argument("--json", action="store_true")
    refusals.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)
    refusals.set_defaults(func=cmd_reader_refusals)
