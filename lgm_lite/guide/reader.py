"""Reading a free-form command: which task, which block moves, onto or next to which block (lgm_lite's addition).

The paper's commands are two templates; a person writes "put the red one on
top of the blue block", "Red beside blue!" or "stak the red blok on the blue
block". :class:`CommandReader` turns any of them into ``(task, a, b)`` for the
guided agent, or refuses with one line that says what it could not tell:

* **Colours** (:func:`find_colours`): every word is matched against the eight colour names (and
  "grey") with rapidfuzz's edit-distance ratio, so case, punctuation and typos ("gren", "bleu") do
  not matter. A word that is closer to a known non-colour word of the grammar than to any colour
  ("grab" against "gray") is not a colour, and neither is an English word (a whole word of MiniLM's
  vocabulary, :func:`english_words`: "row" is not brown, "hello" not yellow) unless it stands where a
  colour does, before a block noun ("the ted cube"), or cuts a colour name short ("blu").
* **Task** (learned): a linear head says ``stacks``, ``rows`` or ``other`` (a command for something
  else: "paint the red block blue") from two short phrases, each embedded alone as the mean of
  all-MiniLM-L6-v2's last layer (the sentence space that model was trained for, where unseen words
  land near seen ones): the *relation*, the words just before *b* ("on top of", "next to", "atop"),
  and the *action*, the words before the first colour ("put", "pick up", "paint", "how many"). The
  action is what tells "hide the red block behind the blue one" from a row. The head is trained
  on the seen paraphrases of :mod:`~lgm_lite.commands.paraphrase` and a small grammar of other
  requests (:data:`OTHER_FRAMES`), never on held-out forms or the refusal test file.
* **Roles** (learned): a linear head on MiniLM's layer-3 state of each colour word scores how
  much it is the block to move; a softmax over the named colours picks *a*, the other is *b*.
  Layer 3 is where the Bisk role probe found the roles best told apart (notebook 07).
* **Refusals**: by rule (:mod:`~lgm_lite.guide.reader_rules`), a negation, a question, a colour named
  more than once, a block named by no colour, or a word in a colour's place that is none; then no
  colour, one colour, more than two, a task or role softmax below :data:`TASK_CONFIDENCE` /
  :data:`ROLE_CONFIDENCE`, or the task ``other``. Each is a :class:`CommandRefused` (a
  :class:`~lgm_lite.guide.commands.GuideError`) raised before anything moves.

``python -m lgm_lite commands reader`` trains the two heads (seconds) and writes
``data/checkpoints/command_reader`` and its results file.
"""

from __future__ import annotations

import functools
import re
import sys
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from lgm_lite.cli_support import shorten
from lgm_lite.commands.paraphrase import (
    CASES,
    GRAMMAR,
    PREFIXES,
    PUNCTUATION,
    SEEN,
    SIDE_FAMILY,
    SUFFIXES,
    _apply_case,
    add_typos,
    paraphrase,
)
from lgm_lite.commands.templates import TASKS, TEMPLATES
from lgm_lite.guide.commands import GuideError
from lgm_lite.masker.embeddings import MINILM_LAYERS
from lgm_lite.world.colors import COLOR_NAMES

READER_KIND = "command_reader"
READER_TASKS: tuple[str, ...] = (*TASKS, "other")
"""The task head's classes: the two tasks, and a request for something else."""
COLOUR_ALIASES: dict[str, str] = {"grey": "gray"}
COLOUR_CUTOFF = 66.0
"""A word is a colour when its rapidfuzz ratio (0-100) to a colour name reaches this: one edit of a three-letter
name ("rwd", "erd"), one or two of a longer one ("gren", "bleu", "purpel")."""
TASK_CONFIDENCE = 0.6
"""Between the two tasks, the task head's softmax must reach this, else "cannot tell which task"."""
OTHER_CONFIDENCE = 0.7
"""A command whose ``other`` probability reaches this is refused as a request for something else."""
ROLE_DIM = 385
"""The role head's input: a layer-3 state and the word's position in the command (0 to 1)."""
ROLE_CONFIDENCE = 0.75
"""The role head's softmax for the block to move must reach this, else "cannot tell which block moves"."""
ROLE_LAYER = 3
"""MiniLM layer whose word states both heads read."""
EXAMPLE = TEMPLATES["stacks"].format(a="red", b="blue")
MAX_PIECES = 512
"""The longest command MiniLM can read, in word pieces with its two markers: its ``max_position_embeddings``."""

