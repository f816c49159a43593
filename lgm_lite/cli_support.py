"""What every stage's command line shares (docs/design.md, "Command line"); it imports no stage.

* :class:`_Parser`: argparse whose errors are one line on stderr and exit code 2.
* :func:`_int_at_least` and the validators :data:`_nonnegative_int` and :data:`_positive_int`.
* :func:`_emit_json` and :func:`_emit_metrics`: with ``--json`` the last stdout line is one JSON object.
* :func:`add_task_argument`: a task option that takes both spellings, ``stack``/``stacks`` and ``row``/``rows``,
  and hands the stage the one it records.
* :func:`add_data_argument`: the data folder, ``--data`` everywhere (older spellings kept as aliases).

The stage modules (``lgm_lite/*/cli.py``) import from here; ``lgm_lite/cli.py`` imports them and
registers their stages, so nothing below it imports the top of the command line.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence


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


# -- tasks --------------------------------------------------------------------------------------------
TASK_SPELLINGS = {"stack": ("stack", "stacks"), "row": ("row", "rows")}
"""Each task's two spellings, singular then plural. The package records the plural (``stacks``, ``rows``);
SPOT-Q records the singular (its checkpoints, cards and results: ``spotq_stack``, ``"task": "stack"``)."""


def task_name(names: Sequence[str]):
    """An argparse ``type`` that turns either spelling of a task into the one of ``names`` for it.

    Text that names no task is passed on as it is, so that argparse's ``choices`` check names it
    (``invalid choice: 'towers' (choose from ...)``).
    """

    def parse(text: str) -> str:
        for spellings in TASK_SPELLINGS.values():
            if text in spellings:
                return next((n for n in names if n in spellings), text)
        return text

    parse.__name__ = "task"
    return parse


def add_task_argument(parser: argparse.ArgumentParser, flag: str = "--task", names: Sequence[str] = ("stacks", "rows"),
                      others: Sequence[str] = (), help: str | None = None, **kwargs) -> argparse.Action:  # fmt: skip
    """``flag`` takes a task in either spelling (``stack`` or ``stacks``, ``row`` or ``rows``) and stores the
    stage's own name of it, one of ``names``; ``others`` are further choices taken as they are (``both``)."""
    spelt = " (stack or stacks, row or rows)"
    return parser.add_argument(flag, type=task_name(names), choices=(*names, *others),
                               help=(help or "the task") + spelt, **kwargs)  # fmt: skip


# -- data folders -------------------------------------------------------------------------------------
def add_data_argument(parser: argparse.ArgumentParser, *aliases: str, help: str, **kwargs) -> argparse.Action:
    """The option naming a stage's data folder: ``--data`` (``aliases`` are older spellings that still work)."""
    return parser.add_argument("--data", *aliases, dest="data", metavar="DIR", help=help, **kwargs)
