"""``python -m lgm_lite bisk filter|stats|port|train|eval|grid|probe``: the Bisk et al. data (§4.4, §5.2, App. C).

* ``bisk filter --out FILE [--calibration C] [--subset paper-train] [--results PATH] [--json]``: the
  physical-feasibility filter; writes the kept moves as JSON lines ``{"filename", "start", "finish"}`` and prints
  kept/total per split; ``--calibration`` picks its criteria (``paper``, calibrated on train against the authors'
  subset; ``lgm``, the first tolerances; ``paper-convention``, ``paper`` with a stack limit for each height
  convention; ``paper-support``, the default, ``paper-convention`` with the static support check);
  ``--subset paper-train`` also compares train with the authors' subset (precision, recall, Jaccard, the
  disagreements by reason, the calibration's grid search and its leave-one-configuration-out check).
* ``bisk stats [--json] [--results PATH]``: Table 6 for all, single-block and feasible moves;
  with ``--results``, a results file with provenance (``data/results/bisk_table6.json``).
* ``bisk port``: renders every state into the cache (colour, heightmap, block ids).
* ``bisk train --model M --embed E --input I --k K [--no-recon] [--feasible] [--calibration C] [--subset paper-train]
  --out DIR``: one cell of Tables 7/8 (``--subset paper-train``: trained on the authors' own train subset, dev and
  test from the ``paper`` calibration); ``bisk eval --checkpoint PATH --split {dev,test} [--feasible] [--calibration
  C] --json``: its metrics (on the checkpoint's own feasible subset unless ``--calibration`` names another);
  ``bisk grid [--feasible] [--recipe R ...] [--only CELL ...] [--jobs J] [--threads T] [--ray A | --tune] [--ship |
  --ship-cell CELL]``: cells (of each recipe's grid; ``--tune``: as a Ray Tune grid search) into
  ``data/results/bisk_table7.json``, or with ``--feasible`` the Table 8 file of their subset
  (:func:`lgm_lite.bisk.subsets.results_stem`); ``--ship`` copies the best TFMR per input on dev to
  ``data/checkpoints/bisk_tfmr_{input}``, ``--ship-cell`` the one named, as trained by this call.
* ``bisk probe [--train N]``: which MiniLM layer tells the block a command moves from the other
  blocks it names (:mod:`lgm_lite.bisk.role_probe`), into ``data/results/bisk_role_probe.json``.

Every verb takes ``--data DIR`` (or ``--dir DIR``, its older spelling; default: ``LGM_BISK_DIR``, else the
cache, downloading when online), ``--configs N`` (the first N configurations of each split) and ``--no-progress``
(no bars at all, MiniLM's loading bar included). Progress bars go to stderr; with ``--json`` the last stdout
line is one JSON object; a bad argument, missing data or a ``--results`` path that cannot be written exits
with status 2 and one line naming the value and what was expected, before any model loads (issue 27, points 2
and 5).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from lgm_lite.bisk.subsets import DEFAULT_FEASIBLE_SET
from lgm_lite.cli_support import (
    _emit_json,
    _Parser,
    _positive_int,
    add_data_argument,
    fail,
    minutes_number,
    seed_number,
    shorten,
)
from lgm_lite.parallel import ray_help
from lgm_lite.provenance import claim_results_option
from lgm_lite.run_folders import check_outputs


def _kept_lines(filtered: dict) -> str:
    lines = [
        json.dumps({"filename": m.filename, "start": m.start, "finish": m.finish})
        for f in filtered.values()
        for m in f.kept
    ]
    return "".join(line + "\n" for line in lines)


def _calibration_report(filtered: dict, directory, progress: bool = True) -> dict:
    """``bisk filter --subset paper-train``: the train split's agreement with the authors' subset, its
    disagreements and feature histograms, the grid search of the calibration on the same figures and its
    leave-one-configuration-out cross-validation, the ceiling of a per-configuration stack limit, and the sequential
    replay's search (:mod:`lgm_lite.bisk.replay`), each with the run's own criteria for what it does not search."""
    from lgm_lite.bisk.calibration import (
        calibration_report,
        cross_validate,
        fit,
        read_paper_subset,
        stack_limit_ceiling,
    )
    from lgm_lite.bisk.feasibility import criteria, state_verdicts
    from lgm_lite.bisk.replay import replay_search, replay_split

    paper = read_paper_subset(directory)
    train = filtered["train"]
    report = calibration_report(train, paper)
    verdicts = state_verdicts("train", train.configs, progress=False, calibration=train.calibration)
    names = {c.filename for c in train.configs}
    theirs = {k for k in paper if k[0] in names}
    moves = [v.move for v in train.judged]
    rules = criteria(train.calibration)
    report["fit"] = fit(moves, verdicts, theirs, rules)
    report["cross_validation"] = cross_validate(moves, verdicts, theirs, rules)
    report["stack_limit_ceiling"] = stack_limit_ceiling(moves, verdicts, theirs, rules)
    replay = replay_split("train", train.configs, progress=progress)
    feasible = [[v.feasible for v in states] for states in verdicts]
    report["replay"] = replay_search(moves, replay, feasible, theirs, [m.key for m in moves])
    return report


def _print_report(report: dict) -> None:
    a = report["agreement"]
    print(f"train against the authors' subset ({report['calibration']}): precision {a['precision']:.3f}, "
          f"recall {a['recall']:.3f}, Jaccard {a['jaccard']:.3f} ({a['both_kept']} both kept, {a['kept']} kept here, "
          f"{a['paper_kept']} by the authors, of {a['usable']})")  # fmt: skip
    for side, counts in report["disagreements"].items():
        print(f"  {side.replace('_', ' ')}: " + (", ".join(f"{k} {v}" for k, v in counts.items()) or "none"))
    fit = report["fit"]
    print(f"  grid of {fit['combinations']}: best {fit['best']} (Jaccard {fit['best_agreement']['jaccard']:.3f}); "
          f"the committed criteria rank {fit['committed_rank']}")  # fmt: skip
    for label, found in report["cross_validation"].items():
        if isinstance(found, dict):
            print(f"  leave one configuration out, {label.replace('_', ' ')}: held-out Jaccard "
                  f"{found['agreement']['jaccard']:.3f}")  # fmt: skip
    ceiling = report["stack_limit_ceiling"]["agreement"]["jaccard"]
    print(f"  a stack limit chosen per configuration from the authors' labels (a ceiling, not a filter): Jaccard "
          f"{ceiling:.3f}")  # fmt: skip
    for mode, found in ((m, report["replay"][m]) for m in ("alone", "with_criteria")):
        print(f"  sequential replay {mode.replace('_', ' ')}: best {found['best']} "
              f"(Jaccard {found['agreement']['jaccard']:.3f})")  # fmt: skip


def _check_kept_out(path: str, force: bool) -> None:
    """``bisk filter --out``: refuse a folder, and an existing file that is not an earlier kept-moves file (one
    ``{filename, start, finish}`` object a line) unless ``force``: writing over it would lose it."""
    from lgm_lite.run_folders import RunFolderError, shown

    out = Path(path)
    if out.is_dir():
        raise RunFolderError(f"--out {shown(out)} is a folder; expected a file for the kept moves, such as "
                             f"{shown(out / 'kept.jsonl')}")  # fmt: skip
    if force or not out.is_file() or out.stat().st_size == 0:
        return
    try:
        with out.open(encoding="utf-8") as lines:
            kept = all({"filename", "start", "finish"} <= set(json.loads(line)) for line in lines if line.strip())
    except (UnicodeDecodeError, ValueError, TypeError):
        kept = False
    if not kept:
        raise RunFolderError(f"--out {shown(out)} already holds a file that is not a kept-moves file; expected a "
                             "new path, or --force to replace it")  # fmt: skip


def cmd_bisk_filter(args: argparse.Namespace) -> int:
    claim_results_option(args.results)  # first: before the simulation

    from lgm_lite.bisk.loader import BiskError
    from lgm_lite.bisk.statistics import filter_all
    from lgm_lite.provenance import atomic_write_text, results_record, write_results
    from lgm_lite.run_folders import check_output_path

    check_output_path(args.out)  # before the filter's simulation
    _check_kept_out(args.out, args.force)
    start = time.perf_counter()
    try:
        if args.subset:  # the authors' file first: a missing one is said before minutes of physics
            from lgm_lite.bisk.calibration import read_paper_subset

            read_paper_subset(args.data)
        filtered = filter_all(args.data, args.configs, progress=not args.no_progress, calibration=args.calibration)
        atomic_write_text(args.out, _kept_lines(filtered))
        report = _calibration_report(filtered, args.data, not args.no_progress) if args.subset else None
    except (BiskError, OSError) as exc:
        return fail(exc)
    summary = {split: f.summary() for split, f in filtered.items()}
    for split, s in summary.items():
        print(
            f"{split:5s} kept {s['kept']}/{s['total']} moves ({s['kept_utterances']}/{s['total_utterances']} "
            f"utterances, {s['removed_fraction']:.1%} removed, {args.calibration}); removed: "
            f"{', '.join(f'{k} {v}' for k, v in s['reasons'].items() if k != 'feasible')}"
        )
    if report is not None:
        _print_report(report)
    print(f"wrote {args.out}", file=sys.stderr)
    wall = time.perf_counter() - start
    payload = {split: {k: s[k] for k in ("kept", "total", "kept_utterances", "total_utterances", "removed_fraction",
                                         "reasons")} for split, s in summary.items()}  # fmt: skip
    payload["calibration"] = args.calibration
    payload["kept"] = sum(s["kept"] for s in summary.values())
    payload["total"] = sum(s["total"] for s in summary.values())
    payload["wall_seconds"] = round(wall, 1)
    if report is not None:
        payload["paper_train"] = report
    if args.results is not None:
        from lgm_lite.bisk.feasibility import tolerances

        write_results(args.results, results_record({**payload, "tolerances": tolerances(args.calibration)}, None, wall))
        print(f"wrote {args.results}", file=sys.stderr)
    if args.json:
        _emit_json(payload)
    return 0


def cmd_bisk_stats(args: argparse.Namespace) -> int:
    claim_results_option(args.results)  # first: before the imports of torch, the data and the models

    from lgm_lite.bisk.loader import BiskError, bisk_dir, verify
    from lgm_lite.bisk.statistics import filter_all, table6_metrics
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        folder = bisk_dir(args.data)
        filtered = filter_all(folder, args.configs, progress=not args.no_progress, calibration=args.calibration)
        metrics = table6_metrics(filtered)
    except (BiskError, OSError) as exc:
        return fail(exc)
    metrics["published_files"] = all(verify(folder).values())
    wall = time.perf_counter() - start
    if args.results is not None:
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
            configs = load_split(split, args.data)[: args.configs]
            renders = render_split(split, configs=configs, progress=not args.no_progress, refresh=args.force)
            timings[split] = {
                "states": int(len(renders.color)),
                "seconds": round(time.perf_counter() - start, 1),
                "cache": str(render_cache_path(split, configs)),
            }
    except (BiskError, OSError) as exc:
        return fail(exc)
    for split, t in timings.items():
        print(f"{split:5s} {t['states']} states in {t['seconds']} s -> {t['cache']}")
    if args.json:
        _emit_json(timings)
    return 0


def _bisk_run(args: argparse.Namespace):
    from lgm_lite.bisk.training import BiskRun

    if args.model == "unet" and args.k != 1:
        raise ValueError(f"--k {args.k} with --model unet; the UNet has no patches, expected --k 1")
    if args.model == "transformer" and args.k not in (2, 4):
        raise ValueError(f"--k {args.k}; expected 2 or 4 for the Transformer (§5.2)")
    feasible, subset = _feasible_set(args)
    return BiskRun(args.model, args.embed, args.input, args.k, not args.no_recon, feasible, args.recipe, subset)


def _feasible_set(args: argparse.Namespace) -> tuple[bool, str]:
    """``--feasible``, ``--calibration`` and ``--subset`` as (feasible, the subset of
    :data:`lgm_lite.bisk.subsets.FEASIBLE_SETS`; :data:`~lgm_lite.bisk.subsets.DEFAULT_FEASIBLE_SET` unless
    ``--calibration`` names one); ``--subset paper-train`` implies ``--feasible``."""
    if args.subset and args.calibration not in (None, "paper"):
        raise ValueError(f"--subset {args.subset} with --calibration {args.calibration}: the authors' train subset "
                         "pairs with the paper calibration for dev and test; expected --calibration paper or "
                         "no --calibration")  # fmt: skip
    if args.subset:
        return True, args.subset
    _check_calibration_needs_feasible(args)
    return bool(args.feasible), args.calibration or DEFAULT_FEASIBLE_SET


def _check_calibration_needs_feasible(args: argparse.Namespace) -> None:
    """A one-line ``ValueError`` for ``--calibration`` without ``--feasible``, where it would pick nothing."""
    if not args.feasible and args.calibration is not None:
        raise ValueError(f"--calibration {args.calibration} without --feasible: the calibration picks the feasible "
                         "moves; expected --feasible with it")  # fmt: skip


def _check_subset_file(args: argparse.Namespace) -> None:
    """With ``--subset paper-train``, the authors' file must be there before anything trains (a one-line error)."""
    if getattr(args, "subset", None) == "paper-train":
        from lgm_lite.bisk.calibration import read_paper_subset

        read_paper_subset(args.data)