OTHER_FRAMES: tuple[str, ...] = (
    "paint the {a} block {b}", "colour the {a} {noun} {b}", "swap the {a} and the {b} blocks",
    "switch the {a} {noun} with the {b} {noun}", "push the {a} {noun} away from the {b} {noun}",
    "take the {a} {noun} off the {b} {noun}", "knock the {a} {noun} over", "throw the {a} {noun}",
    "hide the {a} {noun}", "rotate the {a} {noun}", "turn the {a} {noun} around", "give me the {a} {noun}",
    "hand me the {a} {noun}", "point at the {a} {noun}", "what colour is the {a} {noun}",
    "how many {a} blocks are there", "remove the {a} {noun}", "lift the {a} {noun}", "shake the {a} {noun}",
    "count the blocks", "sort the blocks by colour", "clean the table", "brew some tea", "tell me a joke",
    "what time is it", "dance", "stop", "go home", "open the gripper", "close the gripper",
    "put the {a} {noun} under the {b} {noun}", "put the {a} {noun} in the box",
    "throw the {a} {noun} at the {b} {noun}", "compare the {a} and {b} blocks", "is the {a} {noun} on the {b} one",
    "find the {a} {noun}", "look at the {b} {noun}", "wave at me",
)  # fmt: skip
"""Requests that are neither task, for the task head's ``other`` class (the refusal test file is not among them)."""


class CommandRefused(GuideError):
    """A command the reader cannot carry out; the message says what it could not tell."""


WORD = re.compile(r"[a-z0-9]+(?:'[a-z]+)?", re.IGNORECASE)


def words_of(command: str) -> list[str]:
    """The command's words, lower-cased, punctuation dropped (apostrophes kept inside a word)."""
    return [w.lower() for w in WORD.findall(command)]


def _grammar_words() -> set[str]:
    found: set[str] = set()

    def walk(value) -> None:
        if isinstance(value, str):
            found.update(words_of(re.sub(r"\{[a-z_]+\}", " ", value)))
        elif isinstance(value, dict):
            for v in value.values():
                walk(v)
        elif isinstance(value, (tuple, list)):
            for v in value:
                walk(v)

    walk(GRAMMAR)
    walk(OTHER_FRAMES)
    walk(list(SIDE_FAMILY.values()))
    walk(list(TEMPLATES.values()))
    return found - set(COLOR_NAMES)


KNOWN_WORDS: frozenset[str] = frozenset(_grammar_words() | {"a", "an", "them", "then", "and", "blocks", "cubes",
                                                           "grab", "great", "bed", "read", "bread", "gran"})
"""Words that are never colours: the grammar's own words and a few near misses of colour names."""


@dataclass(frozen=True)
class Mention:
    """A colour named by the command: the word's index, the word as written, the colour and the match score."""

    index: int
    word: str
    colour: str
    score: float
    weak: bool = False
    """As close to a word of the grammar as to the colour ("cbue": "cube" or "blue"?)."""


@functools.lru_cache(maxsize=1)
def english_words() -> frozenset[str]:
    """The whole words of MiniLM's word-piece vocabulary (about 20,000, lower case; colour names left out): the
    lexicon that tells a real word ("row", "tray", "hello") from a misspelt colour ("gren", "yelow")."""
    from lgm_lite.masker.embeddings import minilm_path

    entries = (Path(minilm_path()) / "vocab.txt").read_text(encoding="utf-8").split()
    return frozenset(w for w in entries if w.isalpha() and w.islower() and len(w) > 1) - set(COLOR_NAMES) - set(
        COLOUR_ALIASES)


SLOT_NOUNS = ("block", "blocks", "cube", "cubes", "one", "ones", "box", "brick")
"""Nouns after which a word stands in a colour's slot ("the ted cube"): there an English word may be a misspelt
colour. A misspelt noun counts (rapidfuzz ratio :data:`SLOT_NOUN_CUTOFF` or more: "cuube", "blok", "oone")."""
SLOT_NOUN_CUTOFF = 75.0


def _in_colour_slot(words: Sequence[str], i: int) -> bool:
    """Whether ``words[i]`` comes straight before a block noun (:data:`SLOT_NOUNS`), as a colour does."""
    from rapidfuzz import fuzz, process

    after = words[i + 1] if i + 1 < len(words) else ""
    return bool(after) and process.extractOne(after, SLOT_NOUNS, scorer=fuzz.ratio,
                                              score_cutoff=SLOT_NOUN_CUTOFF) is not None  # fmt: skip


