"""The command line: ``python -m lgm_lite STAGE VERB [options]`` (DESIGN.md, "Command line").

Progress bars and logs go to stderr. With ``--json`` the last stdout line is
one JSON object holding the run's figures. A bad argument exits non-zero with
one line naming the value and what was expected.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from lgm_lite.world.errors import WorldError


class _Parser(argparse.ArgumentParser):
    """argparse, but errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _int_at_least(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            expected = f"expected a whole number >= {minimum}"
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; {expected}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is too small; expected a whole number >= {minimum}")
        return value

    return parse


_nonnegative_int = _int_at_least(0)
_positive_int = _int_at_least(1)


def _emit_json(payload: dict) -> None:
    sys.stdout.write(json.dumps(payload, sort_keys=False) + "\n")


def _emit_metrics(metrics: dict, as_json: bool, width: int = 22) -> None:
    """A run's figures: one JSON line with ``--json``, else one aligned ``key value`` line each."""
    if as_json:
        _emit_json(metrics)
        return
    for key, value in metrics.items():
        print(f"{key:{width}s} {value}")


def cmd_world_bench(args: argparse.Namespace) -> int:
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.world.bench import run_bench

    start = time.perf_counter()
    metrics = run_bench(args.trials, args.seed, num_blocks=args.blocks, progress=not args.no_progress, one_core=True)
    wall = time.perf_counter() - start
    if args.results:
        write_results(args.results, results_record(metrics, args.seed, wall))
        print(f"wrote {args.results}", file=sys.stderr)
    _emit_metrics(metrics, args.json, width=28)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from lgm_lite.demo import run_demo
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.masker.model import MaskerError
    from lgm_lite.spotq.checkpoint import CheckpointError

    if args.command and args.order:
        print("error: --order and --command both give the goal; expected one of them", file=sys.stderr)
        return 2
    try:
        run_demo(seed=args.seed, order=args.order, out_dir=Path(args.out), as_json=args.json, model=args.model,
                 masker=args.masker, commands=args.command)  # fmt: skip
    except (MaskerError, CheckpointError, GuideError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def cmd_tables(args: argparse.Namespace) -> int:
    from lgm_lite.tables import print_tables, update_readme

    if args.update_readme:
        changed = update_readme()
        print("README.md updated" if changed else "README.md already up to date", file=sys.stderr)
    print_tables()
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from lgm_lite.reproduce import ReproduceError, plan, run_plan, select

    level = "full" if args.full else "quick"
    out = Path(args.out or f"runs/reproduce_{level}")
    try:
        steps = select(plan(level, out), args.only)
    except ReproduceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.dry_run:
        for step in steps:
            print(f"{step.minutes:7.1f} min  {step.command}")
        print(f"{sum(s.minutes for s in steps):7.1f} min in all ({len(steps)} steps, {level} level), into {out}")
        return 0
    summary = run_plan(steps, out)
    table = {s["name"]: s["wall_seconds"] for s in summary["steps"]}
    _emit_metrics({"ok": summary["ok"], "wall_seconds": summary["wall_seconds"], "steps": table}, args.json)
    return 0 if summary["ok"] else 1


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
    if args.export:
        from lgm_lite.provenance import RESULTS_DIR, results_record, write_results
        from lgm_lite.spotq.checkpoint import save_checkpoint

        record = results_record(summary, args.seed, trainer.wall_seconds)
        record["git_commit"] = trainer.git_commit  # the code that trained it, not the code at export time
        card = {"task": args.task, "train_config": asdict(config), **{k: record[k] for k in record if k != "metrics"}}
        path = save_checkpoint(trainer.net, args.export, card)
        write_results(RESULTS_DIR / f"{path.stem}_train.json", record)
        print(f"exported {path}", file=sys.stderr)
    recent = summary["trial_success"][-50:]
    metrics = {
        "actions": summary["actions"],
        "trials": summary["trials"],
        "recent_trial_success": sum(recent) / max(len(recent), 1),
        "wall_seconds": round(trainer.wall_seconds, 1),
    }
    if args.json:
        _emit_json(metrics)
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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m lgm_lite", description=__doc__.splitlines()[0])
    stages = parser.add_subparsers(dest="stage", required=True, parser_class=_Parser)

    demo = stages.add_parser("demo", help="language-guided demo: the shipped models build a stack from commands")
    demo.add_argument("--seed", type=_nonnegative_int, default=7)
    demo.add_argument(
        "--order", type=lambda s: [c.strip() for c in s.split(",") if c.strip()], default=None,
        help="colours bottom to top, comma-separated, e.g. green,yellow,blue,red (default: a seeded order of 4)",
    )  # fmt: skip
    demo.add_argument("--command", action="append", default=None,
                      help="a command in your own words, e.g. 'put the red one on top of the blue block' "
                      "(repeat for several, in order; instead of --order)")
    demo.add_argument("--out", default="lgm_out", help="folder for the HTML replay and PNGs")
    demo.add_argument("--model", choices=("transformer", "unet", "reference"), default="transformer",
                      help="where the masks come from (default: the shipped Transformer masker)")  # fmt: skip
    demo.add_argument("--masker", default=None, help="masker checkpoint (default: the shipped one for --model)")
    demo.add_argument("--json", action="store_true")
    demo.set_defaults(func=cmd_demo)

    world = stages.add_parser("world", help="the simulated block world")
    world_verbs = world.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    bench = world_verbs.add_parser("bench", help="oracle success, action speed, render speed and memory")
    bench.add_argument("--trials", type=_positive_int, default=100)
    bench.add_argument("--seed", type=_nonnegative_int, default=0)
    bench.add_argument("--blocks", type=_positive_int, default=4)
    bench.add_argument("--json", action="store_true")
    bench.add_argument("--results", default=None, help="also write a results file with provenance here")
    bench.add_argument("--no-progress", action="store_true")
    bench.set_defaults(func=cmd_world_bench)

    spotq = stages.add_parser("spotq", help="SPOT-Q: pixel-wise Q-learning of grasp and place")
    spotq_verbs = spotq.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    train = spotq_verbs.add_parser("train", help="train a SPOT-Q policy, with checkpoints and CSV logs")
    train.add_argument("--task", choices=["stack", "row"], required=True)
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
    train.add_argument("--json", action="store_true")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(func=cmd_spotq_train)
    ev = spotq_verbs.add_parser("eval", help="Good Robot's test protocol: trials of at most 30 actions")
    ev.add_argument("--task", choices=["stack", "row"], required=True)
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

    from lgm_lite.commands.cli import add_parser as add_commands_parser  # it imports this module's helpers

    add_commands_parser(stages)
    from lgm_lite.masker.cli import add_parser as add_masker_parser

    add_masker_parser(stages)
    from lgm_lite.guide.cli import add_parser as add_guide_parser

    add_guide_parser(stages)
    from lgm_lite.guide.reader_cli import add_parser as add_reader_parser

    add_reader_parser(stages)

    from lgm_lite.bisk.cli import add_parser as add_bisk_parser

    add_bisk_parser(stages)

    tables = stages.add_parser("tables", help="print every measured table from data/results")
    tables.add_argument("--update-readme", action="store_true", help="rewrite the README's tables from the results")
    tables.set_defaults(func=cmd_tables)

    reproduce = stages.add_parser("reproduce", help="every stage in order, from nothing, into one folder")
    reproduce.add_argument("--full", action="store_true", help="the shipped sizes (hours); default: quick sizes")
    reproduce.add_argument("--out", default=None,
                           help="folder for checkpoints/, results/ and runs/ (default: runs/reproduce_LEVEL; "
                                "`--out data` regenerates the shipped files)")  # fmt: skip
    reproduce.add_argument("--only", nargs="+", default=None, metavar="STAGE",
                           help="run only these stages (they read earlier stages' files from --out)")
    reproduce.add_argument("--dry-run", action="store_true", help="print the plan and its expected time, run nothing")
    reproduce.add_argument("--json", action="store_true")
    reproduce.set_defaults(func=cmd_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except WorldError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