def _cell_file(name: str, seed: int) -> str:
    """The checkpoint name a cell's run writes (:func:`lgm_lite.bisk.training.cell_path`), without the folder."""
    from lgm_lite.bisk.training import cell_path

    return Path(cell_path(".", name, seed)).name


def cmd_bisk_train(args: argparse.Namespace) -> int:
    """``bisk train``: one cell of Tables 7/8, trained on train, best on dev kept, tested on test."""
    claim_results_option(args.results)  # first: before the imports of torch, the data and the models

    from lgm_lite.bisk.loader import BiskError
    from lgm_lite.bisk.training import run_cell
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        run = _bisk_run(args)
        _check_subset_file(args)
        check_outputs(args.out, [f"{_cell_file(run.name, args.seed)}.safetensors"], args.force)
        result = run_cell(run, args.out, args.steps, args.minutes, args.seed, args.threads, args.configs, args.data)
    except (BiskError, ValueError, OSError) as exc:
        return fail(exc)
    if args.results is not None:
        write_results(args.results, results_record(result, args.seed, time.perf_counter() - start))
    metrics = {"name": result["name"], "seed": result["seed"], "checkpoint": result["checkpoint"],
               "steps": result["steps"], "dev_block_accuracy": result["dev_block_accuracy"],
               "dev_ies": result["dev_ies"],
               "block_accuracy": result["test"]["block_accuracy"], "ies": result["test"]["ies"],
               "seconds": result["seconds"]}  # fmt: skip
    _emit_json(metrics) if args.json else print(json.dumps(metrics))
    return 0


