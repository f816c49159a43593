"""``python -m lgm_lite spotq train|eval``: SPOT-Q from the command line (§3, App. A.3).

* ``spotq train --task {stack,row} --actions N --out DIR [--resume | --force] [--export PATH] [--json]`` trains
  a policy with checkpoints and CSV logs in ``DIR`` (:mod:`lgm_lite.spotq.train`). It prints one JSON line of
  the run's figures; with ``--json`` that line also names the task, seed, run folder and exported checkpoint.
  Runs are safe to start, stop and resume (issue 27, point 1; :mod:`lgm_lite.run_folders`): an existing
  non-empty ``DIR`` is refused unless ``--resume`` continues the run it holds (exactly, even after ``kill -9``)
  or ``--force`` starts afresh. ``--resume`` takes the run's own config: an option left out keeps the run's
  value, one given must match it, except ``--actions`` and ``--checkpoint-every``
  (:data:`~lgm_lite.spotq.train.RESUMABLE_FIELDS`). Every argument is checked before any work, and the card
  ``--export`` writes records the command that started the run, each resume's, and their provenance. A policy
  already at ``--export`` is replaced only with ``--force``, or by a ``--resume`` (the run exports again).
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
from dataclasses import asdict, replace
from pathlib import Path

from lgm_lite.cli_support import (
    _emit_json,
    _emit_metrics,
    _Parser,
    _positive_int,
    add_task_argument,
    error_line,
    number_in,
    seed_number,
)

SPOTQ_TASKS = ("stack", "row")
"""SPOT-Q's names of the tasks, as its checkpoints and results record them."""
SHOWN = 40
"""Argument text longer than this is shortened in messages."""
OPTION_FIELDS = {"task": "--task", "seed": "--seed", "blocks": "--blocks", "lr": "--lr",
                 "replay_batch": "--replay-batch", "place_anchor": "--place-anchor", "domain": "--domain",
                 "init_from": "--from", "epsilon_start": "--epsilon-start"}  # fmt: skip
"""The TrainConfig fields ``spotq train`` sets from an option that ``--resume`` checks against the run's."""


def _shown(text: str) -> str:
    return repr(text) if len(text) <= SHOWN else f"{text[: SHOWN - 3]!r}... ({len(text)} characters)"


def _block_counts(text: str) -> list[int]:
    """``--blocks``: comma-separated counts of blocks per scene, each from 1 to 8 (``4`` or ``4,8``)."""
    try:
        counts = [int(v) for v in text.split(",") if v.strip()] if len(text) <= 100 else []
    except ValueError:
        counts = []
    if not counts or any(not 1 <= c <= 8 for c in counts):
        raise argparse.ArgumentTypeError(f"{_shown(text)} is not a list of block counts; expected e.g. 4 or 4,8 "
                                         "(1 to 8)")  # fmt: skip
    return counts


_learning_rate = number_in("a learning rate", 0, low_open=True, example="3e-4")
"""``--lr``: a finite number above 0 (``nan``, ``inf`` and negatives are refused)."""


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _fresh_config(args: argparse.Namespace):
    """The TrainConfig of a new run: the options given, TrainConfig's defaults for the rest."""
    from lgm_lite.spotq.train import TrainConfig

    names = ("seed", "lr", "replay_batch", "place_anchor", "checkpoint_every", "domain", "init_from", "epsilon_start")
    options = {name: getattr(args, name) for name in names if getattr(args, name) is not None}
    blocks = args.blocks or ([4, 8] if args.task == "stack" else [4])
    return TrainConfig(task=args.task, actions=args.actions, blocks=blocks, **options)


def _resumed_config(args: argparse.Namespace, out: Path):
    """The run's own TrainConfig, with ``--actions`` and ``--checkpoint-every`` as given; a TrainError names
    the first option given that differs from the run's value."""
    from lgm_lite.spotq.train import TrainError, config_mismatch, read_run_state, run_config

    state = read_run_state(out)
    run = run_config(state, out)
    given = {name: getattr(args, name) for name in OPTION_FIELDS if getattr(args, name) is not None}
    mismatch = config_mismatch(asdict(run), given)
    if mismatch is not None:
        name, ours, value = mismatch
        flag = OPTION_FIELDS[name]

        def text(v):
            return ",".join(map(str, v)) if isinstance(v, list) else str(v)

        raise TrainError(f"{flag} {text(value)} does not match the run's {name} {text(ours)} in {out}; expected "
                         f"the same {name} to resume it (or leave {flag} out), or --force to start afresh")  # fmt: skip
    config = replace(run, actions=args.actions)
    if args.checkpoint_every is not None:
        config = replace(config, checkpoint_every=args.checkpoint_every)
    if config.actions < state["actions"]:
        raise TrainError(f"--actions {config.actions} is fewer than the {state['actions']} actions the run in {out} "
                         f"has taken; expected at least {state['actions']}")  # fmt: skip
    return config


