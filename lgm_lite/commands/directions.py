"""Image flips and what they do to direction words in a command (paper §4.1: "manipulating the command accordingly").

The four flips of §4.1 are the symmetries of the square top-down image that
reverse its handedness. With ``n`` the image side, pixel ``(row, col)`` goes to:

* ``horizontal``: ``(row, n-1-col)``, a mirror across the vertical axis; left <-> right, world x mirrored.
  (This is the flip torchvision calls horizontal.)
* ``vertical``: ``(n-1-row, col)``, a mirror across the horizontal axis; top <-> bottom, world y mirrored.
* ``diagonal``: ``(col, row)``, the transpose; left <-> top, right <-> bottom, world ``(x, y) -> (-y, -x)``.
* ``antidiagonal``: ``(n-1-col, n-1-row)``; left <-> bottom, right <-> top, world ``(x, y) -> (y, x)``.

World coordinates are taken about the workspace centre, with ``col`` growing
with x and ``row`` as y falls.

Direction words are read as *image* directions, as a person looking at the
top-down view would use them. Each word belongs to one family, and a flip maps
it to the family's word for the flipped direction. For image-west (towards
column 0), image-east, image-north (towards row 0) and image-south:

* relation: ``to the left of``, ``to the right of``, ``above``, ``below``;
* superlative: ``leftmost``, ``rightmost``, ``topmost``, ``bottommost``;
* compass: ``west``, ``east``, ``north``, ``south``;
* side: ``left``, ``right``, ``top``, ``bottom``;
* vertical only: ``upper`` / ``lower`` and ``up`` / ``down`` (north / south).

The relation family keeps commands grammatical: under the transpose, "to the
left of the red block" becomes "above the red block" and back. ``upper`` /
``lower`` and ``up`` / ``down`` flip to each other within the vertical pair and
to ``left`` / ``right`` under a diagonal flip (which come back as ``top`` /
``bottom``), so those two words alone do not survive two diagonal flips
word for word. Vertical relations in the *world*, "on top of" and "on the top
of", are about height, not the image, and no flip changes them; nor does "pick up". Words are
matched whole and case-insensitively; a capitalised word stays capitalised.
The template commands of §4.1 contain no direction words, so for them every
flip leaves the command as it is; the Bisk et al. stage (§4.4) reuses this.
"""

from __future__ import annotations

import re

FLIPS: tuple[str, ...] = ("horizontal", "vertical", "diagonal", "antidiagonal")
"""The four flips of §4.1, in the order the augmented datasets use (after the identity)."""
IDENTITY = "identity"
VARIANTS: tuple[str, ...] = (IDENTITY, *FLIPS)
"""The identity followed by the four flips: the five geometric variants of every training example."""

# image directions as (drow, dcol)
WEST, EAST, NORTH, SOUTH = (0, -1), (0, 1), (-1, 0), (1, 0)

FAMILIES: tuple[dict[tuple[int, int], str], ...] = (
    {WEST: "to the left of", EAST: "to the right of", NORTH: "above", SOUTH: "below"},
    {WEST: "leftmost", EAST: "rightmost", NORTH: "topmost", SOUTH: "bottommost"},
    {WEST: "west", EAST: "east", NORTH: "north", SOUTH: "south"},
    {WEST: "left", EAST: "right", NORTH: "top", SOUTH: "bottom"},
)
"""Families of direction phrases; a flip maps a phrase to its family's phrase for the flipped direction."""
VERTICAL_ONLY: dict[str, tuple[str, tuple[int, int]]] = {
    "upper": ("lower", NORTH),
    "lower": ("upper", SOUTH),
    "up": ("down", NORTH),
    "down": ("up", SOUTH),
}
"""Words with only a vertical partner: the vertical flips swap them, the diagonal ones map them via :data:`FAMILIES`."""
PROTECTED: tuple[str, ...] = ("on top of", "on the top of", "pick up", "picks up", "picking up")
"""World-vertical phrases that no image flip changes ("pick up" lifts a block; it names no image direction)."""


def check_flip(flip: str) -> str:
    """``flip`` if it is the identity or one of :data:`FLIPS`, else a one-line ``ValueError``."""
    if flip not in VARIANTS:
        raise ValueError(f"unknown flip {flip!r}; expected one of {', '.join(VARIANTS)}")
    return flip


def flip_direction(direction: tuple[int, int], flip: str) -> tuple[int, int]:
    """The image direction ``(drow, dcol)`` after ``flip``."""
    dr, dc = direction
    return {
        IDENTITY: (dr, dc),
        "horizontal": (dr, -dc),
        "vertical": (-dr, dc),
        "diagonal": (dc, dr),
        "antidiagonal": (-dc, -dr),
    }[check_flip(flip)]


def _phrase_table() -> dict[str, tuple[dict[tuple[int, int], str], tuple[int, int]]]:
    table = {}
    for family in FAMILIES:
        for direction, phrase in family.items():
            table.setdefault(phrase, (family, direction))
    return table


_PHRASES = _phrase_table()
_ALL = sorted([*PROTECTED, *_PHRASES, *VERTICAL_ONLY], key=len, reverse=True)
_PATTERN = re.compile(r"\b(" + "|".join(re.escape(p).replace(r"\ ", r"\s+") for p in _ALL) + r")\b", re.IGNORECASE)


def _flip_phrase(phrase: str, flip: str) -> str:
    key = " ".join(phrase.lower().split())
    if key in PROTECTED:
        return phrase
    if key in VERTICAL_ONLY:
        partner, direction = VERTICAL_ONLY[key]
        if flip == IDENTITY or flip == "horizontal":
            return phrase
        if flip == "vertical":
            return _match_case(partner, phrase)
        return _match_case(FAMILIES[-1][flip_direction(direction, flip)], phrase)
    family, direction = _PHRASES[key]
    return _match_case(family[flip_direction(direction, flip)], phrase)


def _match_case(word: str, like: str) -> str:
    if like.isupper() and len(like) > 1:
        return word.upper()
    if like[:1].isupper():
        return word[:1].upper() + word[1:]
    return word


def flip_direction_words(text: str, flip: str) -> str:
    """``text`` with every image-direction word changed to match ``flip`` (see the module's tables)."""
    check_flip(flip)
    if flip == IDENTITY:
        return text
    return _PATTERN.sub(lambda m: _flip_phrase(m.group(0), flip), text)
