"""``python -m lgm_lite guide``: language-guided trials (Table 2) and ad-hoc commands (§5.1).

* ``guide --task {stacks,rows} --model {rl-only,unet,transformer,reference} --trials 100 --seed S --json
  [--results PATH]`` runs the guided trials and prints ``task_success``, ``color_success``,
  ``mean_actions`` and ``failure_causes``.
* ``guide --task T --model M --language {template,seen,heldout,side} ...``: the same trials with each
  command drawn (seeded) from that language split (:mod:`lgm_lite.commands.paraphrase`); ``refused``
  is the share of commands the agent refused.
* ``guide --command "put the red one on top of the blue block" [--command ...] [--colors red,blue,...]
  --seed S --json`` builds one seeded scene (the colours given, or those the commands name plus
  seeded others) and carries out each command, in any words, in order: it prints what it understood
  (task, block, target), then every action.

A bad command, an unknown colour or a missing checkpoint exits with code 2 and one line naming
the value and what was expected. Building the parser imports no torch.
"""

from __future__ import annotations

import argparse
import sys
import time

from lgm_lite.cli_support import _emit_json, _emit_metrics, _nonnegative_int, _positive_int, add_task_argument
from lgm_lite.guide import GUIDE_MODELS, GUIDE_TASKS

LANGUAGES = ("template", "seen", "heldout")
"""The trial languages of :data:`lgm_lite.commands.paraphrase.LANGUAGES` (side commands need a recorded place).
Spelt out, so building the parser imports no numpy."""

def _fail(exc: Exception) -> int:
    print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
    return 2


def _colors(text: str) -> list[str]:
    from lgm_lite.world.colors import check_colors
    from lgm_lite.world.errors import WorldError

    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r} names no colour; expected e.g. red,blue,green")
    try:
        return check_colors(names)
    except WorldError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _errors() -> tuple[type[Exception], ...]:
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.masker.model import MaskerError
    from lgm_lite.spotq.checkpoint import CheckpointError
    from lgm_lite.world.errors import WorldError

    return GuideError, MaskerError, CheckpointError, WorldError, FileNotFoundError


def _build_agent(args: argparse.Namespace, world, tasks_needed: tuple[str, ...]):
    from lgm_lite.guide.agent import GuidedAgent, load_policies
    from lgm_lite.guide.maskers import load_mask_source

    policies = load_policies({"stacks": args.spotq_stack, "rows": args.spotq_row}, tasks_needed)
    return GuidedAgent(world, policies, load_mask_source(args.model, world, args.masker))


def cmd_guide_trials(args: argparse.Namespace) -> int:
    import torch

    from lgm_lite.guide.trials import TASK_BLOCKS, evaluate_guided
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.world.scene import BlockWorld

    torch.set_num_threads(args.threads)
    start = time.perf_counter()
    world = BlockWorld(seed=args.seed, num_blocks=TASK_BLOCKS[args.task])
    try:
        agent = _build_agent(args, world, GUIDE_TASKS)  # the reader may read a command as the other task
    except _errors() as exc:
        world.close()
        return _fail(exc)
    metrics = evaluate_guided(agent, args.task, args.trials, args.seed, progress=not args.no_progress,
                              label=f"{args.model} {args.language}", language=args.language)  # fmt: skip
    world.close()
    metrics = {"model": args.model, **metrics, "checkpoints": _checkpoints(args)}
    if args.results:
        write_results(args.results, results_record(metrics, args.seed, time.perf_counter() - start))
        print(f"wrote {args.results}", file=sys.stderr)
    shown = {k: metrics[k] for k in ("model", "task", "language", "trials", "task_success", "color_success",
                                     "mean_actions", "refused", "failure_causes", "seconds_per_action")}  # fmt: skip
    _emit_metrics(shown, args.json, width=20)
    return 0


def _checkpoints(args: argparse.Namespace) -> dict:
    """The checkpoints a run used, as given or the shipped defaults."""
    from lgm_lite.guide.agent import DEFAULT_SPOTQ
    from lgm_lite.guide.maskers import DEFAULT_MASKERS
    from lgm_lite.provenance import CHECKPOINTS_DIR, display_path

    spotq = args.spotq_stack if args.task == "stacks" else args.spotq_row
    used = {"spotq": display_path(spotq or CHECKPOINTS_DIR / DEFAULT_SPOTQ[args.task])}
    if args.model in DEFAULT_MASKERS:
        used["masker"] = display_path(args.masker or CHECKPOINTS_DIR / DEFAULT_MASKERS[args.model])
    return used


