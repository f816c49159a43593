"""``python -m lgm_lite world bench``: the simulated block world from the command line.

* ``world bench [--trials N] [--seed S] [--blocks B] [--json] [--results PATH]``: the scripted oracle's
  stack and row success, grasp success, seconds per action, render time and peak memory
  (:mod:`lgm_lite.world.bench`), on one core.
* ``world domain [--scenes N] [--frames F] [--seed S] [--json] [--results PATH]``: the shifted (simulated)
  camera of :mod:`lgm_lite.world.domain`: milliseconds per frame on top of a render, and its effects.

As everywhere in lgm_lite (docs/design.md, "Command line"), progress bars go to stderr, ``--json`` makes
the last stdout line one JSON object, and a bad argument exits with status 2 and one line.
"""

from __future__ import annotations

import argparse
import sys
import time

from lgm_lite.cli_support import _emit_metrics, _Parser, _positive_int, seed_number


def _measure(args: argparse.Namespace, measure) -> int:
    """Claim ``--results`` before the work (issue 27, point 2), run ``measure()``, write and print its figures."""
    from lgm_lite.provenance import claim_results_option, results_record, write_results

    claim_results_option(args.results)
    start = time.perf_counter()
    metrics = measure()
    if args.results is not None:
        write_results(args.results, results_record(metrics, args.seed, time.perf_counter() - start))
        print(f"wrote {args.results}", file=sys.stderr)
    _emit_metrics(metrics, args.json, width=28)
    return 0


def cmd_world_bench(args: argparse.Namespace) -> int:
    from lgm_lite.world.bench import run_bench
    from lgm_lite.world.errors import WorldError

    if args.blocks < 2:  # the oracle's stack and row of one block are built before it acts
        raise WorldError(f"--blocks {args.blocks} gives the oracle nothing to build; expected at least 2 blocks")

    return _measure(args, lambda: run_bench(args.trials, args.seed, num_blocks=args.blocks,
                                            progress=not args.no_progress, one_core=True))


def cmd_world_domain(args: argparse.Namespace) -> int:
    """``world domain``: the shifted (simulated) camera's cost on top of a render, and how far it moves the views."""
    from lgm_lite.world.bench import domain_bench

    return _measure(args, lambda: domain_bench(args.scenes, args.frames, args.seed, args.blocks,
                                               progress=not args.no_progress, one_core=True))


def _add_common(verb: argparse.ArgumentParser) -> None:
    """The options both verbs take: seed, blocks per scene, JSON, a results file, no progress bars."""
    verb.add_argument("--seed", type=seed_number, default=0)
    verb.add_argument("--blocks", type=_positive_int, default=4)
    verb.add_argument("--json", action="store_true")
    verb.add_argument("--results", default=None, help="also write a results file with provenance here")
    verb.add_argument("--no-progress", action="store_true")


def add_parser(stages: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``world`` stage, with its verb ``bench``, to ``python -m lgm_lite``'s stages."""
    world = stages.add_parser("world", help="the simulated block world")
    verbs = world.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    bench = verbs.add_parser("bench", help="oracle success, action speed, render speed and memory")
    bench.add_argument("--trials", type=_positive_int, default=100)
    _add_common(bench)
    bench.set_defaults(func=cmd_world_bench)
    domain = verbs.add_parser("domain", help="the shifted (simulated) camera: its cost per frame and its effects")
    domain.add_argument("--scenes", type=_positive_int, default=20)
    domain.add_argument("--frames", type=_positive_int, default=20, help="frames per scene")
    _add_common(domain)
    domain.set_defaults(func=cmd_world_domain)
    return world