def cmd_bisk_eval(args: argparse.Namespace) -> int:
    """``bisk eval``: block accuracy and IES of a Bisk checkpoint on dev or test."""
    from lgm_lite.bisk.loader import BiskError, load_split
    from lgm_lite.bisk.training import evaluate_checkpoint
    from lgm_lite.masker.cli import read_card_first
    from lgm_lite.masker.model import MaskerError

    try:
        _check_calibration_needs_feasible(args)
    except ValueError as exc:
        return fail(exc)
    try:  # the card and the data first: MiniLM loads only for a checkpoint and data that can be used
        card = read_card_first(args.checkpoint)
        if "bisk_run" not in card:
            raise MaskerError(f"masker checkpoint {shorten(args.checkpoint)} was not trained on the Bisk data; "
                              "expected one from `bisk train`")  # fmt: skip
        load_split(args.split, args.data)
        metrics = evaluate_checkpoint(args.checkpoint, args.split, True if args.feasible else None, args.configs,
                                      args.data, args.calibration if args.feasible else None)  # fmt: skip
    except (BiskError, MaskerError, ValueError, OSError) as exc:
        return fail(exc)
    _emit_json(metrics) if args.json else print(json.dumps(metrics))
    return 0


def cmd_bisk_grid(args: argparse.Namespace) -> int:
    """``bisk grid``: cells of Table 7 (or 8 with ``--feasible``), merged into their results file."""
    from lgm_lite.bisk.loader import BiskError
    from lgm_lite.bisk.subsets import results_stem
    from lgm_lite.bisk.training import grid_backend, grid_runs, merge_cells, run_grid
    from lgm_lite.parallel import ParallelError
    from lgm_lite.provenance import CHECKPOINTS_DIR, RESULTS_DIR, check_results_path, merge_results, results_record

    try:
        feasible, subset = _feasible_set(args)
    except ValueError as exc:
        return fail(exc)
    ship = "--ship" if args.ship else "--ship-cell" if args.ship_cell else None
    if ship and feasible:  # the shipped checkpoints are chosen on the full data's dev split (Table 7)
        return fail(ValueError(f"{ship} with --feasible: the shipped TFMRs are cells of Table 7, the full data; "
                                f"expected {ship} without --feasible"))  # fmt: skip
    if args.ship and args.ship_cell:
        return fail(ValueError("--ship with --ship-cell; expected one: the best TFMR per input on dev, or the "
                                "TFMR cell named"))  # fmt: skip
    try:
        _check_subset_file(args)
    except BiskError as exc:
        return fail(exc)
    runs = [r for recipe in dict.fromkeys(args.recipe) for r in grid_runs(feasible, recipe, subset)]
    names = [r.name for r in runs]
    if args.only:
        unknown = [n for n in args.only if n not in names]
        if unknown:
            return fail(ValueError(f"unknown cell {shorten(unknown[0])}; expected one of {', '.join(names)}"))
        runs = [r for r in runs if r.name in args.only]
    if args.ship_cell:
        tfmrs = [r.name for r in runs if r.model == "transformer"]
        if args.ship_cell not in tfmrs:
            return fail(ValueError(f"--ship-cell {shorten(args.ship_cell)} is not a TFMR cell this call runs; "
                                    f"expected one of {', '.join(tfmrs) or 'none (add it to --only)'}"))  # fmt: skip
    # the arguments checked, the results file is checked and read before any cell trains (issue 27, point 2); it
    # is not claimed for the whole run: grid calls side by side each merge their cells into it when they end
    path = str(check_results_path(args.results or RESULTS_DIR / f"{results_stem(feasible, subset)}.json"))
    try:  # a record the new cells could not merge into is refused now, not after the training
        _grid_cells(path)
    except (ValueError, OSError) as exc:
        return fail(exc)
    check_outputs(args.out, [f"{_cell_file(r.name, args.seed)}.safetensors" for r in runs], args.force)
    start = time.perf_counter()
    try:
        tune = os.path.join(args.out, "tune") if args.tune else None
        where = grid_backend(args.jobs, args.threads, args.ray, tune)
        new = run_grid(runs, args.out, args.steps, args.minutes, args.seed, where, args.configs, args.data)
    except (BiskError, OSError, ParallelError) as exc:
        return fail(exc)
    wall = time.perf_counter() - start

    def merged(old: dict | None) -> dict:  # under the file's lock: the cells there now, with the new ones
        cells = merge_cells(_record_cells(old, path), new)
        record = results_record({"cells": cells, "steps": args.steps, "jobs": args.jobs}, args.seed, wall)
        return record if where.serial else {**record, "backend": where.describe()}

    try:
        cells = merge_results(path, merged)["metrics"]["cells"]
    except (ValueError, OSError) as exc:
        return fail(exc)
    if args.ship:
        _ship_best(cells, CHECKPOINTS_DIR)
    if args.ship_cell:
        _ship(next(c for c in new if c["name"] == args.ship_cell), CHECKPOINTS_DIR)
    summary = {c["name"]: [round(c["test"]["block_accuracy"], 3), round(c["test"]["ies"], 2)] for c in new}
    _emit_json({"cells": summary, "results": path}) if args.json else print(json.dumps(summary, indent=1))
    return 0


