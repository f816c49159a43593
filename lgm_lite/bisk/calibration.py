"""The feasibility filter calibrated against the authors' own train subset (§4.4, App. C.2, issue 30).

The paper removes 49.3%, 43.9% and 38.2% of train, dev and test as physically
infeasible (§4.4) and describes its filter in one sentence: the removed
examples are "typically due to unstable structures toppling or blocks being
placed in overlapping areas" (App. C.2). The authors published the subset they
kept; its train split is :data:`PAPER_SUBSET_FILE` beside the Bisk data (the
dev and test splits are kept back, so the calibration sees train only).

This module holds what the calibration needs:

* :func:`read_paper_subset`: the authors' kept train moves, as
  ``(filename, start, finish)`` keys; :func:`paper_train_moves` selects them;
* :func:`agreement`: precision, recall and Jaccard of a filter's kept moves
  against the authors' (over the usable single-block moves of App. C.1);
* :func:`disagreements`: the moves where the two differ, by reason;
* :func:`fit`: the small grid search (:data:`GRID`) over the ``paper``
  criteria of :mod:`lgm_lite.bisk.feasibility`, on the figures that one
  simulation of train gives (a state's figures do not depend on any
  tolerance), deterministic: the best Jaccard, ties to the one keeping the most
  moves, then the last in grid order (the loosest, but for ``stacked_limit_top``);
  its ``profile`` gives, for each value of each criterion, the best Jaccard
  over the rest of the grid;
* :func:`cross_validate`: the same search left one configuration out at a
  time, pooled: how well a grid's choice carries to configurations it did
  not see;
* :func:`feature_histograms`: each physical figure of the moves the authors
  kept against those they removed, binned (notebook 07 draws them), and
  :func:`stacked_by_convention`: the stacked count so, apart for each height
  convention.
"""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from lgm_lite.bisk.examples import Move
from lgm_lite.bisk.feasibility import CALIBRATIONS, Criteria, MoveVerdict, StateVerdict, judge
from lgm_lite.bisk.loader import BiskError, bisk_dir

PAPER_SUBSET_FILE = "paper_feasible_train.jsonl"
"""The authors' kept train moves, one ``{"split", "filename", "start", "finish"}`` object a line, in the Bisk data
folder (derived from the filtered subset published with the paper's code, esteng/guiding-multi-step)."""
SUBSETS = ("paper-train",)
"""Values of the ``--subset`` option: ``paper-train``, the authors' own train moves."""
Key = tuple[str, int, int]

GRID: dict[str, tuple] = {
    "stacked_limit": (1, 2, 3, 4, None),
    "topple_degrees": (2.0, 2.5, 3.0, 4.0, 5.0, 20.0),
    "settle_motion": (0.5, 1.0, 2.0, None),
    "exclude_final": (True, False),
    "penetration": (0.05, 0.1, 0.15, 0.25),
    "stacked_limit_top": (1, 2, 3, 4, None),
    "support_margin": (0.2, 0.15, 0.1, 0.05, 0.0, None),
}
"""The calibration's search: every combination of these values of the ``paper`` :class:`Criteria` (None: the
check off; for ``stacked_limit_top``, the configurations whose heights are block tops get ``stacked_limit`` too), the
rest as in ``paper`` (the drift tolerance is ``lgm``'s, not searched). Each range runs from strict to loose (the last
value the loosest, None off or the same). A top limit equal to ``stacked_limit`` repeats the "same" combination:
the count of combinations includes those repeats (4,608 of 28,800), which tie and so change no pick."""
FEATURES: dict[str, tuple[str, tuple[float, ...]]] = {
    "stacked": ("blocks resting on others", (-0.5, 0.5, 1.5, 2.5, 3.5, 4.5, 6.5, 9.5, 20.5)),
    "rotation": ("largest turn while settling (°)", (0, 0.5, 1, 2, 3, 5, 10, 20, 90, 180)),
    "motion": ("summed settling motion (sides)", (0, 0.1, 0.25, 0.5, 1, 2, 5, 100)),
    "penetration": ("deepest overlap (sides)", (0, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1)),
    "drop": ("largest drop while settling (sides)", (-1, 0, 0.01, 0.05, 0.25, 1, 100)),
    "drift": ("largest slide while settling (sides)", (0, 0.01, 0.05, 0.25, 1, 100)),
    "support": ("support margin as annotated (sides)", (-1, -0.25, 0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.49, 0.51)),
    "contacts": ("block-on-block contacts as annotated", (-0.5, 0.5, 2.5, 4.5, 8.5, 12.5, 20.5, 40.5)),
}
"""The figures :func:`feature_histograms` bins (a move's figure is the worse of its two states': the larger, but for
the support margin, where it is the smaller), with their axis labels and bin edges (the first and last bins also take
anything beyond their edges)."""
LOWER_IS_WORSE = ("support",)
"""The figures of :data:`FEATURES` whose smaller value is the less stable state."""