def _could_be_colour(words: Sequence[str], i: int, names: Sequence[str]) -> bool:
    """Whether ``words[i]``, no colour name, may be read as a misspelt one: it is not a word of the grammar, and it
    is no English word (:func:`english_words`) unless it stands in a colour's slot (:func:`_in_colour_slot`: "the
    ted cube") or cuts a colour name short ("blu"). So "row", "hello" and "tray" are not colours."""
    word = words[i]
    if word in KNOWN_WORDS or not word.isalpha():
        return False
    if word not in english_words():
        return True
    return (len(word) >= 3 and any(n.startswith(word) for n in names)) or _in_colour_slot(words, i)


def find_colours(words: Sequence[str], cutoff: float = COLOUR_CUTOFF) -> list[Mention]:
    """The colour words among ``words``: exact names or aliases, else rapidfuzz matches at ``cutoff`` or more of
    a word that may be a misspelt colour (:func:`_could_be_colour`: "gren" is green, "row" is not brown).

    A word as close to a word of the grammar as to its colour ("cbue": "cube" or "blue"?) is a *weak*
    match, kept only while the command names at most two colours without it.
    """
    from rapidfuzz import fuzz, process

    names = [*COLOR_NAMES, *COLOUR_ALIASES]
    known = list(KNOWN_WORDS)
    strong, weak = [], []
    for i, word in enumerate(words):
        if word in names:
            strong.append(Mention(i, word, COLOUR_ALIASES.get(word, word), 100.0))
            continue
        if not _could_be_colour(words, i, names):
            continue
        best = process.extractOne(word, names, scorer=fuzz.ratio, score_cutoff=cutoff)
        if best is None:
            continue
        rival = process.extractOne(word, known, scorer=fuzz.ratio)
        if rival is not None and rival[1] > best[1]:
            continue
        tie = rival is not None and rival[1] == best[1]
        mention = Mention(i, word, COLOUR_ALIASES.get(best[0], best[0]), float(best[1]), tie)
        (weak if tie else strong).append(mention)
    if len({m.colour for m in strong + weak}) > 2:
        return strong
    return sorted(strong + weak, key=lambda m: m.index)


@dataclass
class Reading:
    """What the reader understood: the task, *a* and *b*, and how sure each head was."""

    command: str
    task: str
    a: str
    b: str
    task_confidence: float
    role_confidence: float
    mentions: list[Mention] = field(default_factory=list)

    def describe(self) -> str:
        """One line for people: e.g. ``stacks: move red onto blue (task 0.99, roles 0.97)``."""
        how = "onto" if self.task == "stacks" else "next to"
        return (f"{self.task}: move {self.a} {how} {self.b} (task {self.task_confidence:.2f}, "
                f"roles {self.role_confidence:.2f})")  # fmt: skip


class ReaderHeads(nn.Module):
    """The two linear heads: the task from the relation and action phrases (each embedded alone, side by side),
    and how much each colour word is the block to move (from its layer-3 state)."""

    def __init__(self, dim: int = 384) -> None:
        super().__init__()
        self.task = nn.Linear(2 * dim, len(READER_TASKS))
        self.role = nn.Linear(ROLE_DIM, 1)


RELATION_WINDOW = 3
"""The task head reads at most this many words just before *b*'s colour (the relation: "on top of", "next to")."""
ACTION_WINDOW = 3
"""... and at most this many just before the first colour (the action: "put", "pick up", "paint")."""
ARTICLES = frozenset({"the", "a", "an"})
"""Words the relation window steps over."""
BOUNDARY = frozenset({"block", "blocks", "one", "cube", "cubes", "it", "and", "please", "now", "okay", "thanks",
                      "you", "kindly", "then"})  # fmt: skip
"""Words that end the relation window: a noun, "it", "and" or a filler before the relation ("... and put it
*on top of* the blue block"), so the verb stays out of it."""
PHRASE_LAYER = MINILM_LAYERS
"""The relation phrase is embedded alone, as the mean of MiniLM's last layer: the sentence-similarity space
all-MiniLM-L6-v2 was trained for, where "atop" lies nearer "on top of" than "next to"."""


@dataclass
class CommandFeatures:
    """One command's words, their layer-3 states (words, 384), and the raw command's MiniLM states at every layer."""

    words: list[str]
    states: torch.Tensor
    hidden: tuple[torch.Tensor, ...]
    """Per layer, (tokens, 384) of the command as the masker tokenises it (CLS ... SEP)."""

    def role_inputs(self, indices: Sequence[int]) -> torch.Tensor:
        position = torch.tensor([[k / max(len(self.words) - 1, 1)] for k in indices])
        return torch.cat([self.states[list(indices)], position], dim=1)