def _grid_cells(path: str) -> list[dict]:
    """The cells already in a grid's results file, which the new ones merge into: none for a new or empty
    file, and a one-line ``ValueError`` for a record that holds no cells (read before any cell trains)."""
    from lgm_lite.provenance import read_results

    if not os.path.isfile(path) or not os.path.getsize(path):
        return []
    return _record_cells(read_results(path), path)


def _record_cells(record: dict | None, path: str) -> list[dict]:
    """The cells of a grid's results record (none for no record), or a one-line ``ValueError`` naming ``path``."""
    if record is None:
        return []
    metrics = record["metrics"]
    cells = metrics.get("cells") if isinstance(metrics, dict) else None
    if not isinstance(cells, list):
        raise ValueError(f"results file {shorten(path)} holds no grid cells; expected one that `bisk grid` wrote")
    return cells


def _ship(cell: dict, folder) -> None:
    """Copy a TFMR cell's checkpoint (``.safetensors`` and its card) to ``folder/bisk_tfmr_{input}``."""

    from lgm_lite.provenance import atomic_write_bytes

    for suffix in (".safetensors", ".json"):
        source = Path(cell["checkpoint"] + suffix)
        atomic_write_bytes(Path(folder) / f"bisk_tfmr_{cell['input']}{suffix}", source.read_bytes())
    print(f"shipped {cell['name']} (seed {cell.get('seed', 0)}) as bisk_tfmr_{cell['input']}", file=sys.stderr)