def paper_subset_path(directory: str | os.PathLike | None = None) -> Path:
    """Where the authors' train subset is read: :data:`PAPER_SUBSET_FILE` in the Bisk data folder
    (:func:`lgm_lite.bisk.loader.bisk_dir`)."""
    return bisk_dir(directory, download_missing=False) / PAPER_SUBSET_FILE


def read_paper_subset(directory: str | os.PathLike | None = None) -> set[Key]:
    """The authors' kept train moves as ``(filename, start, finish)``; one-line :class:`BiskError` when the file is
    absent (saying where to put it) or a line is malformed (naming it)."""
    path = paper_subset_path(directory)
    if not path.is_file():
        raise BiskError(f"the authors' train subset {PAPER_SUBSET_FILE} is not in {path.parent}; put it there, "
                        "beside trainset_v2.json.gz (one {split, filename, start, finish} object a line, from "
                        "the filtered data of esteng/guiding-multi-step; docs/bisk.md)")  # fmt: skip
    keys = set()
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            keys.add((str(row["filename"]), int(row["start"]), int(row["finish"])))
        except (ValueError, KeyError, TypeError) as exc:
            raise BiskError(f"{path.name} line {number} is not a {{filename, start, finish}} object ({exc}); "
                            "expected one JSON object a line") from None  # fmt: skip
    return keys


def paper_train_moves(moves: Sequence[Move], directory: str | os.PathLike | None = None,
                      configs: Sequence | None = None) -> list[Move]:  # fmt: skip
    """The usable train moves (App. C.1) that the authors kept, in order; with ``configs`` (the whole train split),
    each of the file's moves is first checked to be one of theirs (:func:`check_paper_keys`)."""
    keys = read_paper_subset(directory)
    if configs is not None:
        check_paper_keys(keys, configs)
    return [m for m in moves if m.key in keys]


def check_paper_keys(keys: Iterable[Key], configs: Sequence) -> None:
    """Refuse, in one :class:`BiskError` line, a move of the authors' file that the train split cannot hold: a
    configuration it lacks, or states outside the configuration's (``0 <= start < finish < states``)."""
    states = {c.filename: len(c.states) for c in configs}
    for name, start, finish in sorted(keys):
        if name not in states:
            raise BiskError(f"{PAPER_SUBSET_FILE} names configuration {name!r}, which the train split lacks; "
                            "expected the train configurations' filenames")  # fmt: skip
        if not 0 <= start < finish < states[name]:
            raise BiskError(f"{PAPER_SUBSET_FILE} names the move {start} -> {finish} of {name!r}, which has "
                            f"{states[name]} states; expected 0 <= start < finish < {states[name]}")  # fmt: skip