def _check_export(path: str, force: bool = False, resume: bool = False) -> None:
    """``--export``: a checkpoint path whose files can be written (checked before the run, not after it), with no
    policy there already unless ``force`` or ``resume`` (a resumed run exports again over its earlier export)."""
    from lgm_lite.run_folders import RunFolderError, check_checkpoint_path, shown

    if Path(path).is_dir():
        raise RunFolderError(f"--export {shown(path)} is a folder; expected a checkpoint path in it, such as "
                             f"{shown(Path(path) / 'spotq_stack')}")  # fmt: skip
    target = Path(path).with_suffix(".safetensors")
    for p in (target, target.with_suffix(".json")):
        if p.is_dir():
            raise RunFolderError(f"--export {shown(path)}: {shown(p)} is a folder; expected a checkpoint path such "
                                 "as DIR/spotq_stack")  # fmt: skip
    folder = target.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise RunFolderError(f"--export {shown(path)}: {shown(folder)} is a file; expected a path inside a folder")
    check_checkpoint_path(path, force, "--export", may_replace=resume)


def _export_record(export: str) -> Path:
    """Where ``--export PATH`` writes its training record (claimed before the run,
    :func:`lgm_lite.provenance.claim_results`): a policy exported among the shipped checkpoints
    (``data/checkpoints``, or ``LGM_DATA_DIR``'s) gets ``results/STEM_train.json`` beside the shipped results; one
    exported anywhere else gets ``STEM_train.json`` beside itself, so that it never writes over a shipped record."""
    from lgm_lite.provenance import CHECKPOINTS_DIR, RESULTS_DIR

    checkpoint = Path(export).with_suffix(".safetensors")
    name = f"{checkpoint.stem}_train.json"
    shipped = checkpoint.parent.resolve() == CHECKPOINTS_DIR.resolve()
    return RESULTS_DIR / name if shipped else checkpoint.parent / name


def _export(args: argparse.Namespace, trainer, summary: dict):
    """Write the final policy with a card that records how the run was trained, and its training record."""
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.spotq.checkpoint import save_checkpoint

    first, *later = trainer.sessions
    record = results_record(summary, trainer.config.seed, trainer.wall_seconds, command=first["command"])
    record["git_commit"] = first["git_commit"]  # the code that trained it, not the code at export time
    if later:
        record["resumed"] = later  # each resume's command, commit and start time
    card = {"task": args.task, "train_config": asdict(trainer.config),
            **{k: record[k] for k in record if k != "metrics"}}  # fmt: skip
    exported = save_checkpoint(trainer.net, args.export, card)
    write_results(_export_record(args.export), record)
    print(f"exported {exported}", file=sys.stderr)
    return exported


def cmd_spotq_train(args: argparse.Namespace) -> int:
    from lgm_lite.provenance import claim_results
    from lgm_lite.run_folders import RunFolderError, prepare_run_folder
    from lgm_lite.spotq.train import RUN_FILES, RUN_MARKER, Trainer, TrainError, check_config, training_summary

    try:  # every check before any work (issue 27, point 1)
        if args.export:
            _check_export(args.export, args.force, args.resume)
            claim_results(_export_record(args.export))  # a bad or busy results file: one line (lgm_lite/cli.py)
        if args.resume:
            out = prepare_run_folder(args.out, True, args.force, RUN_MARKER, RUN_FILES)
            config = _resumed_config(args, out)
        else:
            config = check_config(_fresh_config(args))
            if config.init_from is not None:  # a fine-tune's start: read and checked before the folder is made
                from lgm_lite.spotq.network import QNet
                from lgm_lite.spotq.train import start_from

                start_from(QNet(width=config.width), config)
            out = prepare_run_folder(args.out, False, args.force, RUN_MARKER, RUN_FILES)
        trainer = Trainer(config, out, resume=args.resume, progress=not args.no_progress)
    except (RunFolderError, TrainError) as exc:
        return _error(error_line(exc))
    trainer.run()
    summary = training_summary(out)
    exported = _export(args, trainer, summary) if args.export else None
    recent = summary["trial_success"][-50:]
    metrics = {
        "actions": summary["actions"],
        "trials": summary["trials"],
        "recent_trial_success": sum(recent) / max(len(recent), 1),
        "wall_seconds": round(trainer.wall_seconds, 1),
    }
    if args.json:  # the same figures first, then what the run was and where it went
        _emit_json({**metrics, "task": args.task, "seed": config.seed, "out": str(args.out),
                    "checkpoint": None if exported is None else str(exported)})  # fmt: skip
    else:
        print(json.dumps(metrics))
    return 0


