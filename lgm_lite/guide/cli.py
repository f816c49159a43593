"""``python -m lgm_lite guide``: language-guided trials (Table 2) and ad-hoc commands (§5.1).

* ``guide --task {stacks,rows} --model {rl-only,unet,transformer,reference} --trials 100 --seed S --json
  [--results PATH]`` runs the guided trials and prints ``task_success``, ``color_success``,
  ``mean_actions`` and ``failure_causes``. ``--domain shifted`` runs them through the shifted (simulated) camera of
  :mod:`lgm_lite.world.domain` (App. B.4), with the checkpoints shipped for it by default.
* ``guide --task T ... --jobs J`` or ``--ray ADDRESS`` (or ``$LGM_RAY_ADDRESS``) runs the same trials as tasks
  in a local process pool or on Ray (:mod:`lgm_lite.guide.trial_tasks`, docs/cluster.md): the same metrics and
  trials, with the backend and each task's node added to the results file.
* ``guide --task T --model M --language {template,seen,heldout} ...``: the same trials with each
  command drawn (seeded) from that language split (:mod:`lgm_lite.commands.paraphrase`); ``refused``
  is the share of commands the agent refused.
* ``guide --command "put the red one on top of the blue block" [--command ...] [--colors red,blue,...]
  --seed S --json [--results PATH]`` builds one seeded scene (the colours given, or those the commands
  name plus seeded others) and carries out each command, in any words, in order: it prints what it
  understood (task, block, target), then every action. With ``--results``, the run's record (the scene,
  each command's reading, actions and outcome, the checkpoints used) is written with its provenance.

The verbs say the same: ``guide trials --task T ...`` is ``guide --task T ...``, and
``guide run "COMMAND" ["COMMAND" ...] ...`` (or ``guide run --command C ...``) is ``guide --command C ...``,
with the same options and the same output. ``--task`` takes ``stack`` or ``stacks``, ``row`` or ``rows``
and records ``stacks``/``rows``.

A bad command, an unknown colour, a missing checkpoint or a ``--results`` path that cannot be written
(checked before the models load) exits with code 2 and one line naming the value (shortened when long)
and what was expected. ``--no-progress`` silences every bar. Building the parser imports no torch.
"""

from __future__ import annotations

import argparse
import sys
import time

from lgm_lite.cli_support import (
    _emit_json,
    _emit_metrics,
    _Parser,
    _positive_int,
    add_task_argument,
    error_line,
    fail,
    seed_number,
    shorten,
)
from lgm_lite.guide import GUIDE_MODELS, GUIDE_TASKS
from lgm_lite.parallel import ray_help
from lgm_lite.provenance import claim_results_option

RULES = ("revisit-memory", "inner-face", "row-room")
"""lgm_lite's fusion rules (:data:`lgm_lite.guide.fusion.RULES`), spelt out so building the parser imports no numpy."""
LANGUAGES = ("template", "seen", "heldout")
"""The trial languages of :data:`lgm_lite.commands.paraphrase.LANGUAGES` (side commands need a recorded place).
Spelt out, so building the parser imports no numpy."""
DOMAINS = ("sim", "shifted")
"""The camera domains of :data:`lgm_lite.world.domain.DOMAINS`, spelt out so building the parser imports no numpy."""

def _colors(text: str) -> list[str]:
    from lgm_lite.world.colors import check_colors
    from lgm_lite.world.errors import WorldError

    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{shorten(text)} names no colour; expected e.g. red,blue,green")
    try:
        return check_colors(names)
    except WorldError as exc:
        raise argparse.ArgumentTypeError(error_line(exc)) from None


def _errors() -> tuple[type[Exception], ...]:
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.masker.model import MaskerError
    from lgm_lite.parallel import ParallelError
    from lgm_lite.spotq.checkpoint import CheckpointError
    from lgm_lite.world.errors import WorldError

    return GuideError, MaskerError, CheckpointError, WorldError, FileNotFoundError, ParallelError