def _ship_best(cells: list[dict], folder) -> None:
    """Copy the best-on-dev state-input and image-input TFMR checkpoints to ``data/checkpoints/bisk_tfmr_{input}``.

    The best is taken over every cell of the results file; when its checkpoint is no longer on disk
    (an earlier run's folder), the shipped one is left as it is rather than replaced by a lesser cell.
    """

    for inp in ("state", "image"):
        pool = [c for c in cells if c["model"] == "transformer" and c["input"] == inp]
        if not pool:
            continue
        best = max(pool, key=lambda c: (c["dev_block_accuracy"], -c["dev_ies"]))
        if not Path(best["checkpoint"] + ".json").is_file():
            print(f"not shipping bisk_tfmr_{inp}: the best cell on dev, {best['name']}, has no checkpoint at "
                  f"{best['checkpoint']}; expected its .safetensors and .json there", file=sys.stderr)  # fmt: skip
            continue
        _ship(best, folder)


def cmd_bisk_probe(args: argparse.Namespace) -> int:
    """``bisk probe``: which MiniLM layer tells the moved block from the others a command names."""
    from lgm_lite.provenance import RESULTS_DIR, claim_results, results_record, write_results

    path = str(claim_results(args.results or RESULTS_DIR / "bisk_role_probe.json"))  # before the data and MiniLM

    from lgm_lite.bisk.examples import examples_of, usable_moves
    from lgm_lite.bisk.loader import BiskError, load_split
    from lgm_lite.bisk.role_probe import run_probe

    start = time.perf_counter()
    try:
        examples = {split: examples_of(usable_moves(load_split(split, args.data)[: args.configs])[0])
                    for split in ("train", "dev")}  # fmt: skip
    except (BiskError, OSError) as exc:
        return fail(exc)
    import torch

    torch.set_num_threads(1)  # one thread: the same sums, so the same probe, from run to run
    try:
        metrics = run_probe(examples["train"], examples["dev"], args.train, args.seed, progress=not args.no_progress)
    except ValueError as exc:
        return fail(exc)
    write_results(path, results_record(metrics, args.seed, time.perf_counter() - start))
    for layer, acc in enumerate(metrics["dev_accuracy_by_layer"]):
        print(f"layer {layer}: {acc:.3f} of {metrics['dev_commands']} dev commands name the moved block highest")
    print(f"first block named: {metrics['first_named_baseline']:.3f}; wrote {path}")
    if args.json:
        _emit_json(metrics)
    return 0


