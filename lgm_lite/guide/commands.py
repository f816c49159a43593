"""Reading the guided policy's commands, in any words, and checking them against the scene.

Any command goes to the shipped :class:`~lgm_lite.guide.reader.CommandReader`, which reads the
task (stack or row), the block to move and the block it goes onto or next to, with learned heads
over MiniLM and a fuzzy colour match; no regex over the two templates gates it. A command it cannot
read, an empty one, or a colour that is not in the scene is a :class:`GuideError` with one line
naming the value and what was expected, raised before any action is taken.
"""

from __future__ import annotations

from collections.abc import Sequence

from lgm_lite.cli_support import shorten
from lgm_lite.commands.templates import make_command


class GuideError(ValueError):
    """A command, colour, model or checkpoint the guided policy cannot use; the message says what was expected."""


def parse_guide_command(command: str) -> tuple[str, str, str]:
    """``(task, a, b)`` of a free-form command, task ``"stacks"`` or ``"rows"``; a :class:`GuideError` otherwise."""
    from lgm_lite.guide.reader import default_reader

    reading = default_reader().read(command)
    return reading.task, reading.a, reading.b


def read_in_scene(command: str, scene_colors: Sequence[str], reader=None):
    """The :class:`~lgm_lite.guide.reader.Reading` of ``command`` by ``reader`` (default: the shipped one), whose
    two colours must be blocks of the scene (else a :class:`GuideError` lists the colours present)."""
    from lgm_lite.guide.reader import default_reader

    _check_scene_colors(scene_colors)
    reading = (reader or default_reader()).read(command)
    for name in (reading.a, reading.b):
        if name not in scene_colors:
            raise GuideError(
                f"the command {shorten(command)} names the {name} block, which is not in the scene; "
                f"expected one of the colours present: {', '.join(scene_colors)}"
            )
    return reading


def _check_scene_colors(scene_colors: object) -> None:
    """The scene's colours must be a non-empty list of block colour names; else a one-line :class:`GuideError`."""
    from lgm_lite.world.colors import COLOR_NAMES

    if isinstance(scene_colors, (str, bytes)) or not isinstance(scene_colors, Sequence) or not scene_colors:
        raise GuideError(f"the scene's colours {shorten(scene_colors)} are not a list of colour names; expected e.g. "
                         f"{list(COLOR_NAMES[:4])}")  # fmt: skip
    unknown = [c for c in scene_colors if c not in COLOR_NAMES]
    if unknown:
        raise GuideError(f"the scene's colour {shorten(unknown[0])} is unknown; expected some of "
                         f"{', '.join(COLOR_NAMES)}")  # fmt: skip


def check_in_scene(command: str, scene_colors: Sequence[str]) -> tuple[str, str, str]:
    """:func:`read_in_scene` as ``(task, a, b)``."""
    reading = read_in_scene(command, scene_colors)
    return reading.task, reading.a, reading.b


def goal_commands(task: str, goal: Sequence[str]) -> list[str]:
    """The step-by-step commands that build ``goal`` (§5.1): ``goal[i]`` onto / next to ``goal[i-1]``."""
    return [make_command(task, goal[i], goal[i - 1]) for i in range(1, len(goal))]