def _spec(args: argparse.Namespace, task: str | None = None):
    """The run's :class:`~lgm_lite.guide.trial_tasks.AgentSpec`: what a worker needs to build its agent."""
    from lgm_lite.guide.trial_tasks import AgentSpec

    return AgentSpec(task or args.task, args.model, args.domain, args.masker, args.spotq_stack, args.spotq_row,
                     tuple(getattr(args, "without", None) or ()), args.threads)  # fmt: skip


def _build_agent(args: argparse.Namespace, world, tasks_needed: tuple[str, ...]):
    from lgm_lite.guide.trial_tasks import build_agent

    return build_agent(_spec(args, task=getattr(args, "task", None) or "stacks"), world, tasks_needed)


def cmd_guide_backends(args: argparse.Namespace) -> int:
    """``guide backends``: Table 2's six cells on the pool and on a local Ray (:mod:`lgm_lite.guide.backend_bench`)."""
    claim_results_option(args.results)

    from lgm_lite.guide.backend_bench import backend_benchmark
    from lgm_lite.parallel import ParallelError
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        metrics = backend_benchmark(args.trials, args.seed, args.jobs, progress=not args.no_progress)
    except (ParallelError, FileNotFoundError) as exc:
        return fail(exc)
    if args.results is not None:
        write_results(args.results, results_record(metrics, args.seed, time.perf_counter() - start))
    shown = {k: v for k, v in metrics.items() if k != "cells"}
    _emit_metrics(shown, args.json, width=20)
    return 0 if metrics["all_same_results"] else 1


def cmd_guide_trials(args: argparse.Namespace) -> int:
    claim_results_option(args.results)  # first: before the imports of torch, the data and the models

    import torch

    from lgm_lite.parallel import backend
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.world.domain import domain_label

    torch.set_num_threads(args.threads)
    start = time.perf_counter()
    try:
        _check_masker_read(args)
        where = backend(args.jobs, args.threads, args.ray)
        metrics, spread = _run_trials(args, where)
    except _errors() as exc:
        return fail(exc)
    metrics = {"model": args.model, "without": sorted(args.without or []), **metrics,
               "domain": domain_label(args.domain), "checkpoints": _checkpoints(args, args.task)}  # fmt: skip
    if args.results is not None:
        record = results_record(metrics, args.seed, time.perf_counter() - start)
        write_results(args.results, record if spread is None else {**record, **spread})
        print(f"wrote {args.results}", file=sys.stderr)
    shown = {k: metrics[k] for k in ("model", "without", "task", "language", "domain", "trials", "task_success",
                                     "color_success", "mean_actions", "refused", "failure_causes",
                                     "seconds_per_action")}  # fmt: skip
    _emit_metrics(shown, args.json, width=20)
    return 0


def _run_trials(args: argparse.Namespace, where) -> tuple[dict, dict | None]:
    """The trials' metrics: in this process as before (``where`` serial), or as tasks on ``where``
    (:mod:`lgm_lite.guide.trial_tasks`), with their provenance (the backend, each task's node)."""
    from lgm_lite.guide.trials import TASK_BLOCKS, evaluate_guided
    from lgm_lite.world.scene import BlockWorld

    if not where.serial:
        from lgm_lite.guide.trial_tasks import evaluate_guided_tasks

        _check_checkpoints(args)  # here, in one line, rather than in every worker
        return evaluate_guided_tasks(_spec(args), args.trials, args.seed, where, language=args.language,
                                     progress=not args.no_progress)  # fmt: skip
    world = BlockWorld(seed=args.seed, num_blocks=TASK_BLOCKS[args.task], domain=args.domain)
    try:
        agent = _build_agent(args, world, GUIDE_TASKS)  # the reader may read a command as the other task
        return evaluate_guided(agent, args.task, args.trials, args.seed, progress=not args.no_progress,
                               label=f"{args.model} {args.language}", language=args.language), None  # fmt: skip
    finally:
        world.close()