def _words_before(words: Sequence[str], index: int, cap: int, stop: Collection[int] = ()) -> list[int]:
    """The indices of at most ``cap`` words just before ``words[index]``, back to a :data:`BOUNDARY` word or an
    index in ``stop``, articles skipped."""
    picked: list[int] = []
    for k in range(index - 1, -1, -1):
        if k in stop or words[k] in BOUNDARY or len(picked) == cap:
            break
        if words[k] not in ARTICLES:
            picked.insert(0, k)
    return picked


def relation_window(words: Sequence[str], b_index: int | None, colour_indices: Sequence[int]) -> str:
    """The words that relate *a* to *b*: those just before *b* (``words[b_index]``), back to a noun, "it",
    "and", a filler or a colour (articles skipped), at most :data:`RELATION_WINDOW`; if there are none, or
    no *b*, every word but the colours and articles."""
    skip = set(colour_indices)
    picked = _words_before(words, b_index, RELATION_WINDOW, skip) if b_index is not None else []
    if not picked:
        picked = [k for k in range(len(words)) if k not in skip and words[k] not in ARTICLES]
    return " ".join(words[k] for k in picked) or " ".join(words)


def action_window(words: Sequence[str], first_colour: int | None) -> str:
    """The words that say what to do with the blocks: those just before the first colour named
    (``words[first_colour]``), back to a noun, "it", "and" or a filler (articles skipped), at most
    :data:`ACTION_WINDOW` ("put", "pick up", "paint", "how many"); empty for "red on blue"; every word but the
    articles when no colour is named."""
    if first_colour is None:
        return " ".join(w for w in words if w not in ARTICLES)
    return " ".join(words[k] for k in _words_before(words, first_colour, ACTION_WINDOW))


class Features:
    """MiniLM's states for commands, tokenised as the masker tokenises them; each word's state is its first piece's."""

    def __init__(self) -> None:
        from lgm_lite.masker.embeddings import MiniLM

        self.minilm = MiniLM()

    @torch.no_grad()
    def __call__(self, commands: Sequence[str]) -> list[CommandFeatures]:
        """Many commands in one padded pass (for training)."""
        texts = [_text(c) for c in commands]
        enc = self.minilm.tokenizer(texts, return_tensors="pt", padding=True, return_offsets_mapping=True)
        offsets = enc.pop("offset_mapping")
        out = self.minilm.model(**enc, output_hidden_states=True)
        result = []
        for i, text in enumerate(texts):
            n = int(enc["attention_mask"][i].sum())
            result.append(_command_features(text, offsets[i, :n], tuple(h[i, :n] for h in out.hidden_states)))
        return result

    @torch.no_grad()
    def phrases(self, texts: Sequence[str]) -> torch.Tensor:
        """Each text embedded alone: the mean of :data:`PHRASE_LAYER`'s states, scaled to length 10, (N, 384)."""
        enc = self.minilm.tokenizer(list(texts), return_tensors="pt", padding=True)
        hidden = self.minilm.model(**enc, output_hidden_states=True).hidden_states[PHRASE_LAYER]
        weight = enc["attention_mask"][..., None].float()
        return _phrase_vectors((hidden * weight).sum(1) / weight.sum(1))

    @torch.no_grad()
    def packed(self, command: str, phrases: Sequence[str]) -> tuple[CommandFeatures, torch.Tensor]:
        """:meth:`__call__` for one command and :meth:`phrases` for ``phrases``, in one MiniLM pass.

        The command and each phrase are laid end to end in one sequence, each with its own positions
        and attending only to itself (a block-diagonal mask), so every segment's states are what it
        would get alone (up to float rounding), while the weights are read once: on one core this
        costs about two thirds of two separate passes.
        """
        text = _text(command)
        enc = self.minilm.tokenizer([text, *phrases], return_offsets_mapping=True)
        pieces = enc["input_ids"]
        segment = torch.cat([torch.full((len(ids),), k) for k, ids in enumerate(pieces)])
        out = self.minilm.model(
            input_ids=torch.tensor([[i for ids in pieces for i in ids]]),
            attention_mask=(segment[:, None] == segment[None, :])[None, None],
            position_ids=torch.cat([torch.arange(len(ids)) for ids in pieces])[None],
            token_type_ids=torch.zeros(1, len(segment), dtype=torch.long),
            output_hidden_states=True,
        )
        n = len(pieces[0])
        offsets = torch.tensor(enc["offset_mapping"][0])
        feats = _command_features(text, offsets, tuple(h[0, :n] for h in out.hidden_states))
        last = out.hidden_states[PHRASE_LAYER][0]
        means = [last[segment == k].mean(0) for k in range(1, len(pieces))]
        return feats, _phrase_vectors(torch.stack(means)) if means else torch.zeros(0, last.shape[-1])


