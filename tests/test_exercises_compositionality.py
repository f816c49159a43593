"""The checkers of notebook 06's exercises: a right answer passes, plausible wrong ones fail, an open one fails.

6.1 runs on the small cached oracle build of the quick level (24 stack pairs); 6.2 on the shipped Table 3.
"""

from __future__ import annotations

import numpy as np
import pytest

from lgm_lite.commands.build import QUICK_PAIRS, ensure_dataset
from lgm_lite.commands.templates import pair_key, parse_command
from lgm_lite.exercises import compositionality as check
from lgm_lite.masker import fold_plots


def open_answer(*args):
    raise NotImplementedError


@pytest.fixture(scope="module")
def folder():
    return ensure_dataset("stacks", pairs=QUICK_PAIRS["stacks"], source="oracle", progress=False)


# -- 6.1 ------------------------------------------------------------------------------------------------------
def right_pairs(train, test, task):
    seen = {pair_key(*parse_command(task, c)) for c in train}
    return {pair_key(*parse_command(task, c)) for c in test} - seen


def ordered_pairs(train, test, task):  # "red on blue" and "blue on red" as two pairs
    seen = {"+".join(parse_command(task, c)) for c in train}
    return {"+".join(parse_command(task, c)) for c in test} - seen


def every_test_pair(train, test, task):  # forgets to remove the train pairs
    return {pair_key(*parse_command(task, c)) for c in test}


def test_unseen_pairs_right(folder, capsys):
    assert check.unseen_pairs(right_pairs, folder)
    assert "✓" in capsys.readouterr().out


def test_unseen_pairs_ordered_is_caught(folder, capsys):
    assert not check.unseen_pairs(ordered_pairs, folder)
    assert "no order" in capsys.readouterr().out


def test_unseen_pairs_every_test_pair_is_caught(folder, capsys):
    assert not check.unseen_pairs(every_test_pair, folder)
    assert "✗" in capsys.readouterr().out


def test_unseen_pairs_open(folder, capsys):
    assert not check.unseen_pairs(open_answer, folder)
    assert "not answered yet" in capsys.readouterr().out


# -- 6.2 ------------------------------------------------------------------------------------------------------
def right_gap(unseen, random):
    d = np.asarray(unseen) - np.asarray(random)
    se = d.std(ddof=1) / np.sqrt(len(d))
    return d.mean(), se, abs(d.mean()) > 2 * se


def population_sd(unseen, random):
    d = np.asarray(unseen) - np.asarray(random)
    se = d.std() / np.sqrt(len(d))
    return d.mean(), se, abs(d.mean()) > 2 * se


def any_gap_counts(unseen, random):  # "differ" whenever the means differ at all
    d = np.asarray(unseen) - np.asarray(random)
    return d.mean(), d.std(ddof=1) / np.sqrt(len(d)), bool(d.mean() != 0)


def test_fold_gap_right_and_library_agree(capsys):
    assert check.fold_gap(right_gap)
    library = fold_plots.fold_gap
    assert check.fold_gap(lambda u, r: (lambda g: (g["mean"], g["se"], g["beyond"]))(library(u, r)))
    assert "✓" in capsys.readouterr().out


def test_fold_gap_population_sd_is_caught(capsys):
    assert not check.fold_gap(population_sd)
    assert "ddof=1" in capsys.readouterr().out


def test_fold_gap_any_gap_is_caught(capsys):
    assert not check.fold_gap(any_gap_counts)
    assert "2 SE" in capsys.readouterr().out


def test_fold_gap_open(capsys):
    assert not check.fold_gap(open_answer)
    assert "not answered yet" in capsys.readouterr().out


def test_library_fold_gap_refuses_unequal_folds():
    with pytest.raises(ValueError, match="expected two equal lists"):
        fold_plots.fold_gap([0.9, 0.8], [0.9])


def test_live_reading_against_the_shipped_table():
    from lgm_lite.provenance import RESULTS_DIR, read_results

    table3 = read_results(RESULTS_DIR / "masker_table3.json")
    live = {"unseen": {"block_accuracy": 0.6, "examples": 100, "steps": 100},
            "random": {"block_accuracy": 0.7, "examples": 100, "steps": 100}}  # fmt: skip
    comparison = fold_plots.live_against_shipped(live, table3, "stacks", 0)
    assert comparison["live_gap"] == pytest.approx(-0.1)
    assert comparison["live_se"] == pytest.approx(np.sqrt(0.24 / 100 + 0.21 / 100))
    assert "-10.0 points" in fold_plots.live_reading(comparison)
