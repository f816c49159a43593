"""The template commands of §4.1, and their vocabulary.

Each successful grasp-and-place pair is annotated with one command:

* stacks: ``stack the {a} block on the {b} block``, where *b* is the block the placed block now rests on;
* rows: ``move the {a} block next to the {b} block``, where *b* is the nearest other block to the place location.

*a* is always the block that was grasped. Colours are the world's eight names.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from lgm_lite.world.colors import COLOR_NAMES

TASKS: tuple[str, ...] = ("rows", "stacks")
"""The dataset's tasks (SPOT-Q and the world's task checks call them ``row`` and ``stack``)."""
SPOTQ_TASK: dict[str, str] = {"rows": "row", "stacks": "stack"}
"""Dataset task to the SPOT-Q / :mod:`lgm_lite.world.tasks` name."""

TEMPLATES: dict[str, str] = {
    "stacks": "stack the {a} block on the {b} block",
    "rows": "move the {a} block next to the {b} block",
}


class CommandError(ValueError):
    """A command, task or colour the templates do not know; the message names it and what was expected."""


def check_task(task: str) -> str:
    """``task`` if it is a dataset task, else a one-line :class:`CommandError`."""
    if task not in TASKS:
        raise CommandError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
    return task


def make_command(task: str, a: str, b: str) -> str:
    """The template command for ``task`` that moves the ``a`` block onto / next to the ``b`` block."""
    for name in (a, b):
        if name not in COLOR_NAMES:
            raise CommandError(f"unknown colour {name!r}; expected one of {', '.join(COLOR_NAMES)}")
    if a == b:
        raise CommandError(f"a command names two blocks; got {a!r} twice")
    return TEMPLATES[check_task(task)].format(a=a, b=b)


def _template_pattern(template: str) -> re.Pattern[str]:
    colors = "|".join(COLOR_NAMES)
    text = re.escape(template).replace(r"\{a\}", f"(?P<a>{colors})").replace(r"\{b\}", f"(?P<b>{colors})")
    return re.compile(f"^{text}$")


_PATTERNS = {task: _template_pattern(t) for task, t in TEMPLATES.items()}


def parse_command(task: str, command: str) -> tuple[str, str]:
    """The colours ``(a, b)`` named by a template command of ``task``; :class:`CommandError` if it is not one."""
    match = _PATTERNS[check_task(task)].match(command)
    if match is None:
        raise CommandError(f"{command!r} is not a {task} command; expected {TEMPLATES[task]!r}")
    return match["a"], match["b"]


def tokens(command: str) -> list[str]:
    """The words of a command, lower-cased (the tokenisation the vocabulary counts)."""
    return re.findall(r"[a-z]+", command.lower())


def vocabulary(commands: Iterable[str]) -> list[str]:
    """The sorted set of words used by ``commands``."""
    return sorted({w for c in commands for w in tokens(c)})


def template_vocabulary(task: str) -> list[str]:
    """Every word a template command of ``task`` can use: the template's words and the eight colours."""
    words = set(tokens(TEMPLATES[check_task(task)].format(a="", b=""))) | set(COLOR_NAMES)
    return sorted(words)


def pair_key(a: str, b: str) -> str:
    """The order-invariant name of a colour pair (§4.3), e.g. ``"red+blue"``, in the world's colour order."""
    first, second = sorted((a, b), key=COLOR_NAMES.index)
    return f"{first}+{second}"