def _text(command: str) -> str:
    """The text MiniLM reads: the command, or "." if it has no word."""
    return command if WORD.search(command) else "."


def _command_features(text: str, offsets: torch.Tensor, hidden: tuple[torch.Tensor, ...]) -> CommandFeatures:
    """A command's words and each word's :data:`ROLE_LAYER` state (its first word piece's), from its
    tokens' ``offsets`` (tokens, 2; CLS ... SEP) and ``hidden`` states (per layer, tokens x 384)."""
    n = len(offsets)
    spans = [m.span() for m in WORD.finditer(text)]
    firsts = [next((t for t in range(1, n - 1) if offsets[t, 0] < end and offsets[t, 1] > start), 0)
              for start, end in spans]  # fmt: skip
    words = [text[s:e].lower() for s, e in spans] or ["."]
    return CommandFeatures(words, hidden[ROLE_LAYER][firsts or [0]], hidden)


def _phrase_vectors(means: torch.Tensor) -> torch.Tensor:
    """Mean-pooled phrase states, scaled to length 10 (the task head's input scale)."""
    return nn.functional.normalize(means, dim=1) * 10.0


def check_not_empty(command: object) -> str:
    """``command`` if it is text with a word in it; else :class:`CommandRefused` (before any model loads): not a
    string, not valid text (a lone surrogate, as an undecodable byte on the command line becomes), or empty."""
    if not isinstance(command, str):
        raise CommandRefused(f"the command {shorten(command)} is a {type(command).__name__}, not text; expected a "
                             f"string, e.g. {EXAMPLE!r}")  # fmt: skip
    try:
        command.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise CommandRefused(f"the command {shorten(command)} is not valid text ({exc.reason} at character "
                             f"{exc.start}); expected UTF-8 text, e.g. {EXAMPLE!r}") from None  # fmt: skip
    if not words_of(command):
        raise CommandRefused(f"the command {shorten(command)} is empty; expected e.g. {EXAMPLE!r}")
    return command


def _refuse_by_rule(command: str, words: Sequence[str]) -> None:
    """The refusals of :mod:`lgm_lite.guide.reader_rules` that need only the words: a negation or a question."""
    from lgm_lite.guide.reader_rules import negation, question

    said = negation(words)
    if said:
        raise CommandRefused(f"cannot carry out {shorten(command)}: it says {said!r}, and the reader carries out "
                             f"only what a command asks for, not what it rules out; expected e.g. {EXAMPLE!r}")
    asked = question(words, command)
    if asked:
        raise CommandRefused(f"cannot carry out {shorten(command)}: it asks a question ({asked!r} ...) rather "
                             f"than for a move; expected a request, e.g. {EXAMPLE!r}")  # fmt: skip


def _no_colour_for(command: str, words: Sequence[str], mentions: Sequence[Mention]) -> str:
    """What a refusal says when a command names fewer than two colours: the words it has in a colour's place
    (:func:`lgm_lite.guide.reader_rules.unknown_colour_words`), if any, with the colours there are."""
    from lgm_lite.guide.reader_rules import unknown_colour_words

    unknown = unknown_colour_words(words, [m.index for m in mentions], KNOWN_WORDS)
    if not unknown:
        return ""
    listed = ", ".join(repr(w) for w in unknown)
    what = "is not a block colour" if len(unknown) == 1 else "are not block colours"
    return f"{listed} {what} (expected {', '.join(COLOR_NAMES)})"