def agreement(kept: Iterable[Key], paper: Iterable[Key], usable: Iterable[Key]) -> dict:
    """Precision, recall and Jaccard of ``kept`` against ``paper``, both taken within ``usable`` (the single-block
    moves of App. C.1, which are all a filter judges)."""
    usable = set(usable)
    ours, theirs = set(kept) & usable, set(paper) & usable
    both = len(ours & theirs)
    return {
        "usable": len(usable),
        "kept": len(ours),
        "paper_kept": len(theirs),
        "both_kept": both,
        "precision": round(both / max(len(ours), 1), 4),
        "recall": round(both / max(len(theirs), 1), 4),
        "jaccard": round(both / max(len(ours | theirs), 1), 4),
        "removed_fraction": round(1 - len(ours) / max(len(usable), 1), 4),
        "paper_removed_fraction": round(1 - len(theirs) / max(len(usable), 1), 4),
    }


def _closest_check(verdict: MoveVerdict, rules: Criteria) -> str:
    """For a move the filter keeps: the check whose figure came nearest its limit, over both states."""
    def limits(state: StateVerdict) -> dict[str, tuple[str, float | None]]:
        stacked = rules.stack_limit(state.top_convention)
        return {"interpenetrates": ("penetration", rules.penetration), "topples": ("rotation", rules.topple_degrees),
                "falls": ("drop", rules.drift), "drifts": ("drift", rules.drift),
                "unsettled": ("motion", rules.settle_motion), "overhangs": ("support", rules.support_margin),
                "stacked": ("stacked", None if np.isinf(stacked) else stacked)}  # fmt: skip

    ratios: dict[str, float] = {}
    for state in (verdict.before, verdict.after):
        for name, (figure, limit) in limits(state).items():
            if limit:  # a kept state's support margin is at least its limit: nearer the smaller it is
                value = getattr(state, figure)
                ratio = limit / max(value, 1e-9) if figure in LOWER_IS_WORSE else value / limit
                ratios[name] = max(ratios.get(name, -np.inf), ratio)
    return max(ratios, key=ratios.get)


def disagreements(judged: Sequence[MoveVerdict], paper: set[Key], rules: Criteria) -> dict:
    """The moves the filter and the authors judge differently: those it removes and they keep, by its reason; those
    it keeps and they remove, by the check that came nearest to removing them."""
    removed = {}
    kept = {}
    for v in judged:
        theirs = v.move.key in paper
        if v.feasible and not theirs:
            name = f"nearest {_closest_check(v, rules)}"
            kept[name] = kept.get(name, 0) + 1
        elif not v.feasible and theirs:
            removed[v.reason] = removed.get(v.reason, 0) + 1
    order = lambda d: dict(sorted(d.items(), key=lambda kv: (-kv[1], kv[0])))  # noqa: E731
    return {"filter_removes_paper_keeps": order(removed), "filter_keeps_paper_removes": order(kept)}


def rejudge(verdicts: list[list[StateVerdict]], rules: Criteria) -> list[list[StateVerdict]]:
    """The same states judged under other criteria, from their figures (no simulation; same settle steps)."""
    out = []
    for states in verdicts:
        last = len(states) - 1
        figures = [{k: v for k, v in asdict(s).items() if k not in ("reason", "block")} for s in states]
        out.append([judge(f, {}, rules, s == last) for s, f in enumerate(figures)])
    return out


def _kept(moves: Sequence[Move], verdicts: list[list[StateVerdict]]) -> set[Key]:
    return {m.key for m in moves if verdicts[m.config][m.start].feasible and verdicts[m.config][m.finish].feasible}


def _state_table(verdicts: list[list[StateVerdict]]) -> dict[str, np.ndarray]:
    """Every state's figures as arrays, configuration after configuration (``final``: its configuration's last
    state)."""
    flat = [(v, s == len(states) - 1) for states in verdicts for s, v in enumerate(states)]
    table = {name: np.array([getattr(v, name) for v, _ in flat], float)
             for name in ("penetration", "drift", "drop", "rotation", "motion", "stacked", "support")}  # fmt: skip
    table["final"] = np.array([last for _, last in flat], bool)
    table["top"] = np.array([v.top_convention for v, _ in flat], bool)
    return table


