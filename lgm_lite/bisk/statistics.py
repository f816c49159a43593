"""Table 6: the statistics of the Bisk et al. data and of its physically feasible subset (App. C.2).

Per set of utterances: the configurations they come from, the word types, the
tokens, the utterances and the mean utterance length in tokens. Tokens are
lowercased words and single punctuation marks (:data:`TOKEN_PATTERN`); Bisk
et al. do not state their tokeniser, so types and tokens differ a little from
theirs (1,795 types and 235,420 tokens against 1,820 and 233,544, on the same
12,975 utterances).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence

from lgm_lite.bisk.examples import Move

TOKEN_PATTERN = re.compile(r"\w+|[^\w\s]")
"""A token: a run of word characters, or one other non-space character; text is lowercased first."""


def tokens(text: str) -> list[str]:
    """The tokens of one utterance."""
    return TOKEN_PATTERN.findall(text.lower())


def table6_row(moves: Iterable[Move]) -> dict:
    """Table 6's columns for the utterances of ``moves``."""
    moves = list(moves)
    utterances = [u for m in moves for u in m.instructions]
    toks = [tokens(u) for u in utterances]
    n_tokens = sum(map(len, toks))
    return {
        "configs": len({(m.split, m.filename) for m in moves}),
        "types": len({t for ts in toks for t in ts}),
        "tokens": n_tokens,
        "utterances": len(utterances),
        "mean_length": round(n_tokens / max(len(utterances), 1), 2),
        "moves": len(moves),
    }


def table6(sets: dict[str, Sequence[Move]]) -> dict[str, dict]:
    """Table 6 for each named set of moves (e.g. ``all``, ``single_block``, ``feasible``)."""
    return {name: table6_row(moves) for name, moves in sets.items()}


def filter_all(directory=None, configs: int | None = None, progress: bool = True,
               calibration: str | None = None) -> dict:  # fmt: skip
    """Every split filtered (:func:`lgm_lite.bisk.feasibility.filter_split`) with ``calibration`` (default:
    :data:`~lgm_lite.bisk.feasibility.DEFAULT_CALIBRATION`), by split; ``configs`` limits each."""
    from lgm_lite.bisk.feasibility import DEFAULT_CALIBRATION, criteria, filter_split
    from lgm_lite.bisk.loader import SPLITS, load_split

    rules = criteria(calibration or DEFAULT_CALIBRATION)
    return {split: filter_split(split, load_split(split, directory)[:configs], progress, rules) for split in SPLITS}


def table6_metrics(filtered: dict) -> dict:
    """Table 6 for all moves, the single-block moves and the feasible ones, with the filter's per-split counts."""
    from lgm_lite.bisk.examples import all_moves
    from lgm_lite.bisk.feasibility import tolerances

    calibration = next((f.calibration for f in filtered.values()), None)
    every = [m for f in filtered.values() for m in all_moves(f.configs)]
    single = [v.move for f in filtered.values() for v in f.judged]
    kept = [m for f in filtered.values() for m in f.kept]
    return {
        "table6": table6({"all": every, "single_block": single, "feasible": kept}),
        "filter": {split: f.summary() for split, f in filtered.items()},
        "calibration": calibration,
        "tolerances": tolerances(calibration) if calibration else tolerances(),
        "configurations_per_split": {split: len(f.configs) for split, f in filtered.items()},
        "tokeniser": TOKEN_PATTERN.pattern + " on lowercased text",
    }
