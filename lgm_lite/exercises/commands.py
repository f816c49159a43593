"""Checkers for the exercises of notebook 03 (template commands and the mask dataset, §4.1, §4.3).

* 3.1 :func:`templates`: the two template commands of §4.1, against
  :func:`lgm_lite.commands.templates.make_command` (and read back by its parser), for every task and
  seeded colour pairs;
* 3.2 :func:`colour_counts`: how many pairs of a split name each colour, against
  :func:`lgm_lite.commands.plots.colour_roles`, on the split and on seeded subsets of it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lgm_lite.commands.plots import colour_roles
from lgm_lite.commands.templates import TASKS, make_command, parse_command
from lgm_lite.exercises import verdict
from lgm_lite.world.colors import COLOR_NAMES


# -- 3.1 ----------------------------------------------------------------------------------------------------
def _colour_pairs(seed: int = 31, count: int = 6) -> list[tuple[str, str]]:
    """``count`` ordered pairs of distinct colours, seeded, plus red/blue for a readable first case."""
    rng = np.random.default_rng(seed)
    pairs = [("red", "blue")]
    while len(pairs) < count:
        a, b = (str(c) for c in rng.choice(COLOR_NAMES, size=2, replace=False))
        pairs.append((a, b))
    return pairs


def _try_templates(answer: Callable[[str, str, str], str]) -> tuple[bool, str]:
    for task in TASKS:
        for a, b in _colour_pairs():
            got = answer(task, a, b)
            want = make_command(task, a, b)
            if not isinstance(got, str):
                return False, f"for task {task!r} you returned a {type(got).__name__}; expected a string command"
            if got == want:
                continue
            if got == make_command(task, b, a):
                return False, (f"for {task} with a={a}, b={b} you wrote {got!r}: a and b are swapped. a is the block "
                               "moved (grasped), b the block it goes on (stacks) or next to (rows)")  # fmt: skip
            if got.strip().lower() == want:
                return False, f"for {task} you wrote {got!r}; the template is lower case with no extra spaces: {want!r}"
            other = [t for t in TASKS if t != task][0]
            if got == make_command(other, a, b):
                return False, f"for task {task!r} you wrote the {other} template {got!r}; expected {want!r}"
            return False, f"for {task} with a={a}, b={b} you wrote {got!r}; the template gives {want!r}"
        parse_command(task, answer(task, "green", "purple"))  # the library's parser reads it back
    return True, ("both templates match lgm_lite/commands/templates.py, and its parser reads your commands back "
                  f"to their colours: {make_command('stacks', 'red', 'blue')!r}, "
                  f"{make_command('rows', 'red', 'blue')!r}.")  # fmt: skip


def templates(answer: Callable[[str, str, str], str]) -> bool:
    """Exercise 3.1: ``answer(task, a, b)`` writes §4.1's command for ``task`` (``stacks`` or ``rows``)."""
    return verdict("3.1", lambda: _try_templates(answer))


# -- 3.2 ----------------------------------------------------------------------------------------------------
def _try_colour_counts(answer: Callable, dataset) -> tuple[bool, str]:
    whole = {c: r["pairs"] for c, r in colour_roles(dataset).items()}
    cases = [("the whole split", dataset)]
    for seed in (1, 2):
        part = dataset.subset(0.5, seed)
        cases.append((f"a seeded half of it ({part.base_size} pairs, seed {seed})", part))
    for what, data in cases:
        roles = colour_roles(data)
        want = {c: roles[c]["pairs"] for c in COLOR_NAMES}
        got = answer(data)
        if not isinstance(got, dict):
            return False, f"for {what} you returned a {type(got).__name__}; expected a dict colour -> count"
        got = {str(k): int(v) for k, v in got.items() if int(v) != 0}
        want_nonzero = {c: n for c, n in want.items() if n}
        if got == want_nonzero:
            continue
        if got == {c: roles[c]["grasped"] for c in COLOR_NAMES if roles[c]["grasped"]}:
            return False, (f"for {what} you counted only the first colour of each command (a, the block moved); "
                           "each pair names two colours, a and b: count both")  # fmt: skip
        if got == {c: roles[c]["scenes"] for c in COLOR_NAMES if roles[c]["scenes"]}:
            return False, (f"for {what} you counted the pairs whose scene holds the colour; expected the pairs whose "
                           "command names it")  # fmt: skip
        total, expected = sum(got.values()), sum(want.values())
        if expected and total == expected * data.per_example:
            return False, (f"for {what} your counts add up to {total}, {data.per_example} times too many: you counted "
                           "every augmented sample (flips x noise copies); count each recorded pair once "
                           f"(dataset.base_size = {data.base_size})")  # fmt: skip
        wrong = next(c for c in COLOR_NAMES if got.get(c, 0) != want[c])
        return False, (f"for {what} you counted {got.get(wrong, 0)} pairs naming {wrong}; the split has {want[wrong]} "
                       f"({roles[wrong]['grasped']} as a, {roles[wrong]['target']} as b)")  # fmt: skip
    top, low = max(whole, key=whole.get), min(whole, key=whole.get)
    return True, (f"your counts match on the split and on two halves of it; in the split {top} is named in "
                  f"{whole[top]} pairs and {low} in {whole[low]}.")  # fmt: skip


def colour_counts(answer: Callable, dataset) -> bool:
    """Exercise 3.2: ``answer(dataset)`` counts, per colour, the recorded pairs of ``dataset`` whose command
    names it (as a or b), as :func:`lgm_lite.commands.plots.colour_roles` does."""
    return verdict("3.2", lambda: _try_colour_counts(answer, dataset))