RECIPE_NAMES = ("paper", "lgm", "layer3", "layer3_cooldown", "layer3_dropout", "layer3_dropout_cooldown")
"""The keys of :data:`lgm_lite.bisk.training.RECIPES` (named here so that ``--help`` needs no torch)."""


def _cell_options(parser: argparse.ArgumentParser, several_recipes: bool = False) -> None:
    """The options of a training run; ``several_recipes``: ``--recipe`` takes one or more (a grid over them)."""
    many = {"nargs": "+", "default": ["paper"]} if several_recipes else {"default": "paper"}
    parser.add_argument("--recipe", choices=RECIPE_NAMES, **many,
                        help=("one or more, each a grid of cells: " if several_recipes else "")
                        + "paper: Eq. (2) and the paper's rates; lgm: plus the location loss and a cooldown; "
                        "layer3: the paper's, with contextual features from MiniLM's layer 3; layer3_cooldown: layer3 "
                        "and the lgm cooldown; layer3_dropout: layer3 with dropout 0.3; layer3_dropout_cooldown: "
                        "both")
    parser.add_argument("--steps", type=_positive_int, default=1000, help="training steps (batch 16)")
    parser.add_argument("--minutes", type=minutes_number, default=10.0, help="wall-clock cap per training run")
    parser.add_argument("--seed", type=seed_number, default=0,
                        help="another seed of a cell keeps its own checkpoint (NAME_seedN) and sits beside the "
                        "others in the results file; the tables average over them")  # fmt: skip