class CommandReader:
    """Free-form command to ``(task, a, b)`` (:meth:`read`), or a one-line :class:`CommandRefused`."""

    def __init__(self, heads: ReaderHeads, card: dict | None = None) -> None:
        self.heads = heads.eval()
        self.card = card or {}
        self.features = Features()

    @torch.no_grad()
    def analyse(self, command: str) -> dict:
        """Everything the heads see and say: the words, the colour mentions, the role logits, the task
        probabilities (``stacks``, ``rows``, ``other``) and the MiniLM features (for the masker's cache)."""
        words = words_of(_text(command)) or ["."]
        mentions = find_colours(words)
        colours = list(dict.fromkeys(m.colour for m in mentions))
        indices = [m.index for m in mentions]
        # the relation window depends on which colour is b, which the role head decides from this same
        # pass: embed the window before each colour (and the no-b fallback) and pick one afterwards
        if len(colours) >= 2:
            windows = {c: relation_window(words, next(m.index for m in mentions if m.colour == c), indices)
                       for c in colours}  # fmt: skip
        else:
            windows = {None: relation_window(words, None, indices)}
        action = action_window(words, mentions[0].index if mentions else None)
        phrases = list(dict.fromkeys([action, *windows.values()]))
        feats, vectors = self.features.packed(command, phrases)
        roles = self.heads.role(feats.role_inputs(indices)).squeeze(-1).numpy() if mentions else np.zeros(0)
        per_colour = np.array([max(r for m, r in zip(mentions, roles) if m.colour == c) for c in colours])
        role_p = np.exp(per_colour - per_colour.max()) if len(colours) else np.zeros(0)
        role_p = role_p / role_p.sum() if len(colours) else role_p
        b = colours[int(np.argsort(-role_p)[1])] if len(colours) >= 2 else None
        relation = windows[b]
        task_x = torch.cat([vectors[phrases.index(relation)], vectors[phrases.index(action)]])
        task_p = torch.softmax(self.heads.task(task_x), -1).numpy()
        return {"features": feats, "mentions": mentions, "colours": colours, "role_p": role_p, "task_p": task_p,
                "relation": relation, "action": action}

    @staticmethod
    def _check_repeats(command: str, mentions: Sequence[Mention], colours: Sequence[str]) -> None:
        """Refuse a command that names a colour twice (weak matches aside): one block twice, or two blocks with one
        of them named again (more than one move, or a choice between two)."""
        from lgm_lite.guide.reader_rules import repeated_colour

        twice = repeated_colour([m.colour for m in mentions if not m.weak])
        if twice and len(colours) == 1:
            raise CommandRefused(f"cannot carry out {shorten(command)}: it names the {twice} block twice; "
                                 "expected two different colours")  # fmt: skip
        if twice and len(colours) == 2:
            raise CommandRefused(f"cannot carry out {shorten(command)}: it names the {twice} block more than once, "
                                 "so it asks for more than one move or gives a choice; expected one move between "
                                 f"two blocks, e.g. {EXAMPLE!r}")  # fmt: skip

    @staticmethod
    def _check_colours(command: str, words: Sequence[str], mentions: Sequence[Mention],
                       colours: Sequence[str]) -> None:  # fmt: skip
        """Refuse unless the command names exactly two blocks, each once and each by its colour."""
        from lgm_lite.guide.reader_rules import uncoloured_block

        if not colours:
            raise CommandRefused(f"cannot carry out {shorten(command)}: cannot tell which block to move (it names no "
                                 f"colour; expected two of {', '.join(COLOR_NAMES)})")  # fmt: skip
        if len(colours) == 1:
            raise CommandRefused(f"cannot carry out {shorten(command)}: cannot tell where to put the {colours[0]} "
                                 "block (it names no second block)")  # fmt: skip
        if len(colours) > 2:
            raise CommandRefused(f"cannot carry out {shorten(command)}: it names {len(colours)} blocks "
                                 f"({', '.join(colours)}); cannot tell which one moves where (expected two)")
        bare = uncoloured_block(words)
        if bare:
            raise CommandRefused(f"cannot carry out {shorten(command)}: it names a block by no colour ({bare!r}); "
                                 f"expected each block named by its colour, e.g. {EXAMPLE!r}")  # fmt: skip

    def read(self, command: str) -> Reading:
        """The task, the block to move and the block it goes onto / next to; :class:`CommandRefused` if unclear."""
        check_not_empty(command)
        pieces = len(self.features.minilm.tokenizer(_text(command))["input_ids"])
        if pieces > MAX_PIECES:  # MiniLM has no position past them: refused, not a traceback (issue 27, point 6)
            raise CommandRefused(f"the command {shorten(command)} is too long ({pieces} word pieces); expected at "
                                 f"most {MAX_PIECES}, e.g. {EXAMPLE!r}")  # fmt: skip
        words = words_of(command)
        _refuse_by_rule(command, words)
        info = self.analyse(command)
        self.last = info
        mentions, colours, role_p, task_p = info["mentions"], info["colours"], info["role_p"], info["task_p"]
        stack_p, row_p, other_p = (float(task_p[READER_TASKS.index(t)]) for t in ("stacks", "rows", "other"))
        task = "stacks" if stack_p >= row_p else "rows"
        task_conf = max(stack_p, row_p) / max(stack_p + row_p, 1e-12)
        unknown = _no_colour_for(command, words, mentions) if len(colours) < 2 else ""
        if unknown:  # a word in a colour's place: the likeliest cause of whatever else fails
            raise CommandRefused(f"cannot carry out {shorten(command)}: {unknown}")
        self._check_repeats(command, mentions, colours)  # structure first: the task head reads such commands badly
        if other_p >= OTHER_CONFIDENCE or task_conf < TASK_CONFIDENCE:
            raise CommandRefused(f"cannot carry out {shorten(command)}: cannot tell which task it asks for (stack "
                                 f"{stack_p:.2f}, row {row_p:.2f}, something else {other_p:.2f}); "
                                 f"expected e.g. {EXAMPLE!r}")  # fmt: skip
        self._check_colours(command, words, mentions, colours)
        first = int(np.argmax(role_p))
        if role_p[first] < ROLE_CONFIDENCE:
            raise CommandRefused(f"cannot carry out {shorten(command)}: cannot tell which block moves, the "
                                 f"{colours[0]} or the {colours[1]} ({role_p[0]:.2f} against {role_p[1]:.2f})")
        return Reading(command, task, colours[first], colours[1 - first], task_conf, float(role_p[first]), mentions)


