"""``python -m lgm_lite masker finetune|transfer``: Figure 3 from the command line (:mod:`lgm_lite.masker.transfer`).

* ``masker finetune --from CHECKPOINT --data DIR --fraction F --out PATH [--scratch] [--steps N] [--seed S]``:
  one point: the checkpoint fine-tuned on share ``F`` of ``DIR``'s train split (``--scratch``: the same network
  from scratch; ``--fraction 0``: the checkpoint untouched, zero-shot), tested on ``DIR``'s test split.
  ``--ship`` copies a TFMR result to ``data/checkpoints/masker_transformer_shifted``, App. B.4's masker.
* ``masker transfer --from CHECKPOINT --data DIR --out RUNDIR [--fractions ...] [--seeds ...] [--jobs J]``: every
  point of the figure, each stored in ``RUNDIR`` when done, so a second call resumes; then the checkpoint scored on
  the clean twin of each test split (the same scenes through the training renderer: ``transfer.clean_twin``); then
  one results file (default ``data/results/masker_transfer.json``) with the cells and every point.

``DIR`` holds the shifted-camera builds (``commands build --domain shifted``), ``DIR/rows`` and ``DIR/stacks``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from lgm_lite.cli_support import _emit_json, _positive_int, add_data_argument, fail, number_in, seed_number
from lgm_lite.provenance import claim_results_option, display_path

FRACTIONS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)
SEEDS = (0, 1, 2)
STEPS = 300
"""As :mod:`lgm_lite.masker.transfer` has them (spelt out: the parser imports no torch)."""
PRETRAINED = "data/checkpoints/masker_transformer.safetensors"
"""The simulation-trained masker the figure starts from: the shipped both-task TFMR."""
DATA_HELP = "a folder holding the shifted-camera builds DIR/rows and DIR/stacks (`commands build --domain shifted`)"

_share = number_in("a share of the train split", 0, 1)


def _folders(data: str, checkpoint: str) -> dict:
    """The card's tasks, and each one's dataset folder under ``data`` (the card first: no model is built)."""
    from lgm_lite.masker.experiments import dataset_folders
    from lgm_lite.masker.model import read_masker_card

    card = read_masker_card(checkpoint)
    folders = dataset_folders(data, list(card.get("tasks") or ["rows", "stacks"]))
    for task, folder in folders.items():
        _check_shifted(folder, task)
    return folders


def _check_shifted(folder, task: str) -> None:
    """Figure 3's data must come from the shifted camera: a build recorded with ``--domain sim`` (its manifest says
    so, :func:`~lgm_lite.masker.experiments.dataset_domain`) is a one-line
    :class:`~lgm_lite.commands.storage.DatasetError`, not a curve labelled shifted."""
    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.experiments import dataset_domain
    from lgm_lite.world.domain import LABEL

    domain = dataset_domain(folder)
    if domain != LABEL:
        raise DatasetError(f"the {task} data in {folder} was recorded by the {domain!r} camera; expected a build "
                           f"of `commands build --domain shifted` ({LABEL!r})")  # fmt: skip


def _pretrained(path: str) -> str:
    """``--from`` as given; its default, the shipped masker, found from any working folder."""
    from lgm_lite.provenance import REPO_ROOT

    return str(REPO_ROOT / PRETRAINED) if path == PRETRAINED and not Path(path).exists() else path


def cmd_masker_finetune(args: argparse.Namespace) -> int:
    from lgm_lite.run_folders import check_output_path

    args.init = _pretrained(args.init)
    claim_results_option(args.results)
    check_output_path(args.out)
    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.transfer import Point, finetune
    from lgm_lite.provenance import results_record, write_results

    mode = "zero-shot" if args.fraction == 0 else "scratch" if args.scratch else "finetune"
    if args.scratch and args.fraction == 0:
        return fail(ValueError("--scratch with --fraction 0 trains on nothing; expected a share above 0"))
    if args.ship and mode != "finetune":
        return fail(ValueError(f"--ship with a {mode} run; expected a fine-tune (--fraction above 0, no --scratch)"))
    start = time.perf_counter()
    try:
        folders = _folders(args.data, args.init)
        if args.ship:
            _check_shippable(args.init)
        result = finetune(args.init, folders, Point(mode, args.fraction, args.seed, args.steps), args.out,
                          threads=args.threads, progress=not args.no_progress)  # fmt: skip
    except (DatasetError, ValueError, OSError) as exc:
        return fail(exc)
    if args.results is not None:
        write_results(args.results, results_record(result, args.seed, time.perf_counter() - start))
    if args.ship:
        result["shipped"] = str(_ship(args.out, result))
    _emit_json(result) if args.json else print(result)
    return 0


def _check_shippable(checkpoint: str) -> None:
    from lgm_lite.masker.model import read_masker_card
    from lgm_lite.masker.transfer import SHIFTED_MASKERS

    model = read_masker_card(checkpoint).get("model")
    if model not in SHIFTED_MASKERS:
        raise ValueError(f"--ship with a {model} masker; expected one of {', '.join(SHIFTED_MASKERS)} (the models "
                         "guide --domain shifted ships)")  # fmt: skip


def _ship(tuned: str, result: dict):
    """Copy the tuned checkpoint to the masker shipped for the shifted camera
    (:data:`lgm_lite.masker.transfer.SHIFTED_MASKERS`), its shifted test figures, domain and command in the card."""
    from lgm_lite.masker.model import copy_masker
    from lgm_lite.masker.transfer import SHIFTED_MASKERS
    from lgm_lite.provenance import CHECKPOINTS_DIR, command_line

    test = {t: {k: m[k] for k in ("block_accuracy", "ies")} for t, m in result["test"].items()}
    target = CHECKPOINTS_DIR / SHIFTED_MASKERS[result["model"]]
    return copy_masker(tuned, target.with_suffix(""), {"test": test, "domain": result["domain"],
                                                      "command": command_line()})  # fmt: skip


def cmd_masker_transfer(args: argparse.Namespace) -> int:
    from lgm_lite.provenance import RESULTS_DIR, claim_results
    from lgm_lite.run_folders import check_output_path

    args.init = _pretrained(args.init)
    results_path = claim_results(args.results or RESULTS_DIR / "masker_transfer.json")
    check_output_path(args.out, folder=True)
    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.experiments import describe_data
    from lgm_lite.masker.transfer import LABEL, run_transfer, transfer_bar, transfer_cells, transfer_runs, twin_scores
    from lgm_lite.provenance import results_record, write_results

    start = time.perf_counter()
    try:
        folders = _folders(args.data, args.init)
        points = transfer_runs(args.fractions, args.seeds, args.steps)
        results, reused = run_transfer(args.init, folders, points, args.out, jobs=args.jobs)
        twin_test = twin_scores(args.init, folders, progress=not args.no_progress)
    except (DatasetError, ValueError, OSError) as exc:
        return fail(exc)
    cells = transfer_cells(results)
    sim_test = next((r["pretrained_sim_test"] for r in results if r.get("pretrained_sim_test")), None)
    metrics = {"domain": LABEL, "pretrained": display_path(args.init), "pretrained_sim_test": sim_test,
               "pretrained_twin_test": twin_test, "cells": cells,
               "bar_30pct": transfer_bar(cells, sim_test, twin_test=twin_test), "points": results, "reused": reused,
               "data": describe_data(folders), "jobs": args.jobs,
               "point_seconds_max": max((r["seconds"] for r in results), default=0.0),
               "sweep_seconds_sum": round(sum(r["seconds"] for r in results), 1)}  # fmt: skip
    write_results(results_path, results_record(metrics, None, time.perf_counter() - start))
    summary = {"cells": len(cells), "points": len(results), "reused": reused, "bar_30pct": metrics["bar_30pct"],
               "results": str(results_path)}  # fmt: skip
    _emit_json(summary) if args.json else print(summary)
    return 0


def add_verbs(verbs) -> None:
    """Add ``finetune`` and ``transfer`` to the ``masker`` stage's verbs."""
    ft = verbs.add_parser("finetune", help="Figure 3's point: fine-tune a masker on a share of shifted-camera data")
    ft.add_argument("--from", dest="init", default=PRETRAINED, metavar="CHECKPOINT",
                    help=f"the simulation-trained masker (default: {PRETRAINED})")
    add_data_argument(ft, default=None, help=DATA_HELP, required=True)
    ft.add_argument("--fraction", type=_share, required=True, help="share of the train split, 0 to 1 (0: zero-shot)")
    ft.add_argument("--scratch", action="store_true", help="the control: the same network from scratch on the share")
    ft.add_argument("--out", required=True, help="the tuned checkpoint's path (.safetensors + .json)")
    ft.add_argument("--steps", type=_positive_int, default=STEPS, help=f"training steps (default {STEPS})")
    ft.add_argument("--seed", type=seed_number, default=0)
    ft.add_argument("--threads", type=_positive_int, default=1, help="torch threads")
    ft.add_argument("--results", default=None)
    ft.add_argument("--ship", action="store_true",
                    help="also copy the result to data/checkpoints/masker_transformer_shifted, the masker that "
                         "guide --domain shifted uses, its shifted test figures in the card")  # fmt: skip
    ft.add_argument("--json", action="store_true")
    ft.add_argument("--no-progress", action="store_true")
    ft.set_defaults(func=cmd_masker_finetune)
    tr = verbs.add_parser("transfer", help="Figure 3: every share x seed, fine-tuned and from scratch, resumable")
    tr.add_argument("--from", dest="init", default=PRETRAINED, metavar="CHECKPOINT",
                    help=f"the simulation-trained masker (default: {PRETRAINED})")
    add_data_argument(tr, default=None, help=DATA_HELP, required=True)
    tr.add_argument("--out", required=True, help="run folder: each point's checkpoint and result (resumes)")
    tr.add_argument("--fractions", type=_share, nargs="+", default=list(FRACTIONS),
                    help="shares (default: 0 0.1 0.2 0.3 0.5 0.75 1)")
    tr.add_argument("--seeds", type=seed_number, nargs="+", default=list(SEEDS), help="seeds per share (default 0 1 2)")
    tr.add_argument("--steps", type=_positive_int, default=STEPS, help=f"steps per point (default {STEPS})")
    tr.add_argument("--jobs", type=_positive_int, default=2, help="points trained at once, one thread each")
    tr.add_argument("--results", default=None, help="default: data/results/masker_transfer.json")
    tr.add_argument("--json", action="store_true")
    tr.add_argument("--no-progress", action="store_true")
    tr.set_defaults(func=cmd_masker_transfer)