CALIBRATION_NAMES = ("paper", "lgm", "paper-convention", "paper-support")
"""The keys of :data:`lgm_lite.bisk.feasibility.CALIBRATIONS` (named here so that ``--help`` needs no pybullet)."""
SUBSET_NAMES = ("paper-train",)
"""The values of ``--subset`` (:data:`lgm_lite.bisk.calibration.SUBSETS`)."""


def _calibration_option(parser: argparse.ArgumentParser, default: str | None = DEFAULT_FEASIBLE_SET,
                        default_help: str = f"default {DEFAULT_FEASIBLE_SET}") -> None:  # fmt: skip
    parser.add_argument("--calibration", choices=CALIBRATION_NAMES, default=default,
                        help=f"the feasibility filter's criteria ({default_help}): paper, calibrated on train against "
                        "the authors' subset; lgm, the first tolerances, fixed before any comparison; "
                        "paper-convention, paper with a stack limit for each of the data's two height conventions; "
                        "paper-support, paper-convention with the static support check")


def _subset_option(parser: argparse.ArgumentParser, help: str) -> None:
    parser.add_argument("--subset", choices=SUBSET_NAMES, default=None, help=help)


def _common(parser: argparse.ArgumentParser) -> None:
    add_data_argument(parser, "--dir", default=None,
                      help="folder with the three v2 files (default: LGM_BISK_DIR or cache); --dir is the same")
    parser.add_argument("--configs", type=_positive_int, default=None, help="the first N configurations per split")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--no-progress", action="store_true")


