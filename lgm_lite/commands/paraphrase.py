"""Commands in people's words: a seeded grammar of paraphrases for every recorded pair (lgm_lite's addition).

§4.1 annotates each successful grasp/place pair with one of two templates.
People say the same thing in many ways, so this module gives each pair
*varied* commands from a small grammar, with a held-out split of surface forms
that is the language counterpart of Table 3's colour-pair folds.

A paraphrase is a :class:`Phrasing`: the abstract choices (frame, verb, nouns,
relation, filler, case, punctuation) made from a seeded generator, then
:func:`render`-ed to text. The grammar (:data:`GRAMMAR`) has one pool per slot,
each word or phrase tagged ``seen`` or ``heldout``:

* **frames** (word orders): the full sentence ``"{verb} the {a} {noun} {rel} the {b} {noun}"``, the
  two-clause ``"pick up the {a} {noun} and put it {rel} the {b} {noun}"``, the target-first
  ``"{rel} the {b} {noun}, {verb} the {a} {noun}"``, the elliptical ``"{a} {rel} {b}"`` and one without
  articles, and ``"i want the {a} {noun} {rel} the {b} {noun}"``; held out: ``"the {a} {noun} goes {rel} the {b}
  {noun}"`` and ``"grab the {a} ... and ..."``;
* **verbs**: stack, put, place, move, lay (stacks); move, put, place, push, bring (rows); held out: set, drop, slide;
* **nouns**: block, one; held out: cube;
* **relations**: on, onto, on top of, over, on to (stacks); next to, beside, by, near, adjacent to (rows);
  held out: atop, upon (stacks), alongside, close to (rows);
* **fillers**: please, can you, could you please, now, okay, i'd like you to, thanks; held out: would you kindly,
  i need you to, thank you;
* **case and punctuation** (never held out): lower case, Sentence case, Title Case, UPPER CASE; none, ".", "!", "...".

**Typos**: after case and punctuation, each word of three or more letters gets
one character edit with probability :data:`TYPO_RATE` (6%): a deletion, a
doubled letter, two neighbours swapped, or a letter replaced by a neighbour on
a QWERTY keyboard. Direction words of a side command are never edited, so
the side it names stays readable.

**Languages** (:data:`LANGUAGES`): ``template`` is §4.1's command itself;
``seen`` draws every slot from the seen pools; ``heldout`` draws at least one
slot from a held-out pool (the others from either), so no held-out command
can occur in training; ``side`` is a rows command that names the side of *b*
the block goes to (:mod:`~lgm_lite.commands.sides`), built from the seen pools.

Everything is drawn from ``numpy.random.default_rng`` seeded by a key of
integers, so the same key gives the same command byte for byte on every
machine. Side phrases are chosen after the image flip (:func:`render`'s
``flip``), typos after that, so a flipped command is the flip's true command
with the same typos.
"""

from __future__ import annotations

import string
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from lgm_lite.commands.directions import FAMILIES, IDENTITY, flip_direction
from lgm_lite.commands.templates import TEMPLATES, check_task

LANGUAGES: tuple[str, ...] = ("template", "seen", "heldout", "side")
"""The language splits: §4.1's templates, seen paraphrases, held-out paraphrases, side-naming row commands."""
SEEN, HELDOUT = "seen", "heldout"
TYPO_RATE = 0.06
"""Chance that a word of three or more letters gets one character edit."""
TYPO_MIN_LETTERS = 3
HELDOUT_SLOT_SHARE = 0.5
"""In a held-out paraphrase, each slot with a held-out pool draws from it with this chance (at least one does)."""

Pool = dict[str, tuple[str, ...]]
"""A slot's choices: ``{"seen": (...), "heldout": (...)}``."""

