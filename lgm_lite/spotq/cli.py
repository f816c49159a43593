"""``python -m lgm_lite spotq train|eval``: SPOT-Q from the command line (§3, App. A.3).

* ``spotq train --task {stack,row} --actions N --out DIR [--resume] [--export PATH] [--json]`` trains a
  policy with checkpoints and CSV logs in ``DIR`` (:mod:`lgm_lite.spotq.train`); ``--resume`` continues
  from the folder's last checkpoint. It prints one JSON line of the run's figures; with ``--json`` that
  line also names the task, seed, run folder and exported checkpoint.
* ``spotq eval --task {stack,row} --checkpoint PATH [--trials N] [--blocks B] [--plain-greedy] --json``:
  Good Robot's test protocol (:mod:`lgm_lite.spotq.evaluate`).

``--task`` takes ``stack`` or ``stacks``, ``row`` or ``rows``; SPOT-Q records the singular (its
checkpoints ``spotq_stack``/``spotq_row``, their cards and its results), so that is the name it prints.
As everywhere in lgm_lite (docs/design.md, "Command line"), progress bars go to stderr, ``--json``
makes the last stdout line one JSON object, and a bad argument exits with status 2 and one line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict

from lgm_lite.cli_support import _emit_json, _emit_metrics, _nonnegative_int, _Parser, _positive_int, add_task_argument

SPOTQ_TASKS = ("stack", "row")
"""SPOT-Q's names of the tasks, as its checkpoints and results record them."""


def _block_counts(text: str) -> list[int]:
    try:
        counts = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        counts = []
    if not counts or any(not 1 <= c <= 8 for c in counts):
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of block counts; expected e.g. 4 or 4,8 (1 to 8)")
    return counts


def cmd_spotq_train(args: argparse.Namespace) -> int:
    from lgm_lite.spotq.train import TrainConfig, Trainer, training_summary

    blocks = args.blocks or ([4, 8] if args.task == "stack" else [4])
    tuned = ("lr", "replay_batch", "place_anchor")
    options = {name: getattr(args, name) for name in tuned if getattr(args, name) is not None}
    config = TrainConfig(
        task=args.task,
        actions=args.actions,
        seed=args.seed,
        blocks=blocks,
        checkpoint_every=args.checkpoint_every,
        **options,
    )
    trainer = Trainer(config, args.out, resume=args.resume, progress=not args.no_progress)
    trainer.run()
    summary = training_summary(args.out)
    exported = None
    if args.export:
        from lgm_lite.provenance import RESULTS_DIR, results_record, write_results
        from lgm_lite.spotq.checkpoint import save_checkpoint

        record = results_record(summary, args.seed, trainer.wall_seconds)
        record["git_commit"] = trainer.git_commit  # the code that trained it, not the code at export time
        card = {"task": args.task, "train_config": asdict(config), **{k: record[k] for k in record if k != "metrics"}}
        exported = save_checkpoint(trainer.net, args.export, card)
        write_results(RESULTS_DIR / f"{exported.stem}_train.json", record)
        print(f"exported {exported}", file=sys.stderr)
    recent = summary["trial_success"][-50:]
    metrics = {
        "actions": summary["actions"],
        "trials": summary["trials"],
        "recent_trial_success": sum(recent) / max(len(recent), 1),
        "wall_seconds": round(trainer.wall_seconds, 1),
    }
    if args.json:  # the same figures first, then what the run was and where it went
        _emit_json({**metrics, "task": args.task, "seed": args.seed, "out": str(args.out),
                    "checkpoint": None if exported is None else str(exported)})  # fmt: skip
    else:
        print(json.dumps(metrics))
    return 0


def cmd_spotq_eval(args: argparse.Namespace) -> int:
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.spotq.checkpoint import CheckpointError, load_policy
    from lgm_lite.spotq.evaluate import evaluate

    try:
        policy, _ = load_policy(args.checkpoint, task=args.task)
    except CheckpointError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    metrics = evaluate(policy, args.trials, args.seed, args.blocks, progress=not args.no_progress,
                       break_loops=not args.plain_greedy)  # fmt: skip
    if args.results:
        write_results(args.results, results_record(metrics, args.seed, time.perf_counter() - start))
    _emit_metrics(metrics, args.json)
    return 0


def add_parser(stages: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``spotq`` stage, with its verbs ``train`` and ``eval``, to ``python -m lgm_lite``'s stages."""
    spotq = stages.add_parser("spotq", help="SPOT-Q: pixel-wise Q-learning of grasp and place")
    verbs = spotq.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    train = verbs.add_parser("train", help="train a SPOT-Q policy, with checkpoints and CSV logs")
    add_task_argument(train, names=SPOTQ_TASKS, required=True, help="the task to learn")
    train.add_argument("--actions", type=_positive_int, required=True)
    train.add_argument("--out", required=True, help="run folder: logs, checkpoint and replay")
    train.add_argument("--resume", action="store_true", help="continue from the run folder's last checkpoint")
    train.add_argument("--seed", type=_nonnegative_int, default=0)
    train.add_argument("--blocks", type=_block_counts, default=None, help="blocks per scene, e.g. 4,8")
    train.add_argument("--checkpoint-every", type=_positive_int, default=250)
    train.add_argument("--lr", type=float, default=None, help="Adam learning rate (default: TrainConfig's, 3e-4)")
    train.add_argument("--replay-batch", type=_positive_int, default=None,
                       help="replayed examples per gradient step (default: TrainConfig's, 2)")
    train.add_argument("--place-anchor", choices=("gripper", "block"), default=None,
                       help="what a place puts over its pixel: the gripper (default) or the held block")
    train.add_argument("--export", default=None, help="write the final policy here (.safetensors + .json card)")
    train.add_argument("--json", action="store_true",
                       help="the summary line also names the task, seed, run folder and exported checkpoint")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(func=cmd_spotq_train)
    ev = verbs.add_parser("eval", help="Good Robot's test protocol: trials of at most 30 actions")
    add_task_argument(ev, names=SPOTQ_TASKS, required=True, help="the task the checkpoint was trained for")
    ev.add_argument("--checkpoint", required=True)
    ev.add_argument("--trials", type=_positive_int, default=100)
    ev.add_argument("--seed", type=_nonnegative_int, default=0)
    ev.add_argument("--blocks", type=_positive_int, default=4)
    ev.add_argument("--plain-greedy", action="store_true",
                    help="Good Robot's plain greedy protocol: no loop breaking (lgm_lite.spotq.revisits)")
    ev.add_argument("--json", action="store_true")
    ev.add_argument("--results", default=None, help="also write a results file with provenance here")
    ev.add_argument("--no-progress", action="store_true")
    ev.set_defaults(func=cmd_spotq_eval)
    return spotq