def _check_checkpoints(args: argparse.Namespace) -> None:
    """Load the run's checkpoints once here, so that a missing or corrupt one is one line before any task runs."""
    from lgm_lite.world.scene import BlockWorld

    with BlockWorld(seed=args.seed, num_blocks=4, domain=args.domain) as world:
        _build_agent(args, world, GUIDE_TASKS)


def _checkpoints(args: argparse.Namespace, *tasks: str) -> dict:
    """The checkpoints a run used, as given or the shipped defaults: the SPOT-Q policy of each task in
    ``tasks`` (one task: under ``spotq``; several: under ``spotq_stacks``, ``spotq_rows``) and the masker."""
    from lgm_lite.guide.agent import shipped_spotq
    from lgm_lite.guide.maskers import DEFAULT_MASKERS, shipped_masker
    from lgm_lite.provenance import display_path

    given = {"stacks": args.spotq_stack, "rows": args.spotq_row}
    spotq = {task: display_path(given[task] or shipped_spotq(task, args.domain)) for task in tasks}
    used = {"spotq": spotq[tasks[0]]} if len(tasks) == 1 else {f"spotq_{task}": path for task, path in spotq.items()}
    if args.model in DEFAULT_MASKERS:
        used["masker"] = display_path(args.masker or shipped_masker(args.model, args.domain))
    return used


def cmd_guide_commands(args: argparse.Namespace) -> int:
    claim_results_option(args.results)  # first: before the imports of torch, the data and the models

    import torch

    from lgm_lite.guide.agent import run_commands, scene_colors_for
    from lgm_lite.guide.commands import check_in_scene, parse_guide_command
    from lgm_lite.guide.trials import TASK_BLOCKS
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.world.domain import domain_label
    from lgm_lite.world.scene import BlockWorld

    torch.set_num_threads(args.threads)
    start = time.perf_counter()
    try:
        needed = tuple(sorted({parse_guide_command(c)[0] for c in args.command}))
        _check_given_task(args, needed)
        colors = args.colors or scene_colors_for(args.command, TASK_BLOCKS[parse_guide_command(args.command[0])[0]],
                                                 args.seed)  # fmt: skip
        world = BlockWorld(seed=args.seed, colors=colors, domain=args.domain)
    except _errors() as exc:
        return fail(exc)
    try:
        for command in args.command:
            check_in_scene(command, world.colors)
        agent = _build_agent(args, world, needed)
    except _errors() as exc:
        world.close()
        return fail(exc)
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
    wall = time.perf_counter() - start
    summary = {"seed": args.seed, "colors": colors, "model": args.model, "domain": domain_label(args.domain),
               "commands": report, "wall_seconds": round(wall, 2)}  # fmt: skip
    if args.results is not None:
        metrics = {"model": args.model, "without": sorted(getattr(args, "without", None) or []), "seed": args.seed,
                   "domain": domain_label(args.domain), "colors": colors, "commands": report,
                   "commands_done": sum(r["done"] for r in report),
                   "checkpoints": _checkpoints(args, *needed)}  # fmt: skip
        write_results(args.results, results_record(metrics, args.seed, wall))
        print(f"wrote {args.results}", file=sys.stderr)
    if args.json:
        _emit_json(summary)
    else:
        print(", ".join(f"{r['command']!r}: {'done' if r['done'] else 'not done'}" for r in report))
    return 0


def _check_given_task(args: argparse.Namespace, needed: tuple[str, ...]) -> None:
    """``--task`` beside ``--command`` must be the task the commands ask for (and :func:`_check_masker_read`);
    else a one-line :class:`~lgm_lite.guide.commands.GuideError` rather than an option left unused."""
    from lgm_lite.guide.commands import GuideError

    task = getattr(args, "task", None)
    if task is not None and set(needed) != {task}:
        raise GuideError(f"--task {task} with commands that ask for {' and '.join(needed)}; expected the task of "
                         "the commands, or no --task (the commands say it)")  # fmt: skip
    _check_masker_read(args)