def add_parser(stages: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``bisk`` stage, with its verbs ``filter``, ``stats`` and ``port``, to ``python -m lgm_lite``."""
    bisk = stages.add_parser("bisk", help="the Bisk et al. blocks data (paper §4.4, §5.2, App. C)")
    verbs = bisk.add_subparsers(dest="verb", required=True, parser_class=_Parser)

    filt = verbs.add_parser("filter", help="the physical-feasibility filter; write the kept moves as JSON lines")
    filt.add_argument("--out", required=True, help="file for the kept moves ({filename, start, finish} per line)")
    filt.add_argument("--force", action="store_true", help="replace an --out file that holds something else")
    _calibration_option(filt)
    _subset_option(filt, "paper-train: also compare the train verdicts with the authors' train subset "
                   "(paper_feasible_train.jsonl in the data folder): agreement, disagreements, the calibration's grid")
    filt.add_argument("--results", default=None, help="also write a results file with provenance here")
    _common(filt)
    filt.set_defaults(func=cmd_bisk_filter)

    stats = verbs.add_parser("stats", help="Table 6: configurations, types, tokens, utterances, mean length")
    stats.add_argument("--results", default=None, help="also write a results file with provenance here")
    _calibration_option(stats)
    _common(stats)
    stats.set_defaults(func=cmd_bisk_stats)

    port = verbs.add_parser("port", help="render every state in the PyBullet world into the cache")
    port.add_argument("--force", action="store_true", help="render again even when the cache has the renders")
    _common(port)
    port.set_defaults(func=cmd_bisk_port)

    train = verbs.add_parser("train", help="train one masker on the Bisk data (a cell of Tables 7/8)")
    train.add_argument("--model", choices=("transformer", "unet"), required=True)
    train.add_argument("--embed", choices=("static", "contextual", "learned"), default="static",
                       help="static: MiniLM input embeddings (for GloVe); contextual: MiniLM (for BERT)")
    train.add_argument("--input", choices=("state", "image"), default="state")
    train.add_argument("--k", type=int, default=4, help="patch side: 2 or 4 for the Transformer, 1 for the UNet")
    train.add_argument("--no-recon", action="store_true", help="train without the reconstruction loss")
    train.add_argument("--feasible", action="store_true", help="only the physically feasible moves")
    _calibration_option(train, None, f"with --feasible; default {DEFAULT_FEASIBLE_SET}")
    _subset_option(train, "paper-train: train on the authors' own train subset (dev and test: the paper calibration)")
    train.add_argument("--out", required=True, help="folder for the checkpoint (named after the cell)")
    train.add_argument("--force", action="store_true", help="replace the cell's checkpoint if --out holds one")
    train.add_argument("--threads", type=_positive_int, default=2)
    train.add_argument("--results", default=None)
    _cell_options(train)
    _common(train)
    train.set_defaults(func=cmd_bisk_train)

    ev = verbs.add_parser("eval", help="block accuracy and IES of a Bisk masker checkpoint")
    ev.add_argument("--checkpoint", required=True)
    ev.add_argument("--split", choices=("dev", "test"), default="test")
    ev.add_argument("--feasible", action="store_true", help="evaluate on the physically feasible moves only")
    _calibration_option(ev, None, "with --feasible; default: the checkpoint's own feasible subset, or "
                        f"{DEFAULT_FEASIBLE_SET} for a full-data one")
    _common(ev)
    ev.set_defaults(func=cmd_bisk_eval)

    grid = verbs.add_parser("grid", help="run cells of Table 7 (or Table 8 with --feasible) into their results file")
    grid.add_argument("--feasible", action="store_true")
    _calibration_option(grid, None, f"with --feasible; default {DEFAULT_FEASIBLE_SET}")
    _subset_option(grid, "paper-train: Table 8's cells on the authors' own train subset (dev and test: the paper "
                   "calibration); implies --feasible")
    grid.add_argument("--only", nargs="+", default=None, help="cell names to run (default: the whole grid)")
    grid.add_argument("--jobs", type=_positive_int, default=2,
                      help="cells trained at once, one thread each (1: one cell with every core, which gives a "
                      "TFMR cell about twice the steps)")
    grid.add_argument("--ray", default=None, metavar="ADDRESS",
                      help=ray_help("the cells", "--jobs x --threads CPUs; each cell declares its --threads"))
    grid.add_argument("--out", default="runs/bisk", help="folder for the cells' checkpoints")
    grid.add_argument("--force", action="store_true", help="replace cells' checkpoints that --out already holds")
    grid.add_argument("--results", default=None, help="default: data/results/bisk_table7.json; with --feasible, "
                      "bisk_table8_support.json (paper-support, the default), bisk_table8.json (--calibration paper), "
                      "bisk_table8_lgmfilter.json (lgm), bisk_table8_convention.json (paper-convention) or "
                      "bisk_table8_papertrain.json "
                      "(--subset paper-train)")
    grid.add_argument("--threads", type=_positive_int, default=None,
                      help="CPU threads per cell (default: 1 with --jobs 2 or more, every core with --jobs 1)")
    grid.add_argument("--ship", action="store_true",
                      help="copy the best TFMR per input on dev, over the results file, to data/checkpoints")
    grid.add_argument("--ship-cell", default=None, metavar="CELL",
                      help="copy this TFMR cell, as this call trains it (seed included), to "
                      "data/checkpoints/bisk_tfmr_{input}, whichever cell is best on dev")  # fmt: skip
    grid.add_argument("--tune", action="store_true",
                      help="run the cells (of every --recipe) as the trials of a Ray Tune grid search, on --ray or a "
                      "local Ray, at most --jobs at a time; Tune's records go to OUT/tune, the results file is as "
                      "without it (docs/cluster.md)")  # fmt: skip
    _cell_options(grid, several_recipes=True)
    _common(grid)
    grid.set_defaults(func=cmd_bisk_grid)

    probe = verbs.add_parser("probe", help="which MiniLM layer tells the moved block from the others a command names")
    probe.add_argument("--train", type=_positive_int, default=4000, help="train commands to fit the probe on")
    probe.add_argument("--seed", type=seed_number, default=0)
    probe.add_argument("--results", default=None, help="default: data/results/bisk_role_probe.json")
    _common(probe)
    probe.set_defaults(func=cmd_bisk_probe)
    return bisk
