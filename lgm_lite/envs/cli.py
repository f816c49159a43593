"""``python -m lgm_lite envs``: the Gymnasium environments (docs/envs.md).

* ``envs check [--task {stacks,rows,both}] --trials 10 --seed S --model transformer [--language L] --json
  [--results PATH]`` plays scene seeds ``S .. S + trials - 1`` both as ``guide --task T --model M`` does and
  through ``gymnasium.make`` with :class:`~lgm_lite.envs.policy.GuidedPolicy`, compares them trial for trial
  (:mod:`lgm_lite.envs.match`) and runs gymnasium's ``check_env`` on each environment (``--no-check-env``: not).
  It prints each task's trials matched and both paths' success, and exits 1 when a trial differs.

A ``--results`` path that cannot be written is refused (exit 2, one line) before the models load.
"""

from __future__ import annotations

import argparse
import sys
import time

from lgm_lite.cli_support import _emit_metrics, _Parser, _positive_int, add_task_argument, fail, seed_number
from lgm_lite.guide import GUIDE_MODELS, GUIDE_TASKS
from lgm_lite.provenance import claim_results_option

LANGUAGES = ("template", "seen", "heldout")
"""The environments' languages (:data:`lgm_lite.envs.guided.LANGUAGES`), spelt out so the parser loads no numpy."""


def cmd_envs_check(args: argparse.Namespace) -> int:
    claim_results_option(args.results)  # first: before the imports of torch, gymnasium and the models

    import torch

    from lgm_lite.envs.match import check_envs
    from lgm_lite.guide.cli import _errors
    from lgm_lite.provenance import display_path, results_record, write_results

    torch.set_num_threads(args.threads)
    tasks = GUIDE_TASKS if args.task == "both" else (args.task,)
    start = time.perf_counter()
    try:
        metrics = check_envs(tasks, args.trials, args.seed, args.model, args.language, not args.no_progress,
                             env_checks=not args.no_check_env)  # fmt: skip
    except _errors() as exc:
        return fail(exc)
    metrics["checkpoints"] = _checkpoints(args.model, tasks, display_path)
    if args.results is not None:
        write_results(args.results, results_record(metrics, args.seed, time.perf_counter() - start))
        print(f"wrote {args.results}", file=sys.stderr)
    shown: dict = {"model": args.model, "language": args.language, "trials": args.trials, "seed": args.seed}
    for task, t in metrics["tasks"].items():
        shown[f"{task}_matched"] = f"{t['matched']}/{t['trials']}"
        shown[f"{task}_same_actions"] = f"{t['same_actions']}/{t['trials']}"
        shown[f"{task}_guide_success"] = t["guide_success"]
        shown[f"{task}_env_success"] = t["env_success"]
    for task, c in metrics.get("check_env", {}).items():
        shown[f"{task}_check_env"] = "passed" if c["passed"] else f"FAILED: {c['error']}"
    shown["all_matched"] = metrics["all_matched"]
    _emit_metrics(shown, args.json, width=22)
    passed = all(c["passed"] for c in metrics.get("check_env", {}).values())
    return 0 if metrics["all_matched"] and passed else 1


def _checkpoints(model: str, tasks, display_path) -> dict:
    """The shipped checkpoints both paths load: the SPOT-Q policies and ``model``'s masker."""
    from lgm_lite.guide.agent import shipped_spotq
    from lgm_lite.guide.maskers import DEFAULT_MASKERS, shipped_masker

    used = {f"spotq_{task}": display_path(shipped_spotq(task)) for task in GUIDE_TASKS}
    if model in DEFAULT_MASKERS:
        used["masker"] = display_path(shipped_masker(model))
    return used


def add_parser(stages) -> None:
    """Add ``envs`` and its verb ``check`` to the stages."""
    envs = stages.add_parser("envs", help="the Gymnasium environments: the guided agent through their API")
    verbs = envs.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    check = verbs.add_parser("check", help="the guided agent through the environments against guide's trials, "
                                           "trial for trial, and gymnasium's check_env")  # fmt: skip
    add_task_argument(check, names=GUIDE_TASKS, others=("both",), default="both", help="the task (default: both)")
    check.add_argument("--trials", type=_positive_int, default=10, help="scene seeds per task (default: 10)")
    check.add_argument("--seed", type=seed_number, default=0, help="the first scene seed (default: 0)")
    check.add_argument("--model", choices=GUIDE_MODELS, default="transformer",
                       help="the mask source, as guide --model (default: transformer)")  # fmt: skip
    check.add_argument("--language", choices=LANGUAGES, default="template",
                       help="the commands' words (default: template)")  # fmt: skip
    check.add_argument("--threads", type=_positive_int, default=1,
                       help="torch threads (default 1, which keeps runs identical)")  # fmt: skip
    check.add_argument("--no-check-env", action="store_true", help="skip gymnasium's check_env")
    check.add_argument("--json", action="store_true")
    check.add_argument("--results", default=None,
                       help="also write a results file with provenance here (checked before the models load)")
    check.add_argument("--no-progress", action="store_true", help="no progress bars, the text encoder's included")
    check.set_defaults(func=cmd_envs_check)