def _check_masker_read(args: argparse.Namespace) -> None:
    """``--masker`` must be read by the mask source (``--model``): RL only and the reference masks read none."""
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.guide.maskers import DEFAULT_MASKERS

    if getattr(args, "masker", None) is not None and args.model not in DEFAULT_MASKERS:
        raise GuideError(f"--masker with --model {args.model}, which reads no masker; expected --model "
                         f"{' or '.join(DEFAULT_MASKERS)} with --masker")  # fmt: skip


def cmd_guide(args: argparse.Namespace) -> int:
    if args.command:
        return cmd_guide_commands(args)
    if args.task is None:
        return fail(ValueError("guide needs --task {stacks,rows} for trials, or one or more --command"))
    return cmd_guide_trials(args)


def cmd_guide_run(args: argparse.Namespace) -> int:
    """``guide run COMMAND ...``: the commands given as arguments (or with ``--command``), carried out in order."""
    if args.words and args.command:
        return fail(ValueError("commands given both as arguments and with --command; expected one of the two"))
    args.command = args.words or args.command
    if not args.command:
        return fail(ValueError("guide run needs one or more commands; expected e.g. "
                                "guide run 'put the red one on top of the blue block'"))  # fmt: skip
    return cmd_guide_commands(args)


def _defaults(verb: bool):
    """An option's default: its value for ``guide`` itself; none for a verb, so that one not given to the verb
    keeps ``guide``'s (given before the verb, or its default)."""
    return (lambda value: argparse.SUPPRESS) if verb else (lambda value: value)


def _agent_options(parser: argparse.ArgumentParser, default) -> None:
    """The mask source, checkpoints, seed, threads, ``--json``, ``--results`` and ``--no-progress``, as every form
    of ``guide`` takes them."""
    parser.add_argument("--model", choices=GUIDE_MODELS, default=default("transformer"),
                        help="the mask source (default: transformer)")  # fmt: skip
    parser.add_argument("--seed", type=seed_number, default=default(0), help="default: 0")
    parser.add_argument("--domain", choices=DOMAINS, default=default("sim"),
                        help="the camera: sim (the training renderer, the default) or shifted (a simulated second "
                             "camera, lgm_lite/world/domain.py); it also picks the shipped checkpoints")  # fmt: skip
    parser.add_argument("--masker", default=default(None),
                        help="masker checkpoint (default: the shipped one for --model and --domain)")  # fmt: skip
    parser.add_argument("--spotq-stack", default=default(None),
                        help="SPOT-Q stack checkpoint (default: the shipped one for --domain)")  # fmt: skip
    parser.add_argument("--spotq-row", default=default(None),
                        help="SPOT-Q row checkpoint (default: the shipped one for --domain)")  # fmt: skip
    parser.add_argument("--threads", type=_positive_int, default=default(1),
                        help="torch threads (default 1, which keeps runs identical)")  # fmt: skip
    parser.add_argument("--json", action="store_true", default=default(False))
    parser.add_argument("--results", default=default(None),
                        help="also write a results file with provenance here (checked before the models load)")
    parser.add_argument("--no-progress", action="store_true", default=default(False),
                        help="no progress bars, the text encoder's included")