# -- training -------------------------------------------------------------------------------------------------
def other_command(rng: np.random.Generator) -> str:
    """A request for neither task, from :data:`OTHER_FRAMES` with seen fillers, case, punctuation and typos."""
    a, b = (str(c) for c in rng.permutation(COLOR_NAMES)[:2])
    frame = OTHER_FRAMES[int(rng.integers(len(OTHER_FRAMES)))]
    noun = ("block", "one")[int(rng.integers(2))]
    text = " ".join(p for p in (PREFIXES[SEEN][int(rng.integers(len(PREFIXES[SEEN])))],
                                frame.format(a=a, b=b, noun=noun),
                                SUFFIXES[SEEN][int(rng.integers(len(SUFFIXES[SEEN])))]) if p)  # fmt: skip
    text = _apply_case(text, CASES[int(rng.integers(len(CASES)))]) + PUNCTUATION[int(rng.integers(len(PUNCTUATION)))]
    return add_typos(text, rng)


def training_commands(count: int, seed: int, language: str = "seen") -> list[tuple[str, str, str, str]]:
    """``(command, task, a, b)``: seeded commands of both tasks in ``language`` (rows a fifth with a side), plus
    one request for something else per five (task ``other``, colours empty)."""
    from lgm_lite.commands.sides import SIDES

    rng = np.random.default_rng([int(seed), 8])
    sides = list(SIDES)
    out = []
    for i in range(count):
        if i % 5 == 4:
            out.append((other_command(rng), "other", "", ""))
            continue
        task = TASKS[int(rng.integers(2))]
        a, b = (str(c) for c in rng.permutation(COLOR_NAMES)[:2])
        side_command = task == "rows" and language == "seen" and rng.random() < 0.2
        lang = "side" if side_command else language
        side = sides[int(rng.integers(4))] if side_command else None
        out.append((paraphrase(task, a, b, lang, (seed, i), side), task, a, b))
    return out


def _head_batches(features: Sequence[CommandFeatures], data, embed) -> tuple[torch.Tensor, ...]:
    """Training rows: task inputs and labels (every command), role inputs (N, M, 385), their mask and *a*'s index."""
    relations, actions, task_y, groups, targets = [], [], [], [], []
    for feats, (_, task, a, b) in zip(features, data):
        mentions = find_colours(feats.words)
        colours = [m.colour for m in mentions]
        if task != "other":
            b_index = next((m.index for m in mentions if m.colour == b), None)
        else:  # a request for something else: its last colour stands for b
            b_index = mentions[-1].index if len(mentions) >= 2 else None
        relations.append(relation_window(feats.words, b_index, [m.index for m in mentions]))
        actions.append(action_window(feats.words, mentions[0].index if mentions else None))
        task_y.append(READER_TASKS.index(task))
        if task != "other" and set(colours) == {a, b}:
            groups.append(feats.role_inputs([m.index for m in mentions]))
            targets.append(colours.index(a))
    width = max((len(g) for g in groups), default=1)
    x = torch.zeros(len(groups), width, ROLE_DIM)
    mask = torch.zeros(len(groups), width, dtype=torch.bool)
    for i, g in enumerate(groups):
        x[i, : len(g)], mask[i, : len(g)] = g, True
    phrases = relations + actions
    vectors = torch.cat([embed(phrases[i : i + 256]) for i in range(0, len(phrases), 256)])
    task_x = torch.cat([vectors[: len(relations)], vectors[len(relations) :]], dim=1)
    return task_x, torch.tensor(task_y), x, mask, torch.tensor(targets, dtype=torch.long)