FRAMES: dict[str, Pool] = {
    "stacks": {
        SEEN: (
            "{verb} the {a} {noun_a} {rel} the {b} {noun_b}",
            "{take} the {a} {noun_a} and {put} it {rel} the {b} {noun_b}",
            "{rel} the {b} {noun_b}, {verb} the {a} {noun_a}",
            "{a} {rel} {b}",
            "{verb} {a} {rel} {b}",
            "i want the {a} {noun_a} {rel} the {b} {noun_b}",
        ),
        HELDOUT: (
            "the {a} {noun_a} goes {rel} the {b} {noun_b}",
            "grab the {a} {noun_a} and {put} it {rel} the {b} {noun_b}",
        ),
    },
}
FRAMES["rows"] = FRAMES["stacks"]
"""Word orders; ``rel`` is the task's relation (or a side phrase), ``take``/``put`` a two-clause frame's verbs."""

VERBS: dict[str, Pool] = {
    "stacks": {SEEN: ("stack", "put", "place", "move", "lay"), HELDOUT: ("set", "drop")},
    "rows": {SEEN: ("move", "put", "place", "push", "bring"), HELDOUT: ("set", "slide")},
}
TAKE: Pool = {SEEN: ("pick up", "take"), HELDOUT: ()}
PUT: dict[str, Pool] = {
    "stacks": {SEEN: ("put", "place", "stack"), HELDOUT: ("set", "drop")},
    "rows": {SEEN: ("put", "place", "move"), HELDOUT: ("set", "slide")},
}
NOUNS: Pool = {SEEN: ("block", "one"), HELDOUT: ("cube",)}
RELATIONS: dict[str, Pool] = {
    "stacks": {SEEN: ("on", "onto", "on top of", "over", "on to"), HELDOUT: ("atop", "upon")},
    "rows": {SEEN: ("next to", "beside", "by", "near", "adjacent to"), HELDOUT: ("alongside", "close to")},
}
PREFIXES: Pool = {SEEN: ("", "", "", "please", "can you", "could you please", "now", "okay", "i'd like you to"),
                  HELDOUT: ("would you kindly", "i need you to")}  # fmt: skip
SUFFIXES: Pool = {SEEN: ("", "", "", "", "please", "thanks"), HELDOUT: ("thank you",)}
REQUESTS: frozenset[str] = frozenset({"can you", "could you please", "i'd like you to", "would you kindly",
                                      "i need you to"})
"""Prefixes that need an imperative frame after them; other frames drop them (keeping the sentence grammatical)."""
CASES: tuple[str, ...] = ("lower", "lower", "sentence", "title", "upper")
PUNCTUATION: tuple[str, ...] = ("", "", ".", "!", "...")
SIDE_FAMILY = FAMILIES[0]
"""Side phrases: the relation family of :mod:`~lgm_lite.commands.directions` ("to the left of", "above", ...),
which every flip maps onto itself."""

GRAMMAR: dict[str, object] = {"frames": FRAMES, "verbs": VERBS, "take": TAKE, "put": PUT, "nouns": NOUNS,
                              "relations": RELATIONS, "prefixes": PREFIXES, "suffixes": SUFFIXES}  # fmt: skip
"""Every pool of the grammar, for the notebook and the tests."""

KEYBOARD_ROWS = ("qwertyuiop", "asdfghjkl", "zxcvbnm")


@dataclass(frozen=True)
class Phrasing:
    """The choices behind one paraphrase, before it is rendered to text."""

    task: str
    a: str
    b: str
    frame: str
    verb: str
    take: str
    put: str
    noun_a: str
    noun_b: str
    rel: str
    prefix: str
    suffix: str
    case: str
    punctuation: str
    side: tuple[int, int] | None = None
    """The image direction from *b* to *a*'s place, named by the command (side commands only)."""
    typo_key: tuple[int, ...] = ()
    """Seeds the typos (empty: none)."""


def pool(choices: Pool, language: str) -> tuple[str, ...]:
    """The choices a ``language`` may draw from: the seen ones, or for ``heldout`` the seen and held-out ones."""
    return choices[SEEN] + (choices[HELDOUT] if language == HELDOUT else ())


def _pick(rng: np.random.Generator, choices: Sequence[str]) -> str:
    return choices[int(rng.integers(len(choices)))]


