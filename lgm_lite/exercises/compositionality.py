"""Checkers for the exercises of notebook 06 (compositionality, §4.3, Table 3).

* 6.1 :func:`unseen_pairs`: the order-invariant colour pairs of a fold's test split that its train split never
  names, against the library's folds (:func:`lgm_lite.commands.splits.compositional_folds` holds out exactly
  those pairs; :func:`lgm_lite.commands.templates.pair_key` names them).
* 6.2 :func:`fold_gap`: whether unseen and random differ beyond the fold-to-fold spread, against
  :func:`lgm_lite.masker.fold_plots.fold_gap`, on the shipped Table 3 and on seeded made-up folds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from lgm_lite.exercises import close, verdict


# -- 6.1 ----------------------------------------------------------------------------------------------------
def library_unseen_pairs(train_commands: Iterable[str], test_commands: Iterable[str], task: str) -> set[str]:
    """The library's answer: ``pair_key`` of each test command's colours, less those of the train commands."""
    from lgm_lite.commands.templates import pair_key, parse_command

    def keys(commands: Iterable[str]) -> set[str]:
        return {pair_key(*parse_command(task, str(c))) for c in commands}

    return keys(test_commands) - keys(train_commands)


def _ordered_pairs(train_commands: Iterable[str], test_commands: Iterable[str], task: str) -> set[str]:
    """A likely slip: pairs kept in the order the command names them."""
    from lgm_lite.commands.templates import parse_command

    def keys(commands: Iterable[str]) -> set[str]:
        return {"+".join(parse_command(task, str(c))) for c in commands}

    return keys(test_commands) - keys(train_commands)


def _as_keys(answer: Iterable) -> set[str]:
    out = set()
    for item in answer:
        out.add(item if isinstance(item, str) else "+".join(str(v) for v in item))
    return out


def _fold_commands(folder: Path, names: Iterable[str]) -> dict[str, list[str]]:
    """The base commands of each fold split in ``names``: the main splits are read once, and each fold split
    (a file of references to their examples) is resolved against them, as ``load_split`` does one at a time."""
    from lgm_lite.commands.dataset import split_path
    from lgm_lite.commands.splits import MAIN_SPLITS
    from lgm_lite.commands.storage import read_split

    command_of = {}
    for split in MAIN_SPLITS:
        arrays = read_split(split_path(folder, split))[0]
        command_of.update({int(u): str(c) for u, c in zip(arrays["uid"], arrays["command"])})
    return {name: [command_of[int(u)] for u in read_split(split_path(folder, name))[0]["uid"]] for name in names}


def _try_unseen_pairs(answer: Callable, folder: str | Path) -> tuple[bool, str]:
    from lgm_lite.commands.dataset import split_path
    from lgm_lite.commands.splits import NUM_FOLDS
    from lgm_lite.commands.storage import read_split
    from lgm_lite.commands.templates import make_command

    folder = Path(folder)
    task = read_split(split_path(folder, "test"))[1]["task"]  # the small test split: its metadata
    folds = {str(k): read_split(split_path(folder, f"unseen{k}_test"))[1] for k in range(NUM_FOLDS)}
    # a made-up fold first (an open answer stops here, before the dataset is read):
    # "a on b" in train and "b on a" in test is one pair, seen
    train = [make_command(task, "red", "blue"), make_command(task, "green", "red")]
    test = [make_command(task, "blue", "red"), make_command(task, "green", "yellow")]
    cases = [("a made-up fold (train: red on blue; test: blue on red, green on yellow)", train, test)]
    names = [f"{d}{k}_{p}" for k in folds for d in ("unseen", "random") for p in ("train", "test")]
    commands: dict[str, list[str]] = {}
    for what, train, test in cases:
        got = _as_keys(answer(list(train), list(test), task))
        want = library_unseen_pairs(train, test, task)
        if got != want:
            extra, lacking = sorted(got - want), sorted(want - got)
            hint = ""
            if got == _ordered_pairs(train, test, task):
                hint = "; a pair has no order: 'blue on red' names the pair 'red+blue' (use pair_key)"
            elif extra and not lacking:
                hint = "; those pairs are named in the train split too"
            return False, (f"for {what} you found {sorted(got)[:8]}; the library finds {sorted(want)[:8]} "
                           f"(you add {extra[:4]}, you miss {lacking[:4]}){hint}")  # fmt: skip
        if not commands:  # the made-up fold passed: now every fold of the dataset
            commands = _fold_commands(folder, names)
            for index in folds:
                for design in ("unseen", "random"):
                    cases.append((f"fold {index}'s {design} split", commands[f"{design}{index}_train"],
                                  commands[f"{design}{index}_test"]))  # fmt: skip
    for index, fold in folds.items():  # the library's folds hold out exactly these pairs
        found = library_unseen_pairs(commands[f"unseen{index}_train"], commands[f"unseen{index}_test"], task)
        if found != set(fold["heldout_pairs"]):
            return False, f"fold {index}'s files disagree with its held-out pairs; rebuild the dataset"
    sizes = [len(library_unseen_pairs(commands[f"random{k}_train"], commands[f"random{k}_test"], task))
             for k in folds]  # fmt: skip
    return True, (f"each unseen fold's test pairs are all new (they are its held-out pairs); the random controls "
                  f"leave {sizes} pairs unseen, as a random split should leave few or none.")  # fmt: skip


def unseen_pairs(answer: Callable, folder: str | Path) -> bool:
    """Exercise 6.1: ``answer(train_commands, test_commands, task)`` returns the colour pairs (``"red+blue"``) of
    the test commands that no train command names, for every fold of the dataset at ``folder``."""
    return verdict("6.1", lambda: _try_unseen_pairs(answer, folder))


# -- 6.2 ----------------------------------------------------------------------------------------------------
def _gap_cases(seed: int = 62) -> list[tuple[str, list[float], list[float]]]:
    from lgm_lite.provenance import RESULTS_DIR, read_results

    cases = []
    path = RESULTS_DIR / "masker_table3.json"
    if path.is_file():
        cells = {(c["task"], c["design"]): c for c in read_results(path)["metrics"]["cells"]}
        for task in ("stacks", "rows"):
            if (task, "unseen") in cells and (task, "random") in cells:
                cases.append((f"the shipped {task} folds", cells[(task, "unseen")]["block_accuracy_per_fold"],
                              cells[(task, "random")]["block_accuracy_per_fold"]))  # fmt: skip
    rng = np.random.default_rng(seed)
    random = rng.uniform(0.7, 0.95, 4)
    cases.append(("made-up folds where unseen trails by 8-12 points in every fold",
                  (random - rng.uniform(0.08, 0.12, 4)).tolist(), random.tolist()))  # fmt: skip
    random = rng.uniform(0.6, 0.9, 5)
    cases.append(("five made-up folds with gaps of both signs", (random + rng.normal(0, 0.1, 5)).tolist(),
                  random.tolist()))  # fmt: skip
    return cases


def _try_fold_gap(answer: Callable) -> tuple[bool, str]:
    from lgm_lite.masker.fold_plots import fold_gap as library_fold_gap

    for what, unseen, random in _gap_cases():
        got = answer(list(unseen), list(random))
        if not isinstance(got, tuple | list) or len(got) != 3:
            return False, f"for {what} you returned {got!r}; expected a tuple (mean gap, its standard error, beyond)"
        mean, se, beyond = got
        want = library_fold_gap(unseen, random)
        if not close(mean, want["mean"], 1e-6):
            return False, (f"for {what} your mean gap is {float(mean):.4f}; the mean of unseen_k - random_k is "
                           f"{want['mean']:.4f}")  # fmt: skip
        if not close(se, want["se"], 1e-6):
            d = np.asarray(unseen) - np.asarray(random)
            hint = ""
            if close(se, float(np.std(d)) / np.sqrt(len(d)), 1e-6):
                hint = ": use the sample standard deviation (divide by K - 1, ddof=1)"
            elif close(se, float(np.std(d, ddof=1)), 1e-6):
                hint = ": that is the standard deviation; the standard error divides it by sqrt(K)"
            return False, f"for {what} your standard error is {float(se):.4f}; expected {want['se']:.4f}{hint}"
        if bool(beyond) != want["beyond"]:
            return False, (f"for {what} you say beyond={bool(beyond)}; |mean| = {abs(want['mean']):.4f} and "
                           f"2 SE = {2 * want['se']:.4f}")  # fmt: skip
    return True, "your rule matches the library's: a mean per-fold gap beyond 2 standard errors of the folds' spread."


def fold_gap(answer: Callable) -> bool:
    """Exercise 6.2: ``answer(unseen, random)`` (per-fold block accuracies) returns ``(mean gap, SE, beyond)``."""
    return verdict("6.2", lambda: _try_fold_gap(answer))