def train_reader(count: int = 4000, seed: int = 0, steps: int = 300, progress: bool = True) -> tuple[ReaderHeads, dict]:
    """Fit both heads on :func:`training_commands` (full batch, Adam); returns the heads and a summary."""
    from tqdm import tqdm

    torch.manual_seed(seed)
    data = training_commands(count, seed)
    feats = Features()
    features: list[CommandFeatures] = []
    for start in tqdm(range(0, len(data), 64), desc="reader features", disable=not progress, file=sys.stderr):
        features += feats([c for c, *_ in data[start : start + 64]])
    x_task, y_task, x_role, mask, y_role = _head_batches(features, data, feats.phrases)
    heads = ReaderHeads()
    opt = torch.optim.Adam(heads.parameters(), lr=0.02, weight_decay=1e-4)
    for _ in range(steps):
        opt.zero_grad()
        role_logits = heads.role(x_role).squeeze(-1).masked_fill(~mask, -1e9)
        cross = nn.functional.cross_entropy
        loss = cross(heads.task(x_task), y_task) + cross(role_logits, y_role)
        loss.backward()
        opt.step()
    return heads.eval(), {"commands": len(data), "role_examples": len(y_role), "steps": steps,
                          "final_loss": round(float(loss.detach()), 4)}  # fmt: skip


def reader_accuracy(reader: CommandReader, data: Sequence[tuple[str, str, str, str]]) -> dict:
    """On commands of known meaning: the share read right (task, a and b), refused, and read wrong."""
    right = refused = wrong = 0
    for command, task, a, b in data:
        try:
            r = reader.read(command)
        except CommandRefused:
            refused += task != "other"
            right += task == "other"
            continue
        if (r.task, r.a, r.b) == (task, a, b):
            right += 1
        else:
            wrong += 1
    n = max(len(data), 1)
    return {"commands": len(data), "read_right": right / n, "refused": refused / n, "read_wrong": wrong / n}


# -- files ----------------------------------------------------------------------------------------------------
DEFAULT_READER = "command_reader.safetensors"


def save_reader(heads: ReaderHeads, path: str | Path, extra: dict) -> Path:
    from lgm_lite.checkpoints import write_checkpoint

    card = {"kind": READER_KIND, "tasks": list(READER_TASKS), "layer": ROLE_LAYER, "phrase_layer": PHRASE_LAYER,
            "colour_cutoff": COLOUR_CUTOFF, **extra}  # fmt: skip
    return write_checkpoint(heads.state_dict(), path, card)


def reader_card_schema() -> dict:
    """A command reader's card schema (:class:`lgm_lite.checkpoints.Field`): what :func:`save_reader` writes."""
    from lgm_lite.checkpoints import Field

    layer = Field("integer", required=True, low=0, high=MINILM_LAYERS)
    return {"tasks": Field("list", required=True, items=Field("string")), "layer": layer, "phrase_layer": layer,
            "colour_cutoff": Field("number", low=0, high=100), "train": Field("object"),
            "seed": Field("integer", low=0), "scores": Field("object"), "command": Field("string")}  # fmt: skip


def check_reader_card(card: dict) -> None:
    """The heads read MiniLM where this code does: the card's task order and layers must be the module's
    (:data:`READER_TASKS`, :data:`ROLE_LAYER`, :data:`PHRASE_LAYER`); else a
    :class:`~lgm_lite.checkpoints.CardError`."""
    from lgm_lite.checkpoints import CardError

    for key, want in (("tasks", list(READER_TASKS)), ("layer", ROLE_LAYER), ("phrase_layer", PHRASE_LAYER)):
        if card.get(key) != want:
            raise CardError(f"field {key!r} is {shorten(card.get(key))}; expected {want!r}, as this reader code reads")


def load_reader(path: str | Path | None = None) -> CommandReader:
    """The reader in ``path`` (default: the shipped one); a missing or broken file, a card that breaks its schema
    or NaN weights are a one-line :class:`GuideError` (:func:`lgm_lite.checkpoints.read_checkpoint`)."""
    from lgm_lite.checkpoints import check_fit, read_checkpoint
    from lgm_lite.provenance import CHECKPOINTS_DIR

    path = Path(path) if path is not None else CHECKPOINTS_DIR / DEFAULT_READER
    schema = reader_card_schema()
    state, card = read_checkpoint(path, READER_KIND, GuideError, "reader train", schema, check_reader_card)
    heads = ReaderHeads()
    check_fit(state, heads.state_dict(), Path(path).with_suffix(".safetensors"), GuideError, "command reader")
    heads.load_state_dict(state)
    return CommandReader(heads, card)


_DEFAULT: dict[str, CommandReader] = {}


def default_reader() -> CommandReader:
    """The shipped reader, loaded once per process."""
    if "reader" not in _DEFAULT:
        _DEFAULT["reader"] = load_reader()
    return _DEFAULT["reader"]
