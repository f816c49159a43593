"""``python -m lgm_lite masker train|eval``: the masker from the command line (issue: Table 1 and Table 3).

* ``masker train --model {transformer,unet} --data DIR --out PATH [--embed {learned,static,contextual}]
  [--config {cpu,paper}] [--minutes M]`` trains on ``DIR``'s train split, validates on dev after each
  epoch and keeps the best checkpoint at ``PATH`` (.safetensors + .json).
* ``masker eval --checkpoint PATH --data DIR --split test --json`` prints ``block_accuracy``, ``ies``
  and ``ms_per_example``.
"""

from __future__ import annotations

import argparse
import sys
import time

from lgm_lite.cli import _emit_json, _nonnegative_int, _Parser, _positive_int
from lgm_lite.masker import EMBEDDINGS, MODELS


def _fail(exc: Exception) -> int:
    print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
    return 2


def cmd_masker_train(args: argparse.Namespace) -> int:
    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.train import MaskerConfig, train_masker
    from lgm_lite.provenance import results_record, write_results

    config = MaskerConfig(model=args.model, embed=args.embed, config=args.config, minutes=args.minutes,
                          epochs=args.epochs, seed=args.seed)  # fmt: skip
    start = time.perf_counter()
    try:
        summary = train_masker(args.data, args.out, config, progress=not args.no_progress)
    except (DatasetError, ValueError, OSError) as exc:
        return _fail(exc)
    if args.results:
        write_results(args.results, results_record(summary, args.seed, time.perf_counter() - start))
    best = max(summary["history"], key=lambda h: (h["block_accuracy"], -h["ies"]))
    metrics = {"dev_block_accuracy": best["block_accuracy"], "dev_ies": best["ies"], "steps": summary["steps"],
               "wall_seconds": round(summary["wall_seconds"], 1)}  # fmt: skip
    _emit_json(metrics) if args.json else print(metrics)
    return 0


def cmd_masker_eval(args: argparse.Namespace) -> int:
    from lgm_lite.commands.dataset import load_split
    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.model import MaskerError, load_masker
    from lgm_lite.masker.train import evaluate_masker
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        masker, _ = load_masker(args.checkpoint)
        metrics = evaluate_masker(masker, load_split(args.data, args.split, augment=False))
    except (MaskerError, DatasetError, OSError) as exc:
        return _fail(exc)
    if args.results:
        write_results(args.results, results_record(metrics, None, time.perf_counter() - start))
    _emit_json(metrics) if args.json else print(metrics)
    return 0


def add_parser(stages) -> None:
    masker = stages.add_parser("masker", help="the masker: where to act, from image + command")
    verbs = masker.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    train = verbs.add_parser("train", help="train a Transformer or UNet masker")
    train.add_argument("--model", choices=MODELS, required=True)
    train.add_argument("--data", required=True, help="a dataset folder from `commands build`")
    train.add_argument("--out", required=True, help="checkpoint path (.safetensors + .json)")
    train.add_argument("--embed", choices=EMBEDDINGS, default="learned")
    train.add_argument("--config", choices=("cpu", "paper"), default="cpu")
    train.add_argument("--minutes", type=float, default=10.0, help="wall-clock budget")
    train.add_argument("--epochs", type=_positive_int, default=30)
    train.add_argument("--seed", type=_nonnegative_int, default=0)
    train.add_argument("--results", default=None)
    train.add_argument("--json", action="store_true")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(func=cmd_masker_train)
    ev = verbs.add_parser("eval", help="block accuracy, IES and inference time on a split")
    ev.add_argument("--checkpoint", required=True)
    ev.add_argument("--data", required=True)
    ev.add_argument("--split", default="test")
    ev.add_argument("--results", default=None)
    ev.add_argument("--json", action="store_true")
    ev.set_defaults(func=cmd_masker_eval)
