"""What every stage's command line shares (docs/design.md, "Command line"); it imports no stage.

* :class:`_Parser`: argparse whose errors are one line on stderr and exit code 2.
* :func:`_int_at_least` and the validators :data:`_nonnegative_int` and :data:`_positive_int`; :func:`seed_number`
  (every ``--seed``); :func:`number_in`, a finite number in an interval (a learning rate, a share, ``--minutes``).
* :func:`_emit_json` and :func:`_emit_metrics`: with ``--json`` the last stdout line is one JSON object.
* :func:`add_task_argument`: a task option that takes both spellings, ``stack``/``stacks`` and ``row``/``rows``,
  and hands the stage the one it records.
* :func:`add_data_argument`: the data folder, ``--data`` everywhere (older spellings kept as aliases).
* :func:`shorten` and :func:`error_line`: errors stay short (issue 27, point 6): a value longer than about
  80 characters is shown by its start and end and its length, never whole.
* :func:`progress_bars`: ``--no-progress`` silences every bar, the text encoder's included (issue 27, point 5).

The stage modules (``lgm_lite/*/cli.py``) import from here; ``lgm_lite/cli.py`` imports them and
registers their stages, so nothing below it imports the top of the command line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager


class _Parser(argparse.ArgumentParser):
    """argparse, but errors are one line on stderr and exit code 2, and an option given an empty value
    (``--out ""``, ``--results=``) is refused rather than taken for "not given" by the verb's defaults."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {short_line(message)}\n")

    def _get_values(self, action: argparse.Action, arg_strings: list[str]):
        if action.option_strings and arg_strings == ["--"]:  # ``--opt=--``: argparse would drop it, taking the default
            raise argparse.ArgumentError(action, "'--' is not a value; expected a value after the option")
        return super()._get_values(action, arg_strings)

    def _get_value(self, action: argparse.Action, arg_string: str):
        if action.option_strings and not arg_string.strip():
            raise argparse.ArgumentError(action, f"{arg_string!r} is empty; expected a value")
        return super()._get_value(action, arg_string)


def _int_at_least(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            expected = f"expected a whole number >= {minimum}"
            raise argparse.ArgumentTypeError(f"{shorten(text)} is not an integer; {expected}") from None
        if value < minimum:
            shown = str(value) if len(str(value)) <= SHORT else shorten(text)
            raise argparse.ArgumentTypeError(f"{shown} is too small; expected a whole number >= {minimum}")
        return value

    return parse


_nonnegative_int = _int_at_least(0)
_positive_int = _int_at_least(1)

MAX_SEED = 2**63 - 1
"""The largest ``--seed``: numpy's generators take any size, ``torch.manual_seed`` less than 2**64, and a signed
64-bit integer (a card's JSON, a tensor) holds it."""


def seed_number(text: str) -> int:
    """``--seed``: a whole number from 0 to :data:`MAX_SEED`; anything else is one line naming the text."""
    expected = f"expected a whole number from 0 to {MAX_SEED} (2**63 - 1)"
    try:
        value = int(text) if len(text) <= 30 else None
    except ValueError:
        value = None
    if value is None or not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"{shorten(text)} is not a usable seed; {expected}")
    return value