def _trial_options(parser: argparse.ArgumentParser, default) -> None:
    parser.add_argument("--trials", type=_positive_int, default=default(100), help="default: 100")
    parser.add_argument("--jobs", type=_positive_int, default=default(1),
                        help="trials run in this many local processes (default 1: in this one, one after another)")
    parser.add_argument("--ray", default=default(None), metavar="ADDRESS", help=ray_help("the trials"))
    parser.add_argument("--language", choices=LANGUAGES, default=default("template"),
                        help="trials: the words of each command (lgm_lite/commands/paraphrase.py; default: template)")
    parser.add_argument("--without", action="append", choices=RULES, default=default(None), metavar="RULE",
                        help="turn off one of lgm_lite's fusion rules (an ablation; repeat for several): "
                             + ", ".join(RULES))  # fmt: skip


def _command_options(parser: argparse.ArgumentParser, default) -> None:
    parser.add_argument("--command", action="append", default=default(None),
                        help="a command in any words to carry out (repeat for several, in order)")  # fmt: skip
    parser.add_argument("--colors", type=_colors, default=default(None),
                        help="the scene's blocks, e.g. red,blue,green (default: the named colours and seeded others)")


class _TrialsOnly(argparse.Action):
    """An option of the trials given to ``guide run``: one line saying where it belongs (argparse would report it,
    with the commands after it, as one unrecognised argument)."""

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string} is an option of the trials (guide trials --task T {option_string} ...); "
                     "expected guide run to get only commands and the agent's options")  # fmt: skip


def add_parser(stages) -> None:
    """Add ``guide``, with its verbs ``trials`` and ``run`` beside the older flag forms, to the stages.

    ``guide --task T ...`` (trials) and ``guide --command C ...`` (commands) keep working as they did.
    The verbs leave an option they are not given to ``guide``'s own, so ``guide --seed 3 trials --task rows``
    and ``guide trials --task rows --seed 3`` are the same run.
    """
    guide = stages.add_parser("guide", help="language-guided manipulation: Q' = M * Q (Table 2, ad-hoc commands)")
    add_task_argument(guide, names=GUIDE_TASKS, default=None, help="run guided trials of this task")
    _agent_options(guide, _defaults(verb=False))
    _trial_options(guide, _defaults(verb=False))
    _command_options(guide, _defaults(verb=False))
    guide.set_defaults(func=cmd_guide)

    verbs = guide.add_subparsers(dest="verb", parser_class=_Parser, metavar="{trials,run,backends}",
                                 description="or no verb: --task T for trials, --command C to carry commands out")
    trials = verbs.add_parser("trials", help="guided trials of one task: Table 2's metrics (as guide --task)")
    add_task_argument(trials, names=GUIDE_TASKS, required=True, help="the trials' task")
    _agent_options(trials, _defaults(verb=True))
    _trial_options(trials, _defaults(verb=True))
    trials.set_defaults(func=cmd_guide_trials)
    run = verbs.add_parser("run", help="carry out commands in any words in one seeded scene (as guide --command)")
    run.add_argument("words", nargs="*", default=[], metavar="COMMAND",
                     help="a command in any words, e.g. 'put the red one on top of the blue block' (several: in order)")
    _agent_options(run, _defaults(verb=True))
    _command_options(run, _defaults(verb=True))
    for option in ("--language", "--without", "--trials", "--jobs", "--ray"):  # named, not lumped with the words
        run.add_argument(option, action=_TrialsOnly, default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    run.set_defaults(func=cmd_guide_run)
    bench = verbs.add_parser("backends", help="Table 2's trials on a local Ray and on the process pool, side by "
                             "side: wall times and whether the results agree (lgm_lite/guide/backend_bench.py)")
    bench.add_argument("--jobs", type=_positive_int, default=2, help="processes in the pool, CPUs of the Ray")
    for name, kwargs in (("--trials", {"type": _positive_int, "help": "trials per cell (default: guide's, 100)"}),
                         ("--seed", {"type": seed_number}), ("--results", {}),
                         ("--json", {"action": "store_true"}), ("--no-progress", {"action": "store_true"})):
        bench.add_argument(name, default=argparse.SUPPRESS, **kwargs)  # not given: guide's own value
    bench.set_defaults(func=cmd_guide_backends)