def _passing(table: dict[str, np.ndarray], rules: Criteria) -> np.ndarray:
    """Which states pass ``rules`` (:func:`lgm_lite.bisk.feasibility.judge`, vectorised over the states)."""
    ok = (table["penetration"] <= rules.penetration) & (table["rotation"] <= rules.topple_degrees)
    ok &= (table["drop"] <= rules.drift) & (table["drift"] <= rules.drift)
    if rules.settle_motion is not None:
        ok &= table["motion"] <= rules.settle_motion
    ok &= table["stacked"] <= np.where(table["top"], rules.stack_limit(True), rules.stack_limit(False))
    if rules.support_margin is not None:
        ok &= table["support"] >= rules.support_margin
    if rules.exclude_final:
        ok &= ~table["final"]
    return ok


def _move_rows(moves: Sequence[Move], verdicts: list[list[StateVerdict]]) -> tuple[np.ndarray, np.ndarray]:
    """Each move's two states as rows of :func:`_state_table` (the states of every configuration, one after
    another): the row of its start state and of its finish state."""
    offsets = np.cumsum([0] + [len(states) for states in verdicts])
    start = np.array([offsets[m.config] + m.start for m in moves], int)
    finish = np.array([offsets[m.config] + m.finish for m in moves], int)
    return start, finish


def _keeps(moves: Sequence[Move], verdicts: list[list[StateVerdict]], rules: Iterable[Criteria]) -> np.ndarray:
    """Which moves each of ``rules`` keeps (both states pass): a boolean matrix, one row per criteria, one column
    per move."""
    table = _state_table(verdicts)
    start, finish = _move_rows(moves, verdicts)
    rows = [ok[start] & ok[finish] for ok in (_passing(table, r) for r in rules)]
    return np.array(rows, bool).reshape(len(rows), len(moves))


def _mask_agreement(moves: Sequence[Move], keep: np.ndarray, paper: set[Key]) -> dict:
    """:func:`agreement` of the moves a boolean mask keeps, over all of ``moves``."""
    return agreement((m.key for m, k in zip(moves, keep) if k), paper, [m.key for m in moves])


def _grid_keeps(moves: Sequence[Move], verdicts: list[list[StateVerdict]], base: Criteria,
                grid: dict[str, tuple] = GRID) -> tuple[list[dict], np.ndarray]:  # fmt: skip
    """Every combination of ``grid`` (in :func:`itertools.product` order) and which moves it keeps (:func:`_keeps`,
    one row per combination)."""
    names = list(grid)
    combos = [dict(zip(names, values)) for values in itertools.product(*(grid[n] for n in names))]
    return combos, _keeps(moves, verdicts, (replace(base, name="grid", **combo) for combo in combos))


def fit(moves: Sequence[Move], verdicts: list[list[StateVerdict]], paper: set[Key],
        base: Criteria = CALIBRATIONS["paper"]) -> dict:  # fmt: skip
    """The grid search of :data:`GRID` on the train figures: the best criteria (the highest Jaccard with the authors'
    subset; among equals the one that keeps the most moves, then the last in grid order), its agreement,
    and where ``base`` (the committed criteria) stands. ``base`` supplies the criteria the grid does not search."""
    combos, keeps = _grid_keeps(moves, verdicts, base)
    theirs = np.array([m.key in paper for m in moves], bool)
    kept = keeps.sum(axis=1)
    jaccard = _rounded_jaccard((keeps & theirs).sum(axis=1), (keeps | theirs).sum(axis=1))
    best = int(np.lexsort((np.arange(len(combos)), kept, jaccard))[-1])  # as agreement() rounds, then most kept
    committed = _mask_agreement(moves, _keeps(moves, verdicts, [base])[0], paper)
    rank = 1 + int(np.sum(jaccard > committed["jaccard"]))
    names = list(GRID)
    profile = {n: [float(jaccard[[c[n] == value for c in combos]].max()) for value in GRID[n]] for n in names}
    return {"grid": {n: list(GRID[n]) for n in names}, "combinations": len(combos), "best": combos[best],
            "best_agreement": _mask_agreement(moves, keeps[best], paper),
            "committed": {n: getattr(base, n) for n in names},
            "committed_rank": rank, "committed_agreement": committed, "profile": profile}  # fmt: skip


