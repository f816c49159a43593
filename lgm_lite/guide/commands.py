"""Reading the guided policy's commands: the two templates of §4.1, checked against the scene.

``stack the {a} block on the {b} block`` is a stacking command and
``move the {a} block next to the {b} block`` a row command. Anything else,
an empty command, or a colour that is not in the scene is a
:class:`GuideError` with one line naming the value and what was expected,
raised before any action is taken.
"""

from __future__ import annotations

from collections.abc import Sequence

from lgm_lite.commands.templates import TEMPLATES, CommandError, make_command, parse_command
from lgm_lite.world.colors import COLOR_NAMES


class GuideError(ValueError):
    """A command, colour, model or checkpoint the guided policy cannot use; the message says what was expected."""


TASK_OF_VERB = {"stack": "stacks", "move": "rows"}
"""The first word of a template command names its task."""


def parse_guide_command(command: str) -> tuple[str, str, str]:
    """``(task, a, b)`` of a template command, task ``"stacks"`` or ``"rows"``; a :class:`GuideError` otherwise."""
    if not isinstance(command, str) or not command.strip():
        example = TEMPLATES["stacks"].format(a="red", b="blue")
        raise GuideError(f"the command {command!r} is empty; expected e.g. {example!r}")
    text = " ".join(command.lower().split())
    task = TASK_OF_VERB.get(text.split()[0])
    if task is None:
        raise GuideError(
            f"cannot parse the command {command!r}; expected {TEMPLATES['stacks']!r} or {TEMPLATES['rows']!r}"
        )
    try:
        a, b = parse_command(task, text)
    except CommandError:
        words = [w for w in text.split() if w not in TEMPLATES[task].split()]
        unknown = [w for w in words if w not in COLOR_NAMES]
        hint = f" ({unknown[0]!r} is not a colour; expected one of {', '.join(COLOR_NAMES)})" if unknown else ""
        raise GuideError(f"cannot parse the command {command!r}{hint}; expected {TEMPLATES[task]!r}") from None
    if a == b:
        raise GuideError(f"the command {command!r} names the {a} block twice; expected two different colours")
    return task, a, b


def check_in_scene(command: str, scene_colors: Sequence[str]) -> tuple[str, str, str]:
    """:func:`parse_guide_command`, plus: both colours must be blocks of the scene (else the error lists them)."""
    task, a, b = parse_guide_command(command)
    for name in (a, b):
        if name not in scene_colors:
            raise GuideError(
                f"the command {command!r} names the {name} block, which is not in the scene; "
                f"expected one of the colours present: {', '.join(scene_colors)}"
            )
    return task, a, b


def goal_commands(task: str, goal: Sequence[str]) -> list[str]:
    """The step-by-step commands that build ``goal`` (§5.1): ``goal[i]`` onto / next to ``goal[i-1]``."""
    return [make_command(task, goal[i], goal[i - 1]) for i in range(1, len(goal))]
