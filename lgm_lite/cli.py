"""The command line: ``python -m lgm_lite STAGE VERB [options]`` (docs/design.md, "Command line").

Progress bars and logs go to stderr; ``--no-progress`` silences every bar, the
text encoder's included (:func:`~lgm_lite.cli_support.progress_bars`). With
``--json`` the last stdout line is one JSON object holding the run's figures. A
bad argument exits with status 2 and one line naming the value (shortened when
long) and what was expected. A ``--results`` path is checked and claimed by its
verb before the work (:func:`lgm_lite.provenance.claim_results`); :func:`main`
turns a refusal into that one line and gives the claims back when the verb ends.

Each stage owns its verbs in its own ``cli.py`` (``lgm_lite/world/cli.py``, ``lgm_lite/spotq/cli.py``,
``lgm_lite/commands/cli.py``, ``lgm_lite/masker/cli.py``, ``lgm_lite/guide/cli.py`` and
``lgm_lite/guide/reader_cli.py``, ``lgm_lite/bisk/cli.py``, ``lgm_lite/envs/cli.py``), built from the helpers of
:mod:`lgm_lite.cli_support`; this module only registers them, beside the commands that are no stage
(``demo``, ``tables``, ``reproduce``). Nothing in lgm_lite imports this module but ``lgm_lite/__main__.py``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from lgm_lite.bisk.cli import add_parser as add_bisk_parser
from lgm_lite.cli_support import _emit_json as _emit_json  # re-exported for older imports; new code uses cli_support
from lgm_lite.cli_support import _emit_metrics as _emit_metrics
from lgm_lite.cli_support import _int_at_least as _int_at_least
from lgm_lite.cli_support import _nonnegative_int as _nonnegative_int
from lgm_lite.cli_support import _Parser as _Parser
from lgm_lite.cli_support import _positive_int as _positive_int
from lgm_lite.cli_support import error_line, progress_bars, seed_number
from lgm_lite.commands.cli import add_parser as add_commands_parser
from lgm_lite.envs.cli import add_parser as add_envs_parser
from lgm_lite.guide.cli import add_parser as add_guide_parser
from lgm_lite.guide.reader_cli import add_parser as add_reader_parser
from lgm_lite.masker.cli import add_parser as add_masker_parser
from lgm_lite.parallel import ray_help
from lgm_lite.provenance import ResultsPathError, release_results
from lgm_lite.run_folders import RunFolderError
from lgm_lite.spotq.cli import add_parser as add_spotq_parser
from lgm_lite.world.cli import add_parser as add_world_parser
from lgm_lite.world.errors import WorldError


def cmd_demo(args: argparse.Namespace) -> int:
    from lgm_lite.demo import run_demo
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.masker.model import MaskerError
    from lgm_lite.provenance import claim_results_option, results_record, write_results
    from lgm_lite.run_folders import check_output_path
    from lgm_lite.spotq.checkpoint import CheckpointError

    if args.command and args.order:
        print("error: --order and --command both give the goal; expected one of them", file=sys.stderr)
        return 2
    check_output_path(args.out, folder=True)  # before the models load
    claim_results_option(args.results)
    try:
        summary = run_demo(seed=args.seed, order=args.order, out_dir=Path(args.out), as_json=args.json,
                           model=args.model, masker=args.masker, commands=args.command, domain=args.domain)  # fmt: skip
    except (MaskerError, CheckpointError, GuideError) as exc:
        print(f"error: {error_line(exc)}", file=sys.stderr)
        return 2
    if args.results is not None:
        write_results(args.results, results_record(summary, args.seed, summary["wall_seconds"]))
        print(f"wrote {args.results}", file=sys.stderr)
    return 0


def cmd_tables(args: argparse.Namespace) -> int:
    from lgm_lite.tables import print_tables, update_readme

    if args.update_readme:
        changed = update_readme()
        print("README.md updated" if changed else "README.md already up to date", file=sys.stderr)
    print_tables()
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from lgm_lite.parallel import ParallelError, backend
    from lgm_lite.provenance import claim_results_option
    from lgm_lite.reproduce import ReproduceError, plan, run_plan, select
    from lgm_lite.run_folders import check_output_path

    claim_results_option(args.results)  # first: a bad --results is refused before anything else
    if not args.dry_run and (args.results or args.machines):
        print(f"error: {'--results' if args.results else '--machines'} is for --dry-run (the plan's times); expected "
              "--dry-run with it", file=sys.stderr)  # fmt: skip
        return 2
    level = "full" if args.full else "quick"
    out = Path(args.out or f"runs/reproduce_{level}")
    check_output_path(out, folder=True)  # a folder that cannot be made, even for a dry run
    try:
        steps = select(plan(level, out), args.only)
        where = backend(1, 1, args.ray)
    except (ReproduceError, ParallelError) as exc:
        print(f"error: {error_line(exc)}", file=sys.stderr)
        return 2
    if args.dry_run:
        return _dry_run(steps, level, out, args)
    try:
        summary = run_plan(steps, out, where=where)  # refuses a bad folder, record or second run before any step
    except (ReproduceError, ParallelError) as exc:
        print(f"error: {error_line(exc)}", file=sys.stderr)
        return 2
    table = {s["name"]: s["wall_seconds"] for s in summary["steps"]}
    _emit_metrics({"ok": summary["ok"], "wall_seconds": summary["wall_seconds"], "steps": table}, args.json)
    return 0 if summary["ok"] else 1


def _dry_run(steps: list, level: str, out: Path, args: argparse.Namespace) -> int:
    """``reproduce --dry-run``: the plan and its expected minutes, one machine after another and, with
    ``--machines``, its critical path and its makespan on each number of machines (:mod:`lgm_lite.plan_graph`)."""
    import time

    from lgm_lite.plan_graph import plan_times
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    for step in steps:
        print(f"{step.minutes:7.1f} min  {step.command}")
    print(f"{sum(s.minutes for s in steps):7.1f} min in all ({len(steps)} steps, {level} level), into {out}")
    times = plan_times(steps, args.machines or [])
    if args.machines:
        print(f"{times['critical_path_minutes']:7.1f} min on the critical path: {' -> '.join(times['critical_path'])}")
        for n, minutes in times["makespan_minutes"].items():
            print(f"{minutes:7.1f} min on {n} machine(s) (one step at a time each, a step's needs first)")
    if args.results:
        write_results(args.results, results_record({"level": level, **times}, None, time.perf_counter() - start))
    if args.json:  # the same plan, as one JSON line after it
        _emit_json({"level": level, "out": str(out), "minutes": round(sum(s.minutes for s in steps), 1),
                    **({k: v for k, v in times.items() if k != "steps"} if args.machines else {}),
                    "steps": [{"stage": s.stage, "name": s.name, "minutes": s.minutes, "command": s.command,
                               "needs": list(s.needs)} for s in steps]})  # fmt: skip
    return 0


def cmd_notebooks_time(args: argparse.Namespace) -> int:
    """``notebooks time``: run the notebooks at the default level, one at a time; write their times."""
    import time

    from lgm_lite.notebook_times import TIMES_FILE, merge_times, time_notebooks
    from lgm_lite.provenance import claim_results, read_results, results_record, write_results

    path = claim_results(args.results or TIMES_FILE)  # checked and held before the notebooks run
    start = time.perf_counter()
    old = read_results(path) if path.is_file() and path.stat().st_size else None  # merged into
    try:
        run = time_notebooks(args.only, args.empty_cache, progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {error_line(exc)}", file=sys.stderr)
        return 2
    merged = merge_times(old and old["metrics"], run, old and old["git_commit"], old and old.get("machine"))
    write_results(path, results_record(merged, None, time.perf_counter() - start))
    _emit_metrics({"cache": run["cache"], "total_seconds": run["total_seconds"],
                   **{r["notebook"]: r["seconds"] if r["passed"] else f"FAILED: {r['error']}"
                      for r in run["notebooks"]}}, args.json)  # fmt: skip
    return 0 if all(r["passed"] for r in run["notebooks"]) else 1


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m lgm_lite", description=__doc__.splitlines()[0])
    stages = parser.add_subparsers(dest="stage", required=True, parser_class=_Parser)

    demo = stages.add_parser("demo", help="language-guided demo: the shipped models build a stack from commands")
    demo.add_argument("--seed", type=seed_number, default=7)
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
    demo.add_argument("--masker", default=None,
                      help="masker checkpoint (default: the shipped one for --model and --domain)")  # fmt: skip
    demo.add_argument("--domain", choices=("sim", "shifted"), default="sim",
                      help="the camera: sim (the training renderer) or shifted (a simulated second camera, "
                           "App. B.4), which also picks the checkpoints shipped for it")  # fmt: skip
    demo.add_argument("--results", default=None, help="also write the summary as a results file with provenance")
    demo.add_argument("--json", action="store_true")
    demo.add_argument("--no-progress", action="store_true", help="no progress bars, MiniLM's loading bar included")
    demo.set_defaults(func=cmd_demo)

    add_world_parser(stages)
    add_spotq_parser(stages)
    add_commands_parser(stages)
    add_masker_parser(stages)
    add_guide_parser(stages)
    add_reader_parser(stages)
    add_bisk_parser(stages)
    add_envs_parser(stages)

    tables = stages.add_parser("tables", help="print every measured table from data/results")
    tables.add_argument("--update-readme", action="store_true", help="rewrite the README's tables from the results")
    tables.set_defaults(func=cmd_tables)

    notebooks = stages.add_parser("notebooks", help="the notebooks themselves: their measured times")
    verbs = notebooks.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    timing = verbs.add_parser("time", help="run the notebooks at the default level, one at a time, and time them")
    timing.add_argument("--only", nargs="+", default=None, metavar="NN", help="only these notebooks (e.g. 04 05)")
    timing.add_argument("--empty-cache", nargs="?", const="series", choices=("series", "each"), default=None,
                        help="from a new empty cache (a fresh machine): 'series' (default) shared by the notebooks "
                        "in order, 'each' one per notebook; without it, the cache as it is")  # fmt: skip
    timing.add_argument("--results", default=None, help="default: data/results/notebook_times.json")
    timing.add_argument("--json", action="store_true")
    timing.add_argument("--no-progress", action="store_true")
    timing.set_defaults(func=cmd_notebooks_time)

    reproduce = stages.add_parser("reproduce", help="every stage in order, from nothing, into one folder")
    reproduce.add_argument("--full", action="store_true", help="the shipped sizes (hours); default: quick sizes")
    reproduce.add_argument("--out", default=None,
                           help="folder for checkpoints/, results/ and runs/ (default: runs/reproduce_LEVEL; "
                                "`--out data` regenerates the shipped files)")  # fmt: skip
    reproduce.add_argument("--only", nargs="+", default=None, metavar="STAGE",
                           help="run only these stages (they read earlier stages' files from --out)")
    reproduce.add_argument("--dry-run", action="store_true", help="print the plan and its expected time, run nothing")
    reproduce.add_argument("--json", action="store_true",
                           help="the last stdout line is one JSON object: the steps' times, or with --dry-run the plan")
    reproduce.add_argument("--ray", default=None, metavar="ADDRESS",
                           help=ray_help("the steps", "2 CPUs per step") + "; each step starts once the steps "
                           "whose files it reads are done, and --out must be a folder every node sees")  # fmt: skip
    reproduce.add_argument("--machines", type=_positive_int, nargs="+", default=None, metavar="N",
                           help="with --dry-run: the critical path, and the expected wall time on N machines")
    reproduce.add_argument("--results", default=None,
                           help="with --dry-run: write the plan's times there (data/results/reproduce_plan.json)")
    reproduce.set_defaults(func=cmd_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command line; the exit status (2 with one ``error: ...`` line on stderr for a bad input).

    ``--no-progress`` silences every bar for the verb (:func:`~lgm_lite.cli_support.progress_bars`). A
    results path or run folder the verb refuses (:class:`~lgm_lite.provenance.ResultsPathError`,
    :class:`~lgm_lite.run_folders.RunFolderError`: checked before its work) is that one line; the verb's
    claims on its results files are given back when it ends.
    """
    args = build_parser().parse_args(argv)
    try:
        with progress_bars(not getattr(args, "no_progress", False)):
            return args.func(args)
    except (WorldError, ResultsPathError, RunFolderError) as exc:
        print(f"error: {error_line(exc)}", file=sys.stderr)
        return 2
    finally:
        release_results()