def cmd_guide_commands(args: argparse.Namespace) -> int:
    import torch

    from lgm_lite.guide.agent import run_commands, scene_colors_for
    from lgm_lite.guide.commands import check_in_scene, parse_guide_command
    from lgm_lite.guide.trials import TASK_BLOCKS
    from lgm_lite.world.scene import BlockWorld

    torch.set_num_threads(args.threads)
    start = time.perf_counter()
    try:
        needed = tuple(sorted({parse_guide_command(c)[0] for c in args.command}))
        colors = args.colors or scene_colors_for(args.command, TASK_BLOCKS[parse_guide_command(args.command[0])[0]],
                                                 args.seed)  # fmt: skip
        world = BlockWorld(seed=args.seed, colors=colors)
    except _errors() as exc:
        return _fail(exc)
    try:
        for command in args.command:
            check_in_scene(command, world.colors)
        agent = _build_agent(args, world, needed)
    except _errors() as exc:
        world.close()
        return _fail(exc)
    if not args.json:
        print(f"scene seed {args.seed}: blocks {', '.join(world.colors)}")

    def show(step) -> None:
        if not args.json:
            s = step.summary()
            where = f" on {s['placed_on']}" if s["primitive"] == "place" else ""
            mark = "ok" if s["success"] else "FAILED"
            note = f" ({s['put_back']})" if "put_back" in s else ""
            print(f"  {s['primitive']:5s} {s['color'] or 'nothing'}{where}: {mark}{note}", flush=True)

    from lgm_lite.guide.reader import default_reader

    report = []
    for command in args.command:
        if not args.json:
            print(f"{command}\n  understood: {default_reader().read(command).describe()}")
        report += run_commands(agent, [command], on_step=show)
    world.close()
    summary = {"seed": args.seed, "colors": colors, "model": args.model, "commands": report,
               "wall_seconds": round(time.perf_counter() - start, 2)}  # fmt: skip
    if args.json:
        _emit_json(summary)
    else:
        print(", ".join(f"{r['command']!r}: {'done' if r['done'] else 'not done'}" for r in report))
    return 0


def cmd_guide(args: argparse.Namespace) -> int:
    if args.command:
        return cmd_guide_commands(args)
    if args.task is None:
        return _fail(ValueError("guide needs --task {stacks,rows} for trials, or one or more --command"))
    return cmd_guide_trials(args)


def add_parser(stages) -> None:
    guide = stages.add_parser("guide", help="language-guided manipulation: Q' = M * Q (Table 2, ad-hoc commands)")
    add_task_argument(guide, names=GUIDE_TASKS, default=None, help="run guided trials of this task")
    guide.add_argument("--model", choices=GUIDE_MODELS, default="transformer", help="the mask source")
    guide.add_argument("--trials", type=_positive_int, default=100)
    guide.add_argument("--seed", type=_nonnegative_int, default=0)
    guide.add_argument("--language", choices=LANGUAGES, default="template",
                       help="trials: the words of each command (lgm_lite/commands/paraphrase.py)")
    guide.add_argument("--command", action="append", default=None,
                       help="a command in any words to carry out (repeat for several, in order)")  # fmt: skip
    guide.add_argument("--colors", type=_colors, default=None,
                       help="the scene's blocks, e.g. red,blue,green (default: the named colours and seeded others)")
    guide.add_argument("--masker", default=None, help="masker checkpoint (default: the shipped one for --model)")
    guide.add_argument("--spotq-stack", default=None, help="SPOT-Q stack checkpoint (default: the shipped one)")
    guide.add_argument("--spotq-row", default=None, help="SPOT-Q row checkpoint (default: the shipped one)")
    guide.add_argument("--threads", type=_positive_int, default=1, help="torch threads (1 keeps runs identical)")
    guide.add_argument("--results", default=None, help="also write a results file with provenance here")
    guide.add_argument("--json", action="store_true")
    guide.add_argument("--no-progress", action="store_true")
    guide.set_defaults(func=cmd_guide)