def _interval(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    """How :func:`number_in` names its interval: ``> 0``, ``<= 1``, ``in (0, 1]``."""
    if high is None:
        return f"{'>' if low_open else '>='} {low:g}"
    if low is None:
        return f"{'<' if high_open else '<='} {high:g}"
    return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def number_in(what: str, low: float | None = None, high: float | None = None, *, low_open: bool = False,
              high_open: bool = False, example: str | None = None):  # fmt: skip
    """An argparse ``type``: a finite number between ``low`` and ``high`` (either may be None: no bound; an open
    end excludes the bound itself). ``nan``, ``inf`` and text are refused with one line that names the text
    and the interval, e.g. ``'nan' is not a finite number; expected a learning rate > 0, e.g. 3e-4``."""
    expected = f"expected {what} {_interval(low, high, low_open, high_open)}" + (f", e.g. {example}" if example else "")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{shorten(text)} is not a finite number; {expected}")
        below = low is not None and (value <= low if low_open else value < low)
        above = high is not None and (value >= high if high_open else value > high)
        if below or above:
            raise argparse.ArgumentTypeError(f"{shorten(text)} is out of range; {expected}")
        return value

    parse.__name__ = what.split()[-1]  # argparse names the type in its own messages
    return parse


minutes_number = number_in("a number of minutes", 0, low_open=True, example="10")
"""``--minutes``: a wall-clock budget, a finite number of minutes above 0."""


def _emit_json(payload: dict) -> None:
    """One line of valid JSON: a NaN or infinite figure (a mean over nothing) is written as null, not as ``NaN``."""
    sys.stdout.write(json.dumps(_finite(payload), sort_keys=False) + "\n")


def _finite(value: object) -> object:
    """``value`` with every NaN or infinite float inside it (dicts, lists, tuples) replaced by None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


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


# -- short errors (issue 27, point 6) -----------------------------------------------------------------
SHORT = 80
"""The longest value an error message shows whole, in characters (its quotes included)."""
LINE = 300
"""The longest error line: past it, the middle of the line gives way (its start and its ``expected ...`` stay)."""


def shorten(value: object, limit: int = SHORT) -> str:
    """``repr(value)`` if it fits in ``limit`` characters; else its start and end around ``...``, and its length.

    ``shorten("a" * 10_000)`` is ``'aaaaaaaaaaaaaaaaaaaaaaaaaa...aaaaaaaaaaaaaaaaaaa' (10000 characters)``: short
    enough to read, and still the user's value, escapes and all. Text is quoted as ``repr`` quotes it;
    anything else is shown by its ``repr``, shortened the same way.
    """
    text = value if isinstance(value, str) else repr(value)
    whole = repr(text) if isinstance(value, str) else text
    if len(whole) <= limit:
        return whole
    quote = repr if isinstance(value, str) else str
    suffix = f" ({len(text)} characters)"
    budget = max(limit - len(suffix) - 3, 8)  # 3 for the "..."
    head, tail = budget * 3 // 5, budget - budget * 3 // 5
    while head + tail > 2 and len(quote(text[:head])) + len(quote(text[-tail:])) > budget:  # escapes widen text
        if len(quote(text[:head])) * 2 >= len(quote(text[-tail:])) * 3 and head > 1:
            head -= 1
        else:
            tail = max(tail - 1, 1)
    start, end = quote(text[:head]), quote(text[-tail:])
    if isinstance(value, str):  # one pair of quotes, the start's, around both ends
        return f"{start[:-1]}...{end[1:-1]}{start[0]}{suffix}"
    return f"{start}...{end}{suffix}"


_QUOTED = re.compile(r"(?<!\w)(?:'(?:[^'\\\n]|\\.)*'" + r'|"(?:[^"\\\n]|\\.)*")(?!\w)')
"""A value as ``repr`` quotes it, in single or double quotes (an apostrophe inside a word opens or closes none)."""


def short_line(message: str, limit: int = SHORT, line: int = LINE) -> str:
    """``message`` with every quoted value longer than ``limit`` shortened, and at most ``line`` characters.

    For messages built elsewhere (argparse's ``invalid choice: '...'``, a library's error): the quoted
    values are shortened as :func:`shorten` would show them; a line still too long (a long unquoted value)
    keeps its start and its end, where the ``expected ...`` is.
    """

    def cut(match: re.Match) -> str:
        quoted = match.group(0)
        if len(quoted) <= limit:
            return quoted
        inner, mark = quoted[1:-1], quoted[0]  # already as repr shows it: cut, not quoted again
        suffix = f" ({len(inner)} characters)"
        budget = max(limit - len(suffix) - 5, 8)
        head = budget * 3 // 5
        return f"{mark}{inner[:head]}...{inner[-(budget - head):]}{mark}{suffix}"

    message = _QUOTED.sub(cut, message)
    if len(message) <= line:
        return message
    keep = line - 40
    return f"{message[:keep // 2]} ... [{len(message)} characters] ... {message[-(keep - keep // 2):]}"


def error_line(exc: BaseException) -> str:
    """The one line an exception gives on stderr: its first line (or its type), kept short (:func:`short_line`)."""
    text = str(exc)
    first = text.splitlines()[0] if text.strip() else type(exc).__name__
    return short_line(first)


def fail(exc: BaseException) -> int:
    """A verb's refusal: ``error: `` and :func:`error_line` on stderr, and exit code 2."""
    print(f"error: {error_line(exc)}", file=sys.stderr)
    return 2


# -- progress bars (issue 27, point 5) ----------------------------------------------------------------
QUIET_ENV = {"HF_HUB_DISABLE_PROGRESS_BARS": "1", "TQDM_DISABLE": "1"}
"""What turns the bars off in a process started from this one (its imports read them): Hugging Face's bars
(MiniLM's ``Loading weights``) and any tqdm bar."""


@contextmanager
def progress_bars(enabled: bool) -> Iterator[None]:
    """Leave the bars as they are (``enabled``), or turn every bar off for the block: ``--no-progress``.

    lgm_lite's own bars take ``progress=False`` from each verb; this silences the rest, above all the
    text encoder's ``Loading weights`` bar that transformers draws when MiniLM loads (the library's
    ``disable_progress_bar``, or the environment it reads on import), here and in any worker process
    started inside the block. Everything is put back as it was afterwards.
    """
    if enabled:
        yield
        return
    saved = {name: os.environ.get(name) for name in QUIET_ENV}
    hf_logging = sys.modules.get("transformers.utils.logging")
    was_on = hf_logging.is_progress_bar_enabled() if hf_logging is not None else None
    os.environ.update(QUIET_ENV)
    if hf_logging is not None:
        hf_logging.disable_progress_bar()
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        _restore_hf_bars(was_on, saved["HF_HUB_DISABLE_PROGRESS_BARS"])


def _restore_hf_bars(was_on: bool | None, env_value: str | None) -> None:
    """Put transformers' bars back as they were before :func:`progress_bars` (imported during it: as the
    environment had them)."""
    hf_logging = sys.modules.get("transformers.utils.logging")
    if hf_logging is None:
        return
    if was_on is None:
        was_on = (env_value or "").strip().upper() not in ("1", "ON", "YES", "TRUE")
    if was_on:
        import warnings

        with warnings.catch_warnings():  # Hugging Face's own (download) bars stay as it read the environment on import
            warnings.simplefilter("ignore", UserWarning)
            hf_logging.enable_progress_bar()
