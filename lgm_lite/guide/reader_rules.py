"""What the command reader refuses by rule, not by its learned heads (lgm_lite's addition).

The reader's heads (:mod:`lgm_lite.guide.reader`) were trained on requests to act, so they read every
command as one. Some commands are not requests, or do not say which blocks they mean, whatever their
words; those are refused here, each with one line naming the words that made the call:

* **A negation** (:func:`negation`): "don't put the red block on the blue one", "never stack ...",
  "anywhere except on the blue block". The heads would carry out the very move it forbids.
* **A question** (:func:`question`): "did you put ...?", "why is the green block next to ...?", "how do
  I ...?". It asks about a move rather than for one. A polite request framed as a question ("can you
  ...?", "could you please ...?", "do you mind ...?", "how about ...?") is a request, not refused.
* **A block without a colour** (:func:`uncoloured_block`): "put the block next to the red one on the blue
  one". The block it means is not one the reader can name.
* **A colour named twice** (:func:`repeated_colour`): "red on blue or blue on red", "red on blue and
  then blue on red". Two readings, or two moves; the reader carries out one move.
* **A word in a colour's place** (:func:`unknown_colour_words`): "the pink block", "the gold one". Not a
  refusal of its own: it makes the refusal that follows name the word instead of blaming the task.

Each rule reads the command's words only (:func:`lgm_lite.guide.reader.words_of`), so it costs
microseconds and runs before MiniLM does.
"""

from __future__ import annotations

from collections.abc import Sequence

NEGATIONS = frozenset({"not", "never", "nor", "neither", "except", "excluding", "dont", "cant", "wont", "shouldnt",
                       "mustnt", "doesnt", "didnt", "cannot"})  # fmt: skip
"""Words that negate or exclude (besides any word ending in "n't")."""
NEGATION_PHRASES: tuple[tuple[str, ...], ...] = (("other", "than"), ("rather", "than"), ("instead", "of"),
                                                 ("anywhere", "but"), ("anything", "but"))  # fmt: skip
"""Word pairs that exclude what follows them."""
WH_WORDS = frozenset({"why", "how", "what", "which", "who", "whose"})
"""First words of a question ("why is ...", "how do I ...")."""
CLAUSE_WH_WORDS = frozenset({"when", "where", "once", "after", "before"})
"""First words that open a question only when the command ends in a question mark: "where does it go?" asks,
"when you're ready, put ..." and "where the gap is, set ..." ask for a move."""
AUXILIARIES = frozenset({"did", "do", "does", "was", "were", "is", "are", "am", "has", "have", "had", "should"})
"""First words of a yes-no question when a subject follows ("did you ...", "is the red block ...", "should I ...");
"do put it there" is an emphatic request. "can", "could", "would", "will" and "shall" are not among them: "can you
stack ..." is a request."""
SUBJECTS = frozenset({"you", "i", "we", "they", "it", "he", "she", "there", "this", "that", "the", "a", "an", "my",
                      "your", "any", "all"})  # fmt: skip
"""Words that open the subject of a yes-no question."""
REQUEST_OPENERS: tuple[tuple[str, ...], ...] = (("do", "you", "mind"), ("how", "about"), ("what", "about"))
"""Question openings that make a request or a suggestion ("do you mind putting ...", "how about ...")."""
LEADING_FILLERS = frozenset({"hey", "hi", "hello", "ok", "okay", "so", "um", "uh", "well", "robot", "now", "right",
                             "alright", "and", "oh"})  # fmt: skip
"""Words a command may open with before its first real word ("hey robot, did you ...")."""
BLOCK_NOUNS = frozenset({"block", "cube", "box", "brick"})
"""Nouns that name one block (the plural "blocks" names no particular one)."""
DETERMINERS = frozenset({"the", "a", "an", "that", "this", "another", "some", "any"})
"""Words that open a noun phrase: "the block" with nothing between names a block by no colour."""
NOT_COLOURS = frozenset({"same", "other", "first", "second", "third", "last", "next", "top", "bottom", "one",
                         "big", "small", "little", "large", "tiny", "left", "right", "middle", "each", "every",
                         "single", "whole", "new", "old", "whichever", "remaining", "closest", "nearest"})  # fmt: skip
"""Words that can stand before a block noun without being meant as its colour."""


def negation(words: Sequence[str]) -> str | None:
    """The first word (or word pair) of ``words`` that negates or excludes, or None."""
    for i, word in enumerate(words):
        if word in NEGATIONS or word.endswith("n't"):
            return word
        if i + 1 < len(words) and (word, words[i + 1]) in NEGATION_PHRASES:
            return f"{word} {words[i + 1]}"
    return None


def question(words: Sequence[str], text: str = "") -> str | None:
    """The words that open ``words`` as a question about the blocks, not a request to move them, or None.

    A command is such a question when its first word past :data:`LEADING_FILLERS` is one of :data:`WH_WORDS`, one
    of :data:`CLAUSE_WH_WORDS` with ``text`` (the raw command) ending in a question mark, or one of
    :data:`AUXILIARIES` with a subject after it (:data:`SUBJECTS`), and it does not begin one of
    :data:`REQUEST_OPENERS`. A question mark alone makes no question: "red on blue?" asks for the move."""
    start = next((i for i, w in enumerate(words) if w not in LEADING_FILLERS), None)
    if start is None or any(tuple(words[start : start + len(o)]) == o for o in REQUEST_OPENERS):
        return None
    word, after = words[start], words[start + 1] if start + 1 < len(words) else ""
    asks = text.rstrip().endswith("?")
    if word in WH_WORDS or (word in CLAUSE_WH_WORDS and asks) or (word in AUXILIARIES and after in SUBJECTS):
        return f"{word} {after}".strip()
    return None


def uncoloured_block(words: Sequence[str]) -> str | None:
    """The first "the block" (a determiner of :data:`DETERMINERS`, then straight away a noun of
    :data:`BLOCK_NOUNS`) in ``words``, or None: a block the command names by no colour."""
    for i in range(len(words) - 1):
        if words[i] in DETERMINERS and words[i + 1] in BLOCK_NOUNS:
            return f"{words[i]} {words[i + 1]}"
    return None


def repeated_colour(colours_in_order: Sequence[str]) -> str | None:
    """The first colour named more than once (``colours_in_order``: each colour mention's colour), or None."""
    seen: set[str] = set()
    for colour in colours_in_order:
        if colour in seen:
            return colour
        seen.add(colour)
    return None


def unknown_colour_words(words: Sequence[str], colour_indices: Sequence[int], known: frozenset[str]) -> list[str]:
    """Words that stand where a colour would, before a block noun ("the pink block", "the gold one"), but are not
    one: neither a colour mention (``colour_indices``), a determiner, a word of :data:`NOT_COLOURS` nor a word of
    the grammar (``known``)."""
    nouns = BLOCK_NOUNS | {"one"}
    found = []
    for i in range(1, len(words)):
        before = words[i - 1]
        if words[i] not in nouns or i - 1 in colour_indices:
            continue
        if before in DETERMINERS or before in NOT_COLOURS or before in known or not before.isalpha():
            continue
        found.append(before)
    return list(dict.fromkeys(found))