def _slots(task: str) -> dict[str, Pool]:
    return {"frame": FRAMES[task], "verb": VERBS[task], "take": TAKE, "put": PUT[task], "noun_a": NOUNS,
            "noun_b": NOUNS, "rel": RELATIONS[task], "prefix": PREFIXES, "suffix": SUFFIXES}  # fmt: skip


def compose(task: str, a: str, b: str, language: str, rng: np.random.Generator,
            side: tuple[int, int] | None = None, typos: bool = True) -> Phrasing:  # fmt: skip
    """Draw one :class:`Phrasing` of "move *a* onto / next to *b*" in ``language`` (not ``template``).

    ``side`` (required for ``side``, ignored otherwise) is the image direction ``(drow, dcol)`` from *b*
    to where *a* goes; it replaces the relation with its phrase. ``typos`` draws a typo key.
    """
    check_task(task)
    if language not in LANGUAGES[1:]:
        raise ValueError(f"unknown paraphrase language {language!r}; expected one of {', '.join(LANGUAGES[1:])}")
    if language == "side" and (task != "rows" or side not in SIDE_FAMILY):
        raise ValueError(f"a side command needs the rows task and a side in {sorted(SIDE_FAMILY)}; "
                         f"got {task!r}, {side!r}")  # fmt: skip
    slots = _slots(task)
    frame_heldout = language == HELDOUT and rng.random() < HELDOUT_SLOT_SHARE
    frame = _pick(rng, FRAMES[task][HELDOUT if frame_heldout else SEEN])
    used = used_slots(frame)
    if not is_imperative(frame):
        used = [k for k in used if k != "prefix" or language != HELDOUT]  # its held-out prefixes are requests
    heldout = set()
    if language == HELDOUT:
        open_slots = [k for k in used if slots[k][HELDOUT]]
        heldout = {k for k in open_slots if rng.random() < HELDOUT_SLOT_SHARE}
        if not heldout and not frame_heldout:
            heldout = {open_slots[int(rng.integers(len(open_slots)))]}
    picks = {k: _pick(rng, p[HELDOUT] if k in heldout else p[SEEN]) for k, p in slots.items() if k != "frame"}
    picks["frame"] = frame
    if picks["prefix"] in REQUESTS and not is_imperative(frame):
        picks["prefix"] = ""
    case, punctuation = _pick(rng, CASES), _pick(rng, PUNCTUATION)
    typo_key = tuple(int(v) for v in rng.integers(0, 2**31, size=2)) if typos else ()
    return Phrasing(task, a, b, case=case, punctuation=punctuation, typo_key=typo_key,
                    side=side if language == "side" else None, **picks)  # fmt: skip


def is_imperative(frame: str) -> bool:
    """Whether ``frame`` opens with its verb (so "can you ..." may come before it)."""
    return frame.startswith(("{verb}", "{take}", "grab"))


def used_slots(frame: str) -> list[str]:
    """The slots a frame's text uses (its placeholders, less the colours), plus the prefix and suffix."""
    names = [name for _, name, _, _ in string.Formatter().parse(frame) if name and name not in ("a", "b")]
    return [*dict.fromkeys(names), "prefix", "suffix"]


def uses_heldout(phrasing: Phrasing) -> bool:
    """Whether the text of ``phrasing`` holds a held-out form: its frame, or a slot that its frame uses."""
    slots = _slots(phrasing.task)
    used = ["frame", *used_slots(phrasing.frame)]
    return any(getattr(phrasing, k) in slots[k][HELDOUT] for k in used)


def render(phrasing: Phrasing, flip: str = IDENTITY) -> str:
    """The text of ``phrasing`` for an image flipped by ``flip``: its side phrase flipped, then case,
    punctuation and typos."""
    rel = phrasing.rel
    protected: set[str] = set()
    if phrasing.side is not None:
        rel = SIDE_FAMILY[flip_direction(phrasing.side, flip)]
        protected = set(rel.split())
    words = {"a": phrasing.a, "b": phrasing.b, "verb": phrasing.verb, "take": phrasing.take, "put": phrasing.put,
             "noun_a": phrasing.noun_a, "noun_b": phrasing.noun_b, "rel": rel}  # fmt: skip
    body = phrasing.frame.format(**words)
    text = " ".join(part for part in (phrasing.prefix, body, phrasing.suffix) if part)
    text = " ".join(text.split())
    text = _apply_case(text, phrasing.case) + phrasing.punctuation
    if phrasing.typo_key:
        text = add_typos(text, np.random.default_rng(list(phrasing.typo_key)), protected)
    return text