def _rounded_jaccard(both: np.ndarray, union: np.ndarray) -> np.ndarray:
    """``both / union`` rounded to 4 places as :func:`agreement` rounds it (Python's round, not numpy's), so that
    the grid's ranking and the agreement it reports never disagree. Few distinct ratios occur (counts of moves), so
    each is rounded once."""
    ratios, where = np.unique(both / np.maximum(union, 1), return_inverse=True)
    return np.array([round(float(r), 4) for r in ratios])[where].reshape(np.shape(both))


def _best_rows(both: np.ndarray, union: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """For each column (a held-out configuration), the row (a combination) with the highest Jaccard ``both /
    union``, among equals the one keeping the most moves, then the last: :func:`fit`'s order."""
    jaccard = _rounded_jaccard(both, union)
    order = np.arange(both.shape[0])[:, None] * np.ones((1, both.shape[1]), int)
    key = np.lexsort((order, kept, jaccard), axis=0)
    return key[-1]


def _left_out(counts: np.ndarray) -> np.ndarray:
    """Per-configuration counts (combinations x configurations) summed over every configuration but each one."""
    return counts.sum(axis=1, keepdims=True) - counts


def cross_validate(moves: Sequence[Move], verdicts: list[list[StateVerdict]], paper: set[Key],
                   base: Criteria = CALIBRATIONS["paper"]) -> dict:  # fmt: skip
    """Leave-one-configuration-out agreement of the grid search: for each train configuration, :func:`fit` on the
    others picks the criteria that judge it, and the held-out verdicts of all configurations are pooled into one
    agreement. It says whether a grid generalises to configurations it did not see, the question the kept-back dev
    and test parts will answer. Three grids, each within the one after it: :data:`GRID` with one stack limit for every
    configuration (``stacked_limit_top`` None) and no support check (``support_margin`` None); with a limit for each
    height convention, still without the support check; and the whole of it. ``top_convention`` counts the
    configurations whose heights are block tops."""
    combos, keeps = _grid_keeps(moves, verdicts, base)
    theirs = np.array([m.key in paper for m in moves], bool)
    configs = sorted({m.config for m in moves})
    member = np.array([[m.config == c for c in configs] for m in moves], float).reshape(len(moves), len(configs))
    both = (keeps & theirs).astype(float) @ member
    union = (keeps | theirs).astype(float) @ member
    kept = keeps.astype(float) @ member
    out = {"configurations": len(configs),
           "top_convention": sum(bool(verdicts[c] and verdicts[c][0].top_convention) for c in configs)}
    grids = {"one_stack_limit": lambda c: c["stacked_limit_top"] is None and c["support_margin"] is None,
             "stack_limit_by_convention": lambda c: c["support_margin"] is None,
             "with_support_margin": lambda c: True}  # fmt: skip
    for label, member_of in grids.items():
        rows = np.array([i for i, c in enumerate(combos) if member_of(c)], int)
        chosen = rows[_best_rows(*(_left_out(a[rows]) for a in (both, union, kept)))]
        held = np.array([keeps[chosen[configs.index(m.config)], j] for j, m in enumerate(moves)], bool)
        out[label] = {"combinations": len(rows), "agreement": _mask_agreement(moves, held, paper),
                      "distinct_picks": len(set(chosen.tolist()))}  # fmt: skip
    return out


def _kept_removed(judged: Sequence[MoveVerdict], paper: set[Key], name: str, edges: Sequence[float]) -> dict:
    """The figure ``name`` of each move (the worse of its two states', :data:`FEATURES`), binned by ``edges``, for
    the moves the authors kept and those they removed."""
    values: dict[bool, list[float]] = {True: [], False: []}
    worse = min if name in LOWER_IS_WORSE else max
    for v in judged:
        values[v.move.key in paper].append(worse(getattr(v.before, name), getattr(v.after, name)))
    bins = np.asarray(edges, float)
    return {key: np.histogram(np.clip(np.asarray(values[group], float), bins[0], bins[-1]), bins=bins)[0]
            .astype(int).tolist() for group, key in ((True, "paper_kept"), (False, "paper_removed"))}  # fmt: skip


def feature_histograms(judged: Sequence[MoveVerdict], paper: set[Key]) -> dict:
    """Each figure of :data:`FEATURES` for the moves the authors kept and those they removed: counts per bin (a move's
    figure is the worse of its two states'). Binned counts only: no move is named."""
    return {name: {"label": label, "edges": list(edges), **_kept_removed(judged, paper, name, edges)}
            for name, (label, edges) in FEATURES.items()}  # fmt: skip


def stacked_by_convention(judged: Sequence[MoveVerdict], paper: set[Key]) -> dict:
    """The stacked count of :data:`FEATURES`, kept against removed by the authors, apart for the configurations whose
    heights are block tops and those whose heights are centres (:func:`lgm_lite.bisk.port.ground_level`): where
    each convention's cuts fall, the finding behind ``paper-convention``."""
    label, edges = FEATURES["stacked"]
    groups = {"tops": [v for v in judged if v.before.top_convention],
              "centres": [v for v in judged if not v.before.top_convention]}
    return {"label": label, "edges": list(edges),
            **{name: _kept_removed(moves, paper, "stacked", edges) for name, moves in groups.items()}}  # fmt: skip


def _kept_flags(moves: Sequence[Move], kept: set[Key]) -> dict[int, list[bool]]:
    """Per configuration, whether each of its moves is kept, in the moves' order along the configuration."""
    flags: dict[int, list[bool]] = {}
    for m in sorted(moves, key=lambda m: (m.config, m.start, m.finish)):
        flags.setdefault(m.config, []).append(m.key in kept)
    return flags


def kept_runs(moves: Sequence[Move], kept: set[Key]) -> dict[str, int]:
    """How the kept moves of each configuration lie along its sequence of moves (App. C.2's "once dropped").

    A configuration's kept moves form a *prefix* when they are its first moves in order, with nothing kept after
    the first one dropped: what a replay of the annotated sequence that stops at the first failing state gives.
    Returns the number of configurations and of those whose kept moves are a prefix (none kept counts as one).
    """
    flags = _kept_flags(moves, kept)
    return {"configurations": len(flags), "prefix": sum(f == sorted(f, reverse=True) for f in flags.values())}


def prefix_cuts(moves: Sequence[Move], ours: set[Key], theirs: set[Key]) -> dict[str, int]:
    """Where two filters' prefixes end, configuration by configuration: how many keep the same number of moves,
    and how many keep more or fewer here than the authors (a count of kept moves per configuration)."""
    here, there = _kept_flags(moves, ours), _kept_flags(moves, theirs)
    pairs = [(sum(here[c]), sum(there[c])) for c in here]
    return {"same": sum(a == b for a, b in pairs), "more_here": sum(a > b for a, b in pairs),
            "fewer_here": sum(a < b for a, b in pairs)}  # fmt: skip


STACK_LIMITS = (*range(0, 21), None)
"""The stack limits :func:`stack_limit_ceiling` tries for each configuration (None: no limit)."""


def stack_limit_ceiling(moves: Sequence[Move], verdicts: list[list[StateVerdict]], paper: set[Key],
                        base: Criteria = CALIBRATIONS["paper"]) -> dict:  # fmt: skip
    """An upper bound, not a filter: ``base`` with the stack limit chosen *per configuration* from the authors'
    labels (the limit whose kept moves differ least from theirs; ties to the loosest). It measures how much of the
    disagreement lies in where each configuration's run of kept moves ends. Returns its agreement and how many
    configurations got each limit."""
    keeps = _keeps(moves, verdicts, (replace(base, stacked_limit=limit, stacked_limit_top=None)
                                     for limit in STACK_LIMITS))  # fmt: skip
    by_config: dict[int, list[int]] = {}
    for i, m in enumerate(moves):
        by_config.setdefault(m.config, []).append(i)
    kept: set[Key] = set()
    chosen: dict[str, int] = {}
    for own in by_config.values():
        theirs = {moves[j].key for j in own if moves[j].key in paper}
        options = []
        for i, keep in enumerate(keeps):
            keys = {moves[j].key for j in own if keep[j]}
            options.append((len(keys & theirs) - len(keys ^ theirs), i, keys))
        _, i, keys = max(options, key=lambda o: (o[0], o[1]))
        kept |= keys
        label = "off" if STACK_LIMITS[i] is None else str(STACK_LIMITS[i])
        chosen[label] = chosen.get(label, 0) + 1
    order = sorted(chosen, key=lambda k: (k == "off", int(k) if k != "off" else 0))
    return {"agreement": agreement(kept, paper, [m.key for m in moves]), "limits": {k: chosen[k] for k in order}}


def calibration_report(filtered, paper: set[Key]) -> dict:
    """Agreement, disagreements and feature histograms of one split's filter (a
    :class:`~lgm_lite.bisk.feasibility.SplitFilter`) against the authors' subset, restricted to its configurations."""
    from lgm_lite.bisk.feasibility import criteria

    rules = criteria(filtered.calibration)
    names = {c.filename for c in filtered.configs}
    theirs = {k for k in paper if k[0] in names}
    moves = [v.move for v in filtered.judged]
    usable = [m.key for m in moves]
    ours = {m.key for m in filtered.kept}
    return {
        "calibration": rules.name,
        "split": filtered.split,
        "configurations": len(filtered.configs),
        "agreement": agreement((m.key for m in filtered.kept), theirs, usable),
        "disagreements": disagreements(filtered.judged, theirs, rules),
        "features": feature_histograms(filtered.judged, theirs),
        "stacked_by_convention": stacked_by_convention(filtered.judged, theirs),
        "configurations_with_a_final_move_kept_by_the_authors": sum(
            any((c.filename, s, len(c.states) - 1) in theirs for s in range(len(c.states) - 1))
            for c in filtered.configs),
        "kept_runs": {"here": kept_runs(moves, ours), "authors": kept_runs(moves, theirs),
                      "cuts": prefix_cuts(moves, ours, theirs)},  # fmt: skip
    }


def live_agreement(filtered, directory: str | os.PathLike | None = None) -> str:
    """One line for notebook 07: ``filtered`` (a train :class:`~lgm_lite.bisk.feasibility.SplitFilter`, often a few
    configurations) against the authors' subset, or why that comparison is skipped (no file, or not train)."""
    if filtered.split != "train":
        return f"skipped: the authors' subset is here for train only, not {filtered.split}"
    try:
        paper = read_paper_subset(directory)
    except BiskError as exc:
        return f"skipped: {exc}"
    a = calibration_report(filtered, paper)["agreement"]
    return (f"{filtered.calibration} on the first {len(filtered.configs)} train configurations: precision "
            f"{a['precision']:.3f}, recall {a['recall']:.3f}, Jaccard {a['jaccard']:.3f} ({a['kept']} kept here, "
            f"{a['paper_kept']} by the authors, {a['both_kept']} by both, of {a['usable']})")


__all__ = [
    "FEATURES",
    "GRID",
    "PAPER_SUBSET_FILE",
    "SUBSETS",
    "agreement",
    "calibration_report",
    "cross_validate",
    "kept_runs",
    "prefix_cuts",
    "stacked_by_convention",
    "disagreements",
    "feature_histograms",
    "fit",
    "live_agreement",
    "paper_subset_path",
    "paper_train_moves",
    "read_paper_subset",
    "rejudge",
    "stack_limit_ceiling",
    "STACK_LIMITS",
]
