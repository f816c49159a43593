"""The eight block colours of the simulated world (paper §4.1, Good Robot)."""

from __future__ import annotations

from collections.abc import Iterable

from lgm_lite.world.errors import WorldError

COLORS: dict[str, tuple[float, float, float]] = {
    "red": (0.86, 0.15, 0.15),
    "blue": (0.15, 0.35, 0.85),
    "green": (0.15, 0.65, 0.25),
    "yellow": (0.95, 0.85, 0.15),
    "brown": (0.50, 0.30, 0.12),
    "orange": (0.98, 0.55, 0.10),
    "gray": (0.55, 0.55, 0.55),
    "purple": (0.55, 0.20, 0.70),
}
"""Name to linear RGB in [0, 1]. The order is the canonical colour order."""

COLOR_NAMES: tuple[str, ...] = tuple(COLORS)


def check_color(name: str) -> str:
    """Return ``name`` if it is a known colour, else raise a one-line error listing the options."""
    if not isinstance(name, str) or name not in COLORS:
        raise WorldError(f"unknown colour {name!r}; expected one of {', '.join(COLOR_NAMES)}")
    return name


def check_colors(names: Iterable[str]) -> list[str]:
    """Validate a list of distinct colour names."""
    names = [check_color(n) for n in names]
    if len(set(names)) != len(names):
        raise WorldError(f"colours {names!r} repeat a name; expected distinct colours")
    return names