def _apply_case(text: str, case: str) -> str:
    if case == "upper":
        return text.upper()
    if case == "title":
        return " ".join(w[:1].upper() + w[1:] for w in text.split(" "))
    if case == "sentence":
        return text[:1].upper() + text[1:]
    return text


def _neighbours(letter: str) -> str:
    low = letter.lower()
    for r, row in enumerate(KEYBOARD_ROWS):
        c = row.find(low)
        if c >= 0:
            near = [row[i] for i in (c - 1, c + 1) if 0 <= i < len(row)]
            near += [KEYBOARD_ROWS[rr][c] for rr in (r - 1, r + 1) if 0 <= rr < 3 and c < len(KEYBOARD_ROWS[rr])]
            return "".join(near)
    return low


def typo(word: str, rng: np.random.Generator) -> str:
    """``word`` with one character edit: deletion, doubling, swap of two neighbours, or a keyboard neighbour."""
    i = int(rng.integers(len(word)))
    kind = int(rng.integers(4))
    if kind == 0:
        return word[:i] + word[i + 1 :]
    if kind == 1:
        return word[: i + 1] + word[i] + word[i + 1 :]
    if kind == 2 and i + 1 < len(word):
        return word[:i] + word[i + 1] + word[i] + word[i + 2 :]
    near = _neighbours(word[i])
    new = near[int(rng.integers(len(near)))]
    return word[:i] + (new.upper() if word[i].isupper() else new) + word[i + 1 :]


def add_typos(text: str, rng: np.random.Generator, protected: set[str] = frozenset(),
              rate: float = TYPO_RATE) -> str:  # fmt: skip
    """``text`` with each word of :data:`TYPO_MIN_LETTERS` or more letters edited by :func:`typo` with chance
    ``rate``; words in ``protected`` (lower case) are left alone."""
    out = []
    for token in text.split(" "):
        core = token.strip(string.punctuation)
        draw = rng.random()
        if len(core) >= TYPO_MIN_LETTERS and core.isalpha() and core.lower() not in protected and draw < rate:
            start = token.find(core)
            token = token[:start] + typo(core, rng) + token[start + len(core) :]
        out.append(token)
    return " ".join(out)


def paraphrase(task: str, a: str, b: str, language: str, key: Sequence[int],
               side: tuple[int, int] | None = None, flip: str = IDENTITY) -> str:  # fmt: skip
    """The command of ``language`` for one pair: the template itself, or a paraphrase drawn from ``key``.

    ``key`` (integers, e.g. seed, example uid and copy) seeds the draw, so it fixes the text byte for byte.
    """
    if language == "template":
        return TEMPLATES[check_task(task)].format(a=a, b=b)
    return render(compose(task, a, b, language, np.random.default_rng([*map(int, key), LANGUAGES.index(language)]),
                          side), flip)  # fmt: skip


def with_side(phrasing: Phrasing, side: tuple[int, int]) -> Phrasing:
    """``phrasing`` naming ``side`` instead of its relation."""
    return replace(phrasing, side=side)


def heldout_forms() -> dict[str, tuple[str, ...]]:
    """Every held-out word, phrase and frame, by slot (what the tests check never reaches training)."""
    forms: dict[str, tuple[str, ...]] = {}
    for name, p in {"frames": FRAMES["stacks"], "take": TAKE, "nouns": NOUNS, "prefixes": PREFIXES,
                    "suffixes": SUFFIXES}.items():  # fmt: skip
        forms[name] = p[HELDOUT]
    for task in ("stacks", "rows"):
        for name, p in (("verbs", VERBS[task]), ("put", PUT[task]), ("relations", RELATIONS[task])):
            forms[f"{name}_{task}"] = p[HELDOUT]
    return forms
