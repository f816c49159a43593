"""``python -m lgm_lite bisk filter|stats|port``: the Bisk et al. data from the command line (§4.4, App. C).

* ``bisk filter --out FILE [--json]``: the physical-feasibility filter; writes the kept
  moves as JSON lines ``{"filename", "start", "finish"}`` and prints kept/total per split.
* ``bisk stats [--json] [--results PATH]``: Table 6 for all, single-block and feasible moves;
  with ``--results``, a results file with provenance (``data/results/bisk_table6.json``).
* ``bisk port``: renders every state into the cache (colour, heightmap, block ids).

Every verb takes ``--dir`` (default: ``LGM_BISK_DIR``, else the cache, downloading when online),
``--configs N`` (the first N configurations of each split) and ``--no-progress``.
Progress bars go to stderr; with ``--json`` the last stdout line is one JSON object;
a bad argument or missing data exits with status 2 and one line naming the value and what was expected.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from lgm_lite.cli import _emit_json, _Parser, _positive_int


def _fail(exc: Exception) -> int:
    message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    print(f"error: {message}", file=sys.stderr)
    return 2


def _kept_lines(filtered: dict) -> str:
    lines = [
        json.dumps({"filename": m.filename, "start": m.start, "finish": m.finish})
        for f in filtered.values()
        for m in f.kept
    ]
    return "".join(line + "\n" for line in lines)


def cmd_bisk_filter(args: argparse.Namespace) -> int:
    from lgm_lite.bisk.loader import BiskError
    from lgm_lite.bisk.statistics import filter_all
    from lgm_lite.provenance import atomic_write_text

    start = time.perf_counter()
    try:
        filtered = filter_all(args.dir, args.configs, progress=not args.no_progress)
        atomic_write_text(args.out, _kept_lines(filtered))
    except (BiskError, OSError) as exc:
        return _fail(exc)
    summary = {split: f.summary() for split, f in filtered.items()}
    for split, s in summary.items():
        print(
            f"{split:5s} kept {s['kept']}/{s['total']} moves ({s['kept_utterances']}/{s['total_utterances']} "
            f"utterances); removed: {', '.join(f'{k} {v}' for k, v in s['reasons'].items() if k != 'feasible')}"
        )
    print(f"wrote {args.out}", file=sys.stderr)
    if args.json:
        payload = {split: {k: s[k] for k in ("kept", "total", "kept_utterances", "total_utterances", "reasons")}
                   for split, s in summary.items()}  # fmt: skip
        payload["kept"] = sum(s["kept"] for s in summary.values())
        payload["total"] = sum(s["total"] for s in summary.values())
        payload["wall_seconds"] = round(time.perf_counter() - start, 1)
        _emit_json(payload)
    return 0


def cmd_bisk_stats(args: argparse.Namespace) -> int:
    from lgm_lite.bisk.loader import BiskError, bisk_dir, verify
    from lgm_lite.bisk.statistics import filter_all, table6_metrics
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        folder = bisk_dir(args.dir)
        metrics = table6_metrics(filter_all(folder, args.configs, progress=not args.no_progress))
    except (BiskError, OSError) as exc:
        return _fail(exc)
    metrics["published_files"] = all(verify(folder).values())
    wall = time.perf_counter() - start
    if args.results:
        write_results(args.results, results_record(metrics, None, wall))
        print(f"wrote {args.results}", file=sys.stderr)
    if args.json:
        _emit_json(metrics)
        return 0
    print(f"{'data':14s} {'configs':>7s} {'types':>6s} {'tokens':>8s} {'utterances':>10s} {'mean length':>11s}")
    for name, row in metrics["table6"].items():
        print(
            f"{name:14s} {row['configs']:7d} {row['types']:6d} {row['tokens']:8d} {row['utterances']:10d} "
            f"{row['mean_length']:11.1f}"
        )
    return 0


def cmd_bisk_port(args: argparse.Namespace) -> int:
    from lgm_lite.bisk.loader import SPLITS, BiskError, load_split
    from lgm_lite.bisk.port import render_cache_path, render_split

    timings = {}
    try:
        for split in SPLITS:
            start = time.perf_counter()
            configs = load_split(split, args.dir)[: args.configs]
            renders = render_split(split, configs=configs, progress=not args.no_progress, refresh=args.force)
            timings[split] = {
                "states": int(len(renders.color)),
                "seconds": round(time.perf_counter() - start, 1),
                "cache": str(render_cache_path(split, configs)),
            }
    except (BiskError, OSError) as exc:
        return _fail(exc)
    for split, t in timings.items():
        print(f"{split:5s} {t['states']} states in {t['seconds']} s -> {t['cache']}")
    if args.json:
        _emit_json(timings)
    return 0


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dir", default=None, help="folder with the three v2 files (default: LGM_BISK_DIR or cache)")
    parser.add_argument("--configs", type=_positive_int, default=None, help="the first N configurations per split")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--no-progress", action="store_true")


def add_parser(stages: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``bisk`` stage, with its verbs ``filter``, ``stats`` and ``port``, to ``python -m lgm_lite``."""
    bisk = stages.add_parser("bisk", help="the Bisk et al. blocks data (paper §4.4, §5.2, App. C)")
    verbs = bisk.add_subparsers(dest="verb", required=True, parser_class=_Parser)

    filt = verbs.add_parser("filter", help="the physical-feasibility filter; write the kept moves as JSON lines")
    filt.add_argument("--out", required=True, help="file for the kept moves ({filename, start, finish} per line)")
    _common(filt)
    filt.set_defaults(func=cmd_bisk_filter)

    stats = verbs.add_parser("stats", help="Table 6: configurations, types, tokens, utterances, mean length")
    stats.add_argument("--results", default=None, help="also write a results file with provenance here")
    _common(stats)
    stats.set_defaults(func=cmd_bisk_stats)

    port = verbs.add_parser("port", help="render every state in the PyBullet world into the cache")
    port.add_argument("--force", action="store_true", help="render again even when the cache has the renders")
    _common(port)
    port.set_defaults(func=cmd_bisk_port)
    return bisk