def cmd_spotq_eval(args: argparse.Namespace) -> int:
    from lgm_lite.provenance import claim_results, results_record, write_results
    from lgm_lite.spotq.checkpoint import CheckpointError, load_policy
    from lgm_lite.spotq.evaluate import evaluate

    if args.effects is not None and args.domain != "shifted":
        return _error(f"--effects {' '.join(args.effects)}: effects belong to the shifted camera; expected "
                      "--domain shifted with them")  # fmt: skip
    if args.effects is not None:
        from lgm_lite.world.domain import check_effects
        from lgm_lite.world.errors import WorldError

        try:
            check_effects(args.effects)
        except WorldError as exc:
            return _error(error_line(exc))
    from lgm_lite.spotq.evaluate import GOAL

    if args.blocks < GOAL:
        return _error(f"--blocks {args.blocks} is fewer than the {GOAL} blocks the goal needs; expected at least "
                      f"{GOAL}")  # fmt: skip
    if args.results is not None:
        claim_results(args.results)  # checked and held before the trials (issue 27, point 2)
    try:
        policy, _ = load_policy(args.checkpoint, task=args.task)
    except CheckpointError as exc:
        return _error(error_line(exc))
    start = time.perf_counter()
    metrics = evaluate(policy, args.trials, args.seed, args.blocks, progress=not args.no_progress,
                       break_loops=not args.plain_greedy, domain=args.domain, effects=args.effects)  # fmt: skip
    if args.results is not None:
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
    train.add_argument("--resume", action="store_true",
                       help="continue the run in --out from its last checkpoint, with its own config")
    train.add_argument("--force", action="store_true",
                       help="start afresh in an --out that holds a run, removing that run's files; also replace a "
                            "policy already at --export")
    train.add_argument("--seed", type=seed_number, default=None, help="0 to 2**63 - 1 (default 0)")
    train.add_argument("--blocks", type=_block_counts, default=None,
                       help="blocks per scene, e.g. 4,8 (default: 4,8 for stack, 4 for row)")
    train.add_argument("--checkpoint-every", type=_positive_int, default=None,
                       help="actions between checkpoints (default: TrainConfig's, 250)")
    train.add_argument("--lr", type=_learning_rate, default=None,
                       help="Adam learning rate (default: TrainConfig's, 3e-4)")
    train.add_argument("--replay-batch", type=_positive_int, default=None,
                       help="replayed examples per gradient step (default: TrainConfig's, 2)")
    train.add_argument("--place-anchor", choices=("gripper", "block"), default=None,
                       help="what a place puts over its pixel: the gripper (default) or the held block")
    train.add_argument("--domain", choices=("sim", "shifted"), default=None,
                       help="the camera it learns through: the training renderer (default) or the shifted "
                       "(simulated) one (world/domain.py)")
    train.add_argument("--from", dest="init_from", default=None, metavar="CHECKPOINT",
                       help="start from this SPOT-Q checkpoint's weights: a fine-tune (e.g. on --domain shifted)")
    train.add_argument("--epsilon-start", type=number_in("an exploration rate", 0, 1, example="0.1"),
                       default=None,
                       help="exploration at the first action, 0 to 1 (default: TrainConfig's, 0.5; a fine-tune "
                       "wants less)")
    train.add_argument("--export", default=None, help="write the final policy here (.safetensors + .json card)")
    train.add_argument("--json", action="store_true",
                       help="the summary line also names the task, seed, run folder and exported checkpoint")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(func=cmd_spotq_train)
    ev = verbs.add_parser("eval", help="Good Robot's test protocol: trials of at most 30 actions")
    add_task_argument(ev, names=SPOTQ_TASKS, required=True, help="the task the checkpoint was trained for")
    ev.add_argument("--checkpoint", required=True)
    ev.add_argument("--trials", type=_positive_int, default=100)
    ev.add_argument("--seed", type=seed_number, default=0)
    ev.add_argument("--blocks", type=_positive_int, default=4)
    ev.add_argument("--plain-greedy", action="store_true",
                    help="Good Robot's plain greedy protocol: no loop breaking (lgm_lite.spotq.revisits)")
    ev.add_argument("--json", action="store_true")
    ev.add_argument("--domain", choices=("sim", "shifted"), default="sim",
                    help="the camera: the training renderer, or the shifted (simulated) one (world/domain.py)")
    ev.add_argument("--effects", nargs="+", default=None, metavar="EFFECT",
                    help="with --domain shifted: only these of its effects on, the others off (the per-effect "
                    "ablation; names: lgm_lite.world.domain.EFFECTS, e.g. holes plane arm)")
    ev.add_argument("--results", default=None, help="also write a results file with provenance here")
    ev.add_argument("--no-progress", action="store_true")
    ev.set_defaults(func=cmd_spotq_eval)
    return spotq
