"""The checkers of notebook 03's exercises: a right answer passes, plausible wrong ones fail, an open one fails."""

from __future__ import annotations

from collections import Counter

import pytest

from lgm_lite.commands.templates import TEMPLATES, parse_command
from lgm_lite.exercises import commands as check


def open_answer(*args):
    raise NotImplementedError


@pytest.fixture(scope="module")
def stacks():
    from lgm_lite.commands.build import QUICK_PAIRS, ensure_dataset
    from lgm_lite.commands.dataset import load_split

    folder = ensure_dataset("stacks", pairs=QUICK_PAIRS["stacks"], source="oracle", progress=False)
    return load_split(folder, "train")


# -- 3.1 templates ----------------------------------------------------------------------------------------------
def right_command(task, a, b):
    if task == "stacks":
        return f"stack the {a} block on the {b} block"
    return f"move the {a} block next to the {b} block"


def swapped_command(task, a, b):
    return right_command(task, b, a)


def one_template(task, a, b):
    return right_command("stacks", a, b)


def test_templates_right(capsys):
    assert check.templates(right_command)
    assert "✓" in capsys.readouterr().out
    assert check.templates(lambda task, a, b: TEMPLATES[task].format(a=a, b=b))


def test_templates_swapped_is_caught(capsys):
    assert not check.templates(swapped_command)
    assert "swapped" in capsys.readouterr().out


def test_templates_one_template_for_both_is_caught(capsys):
    assert not check.templates(one_template)
    assert "stacks template" in capsys.readouterr().out


def test_templates_open(capsys):
    assert not check.templates(open_answer)
    assert "not answered yet" in capsys.readouterr().out


# -- 3.2 colour counts --------------------------------------------------------------------------------------------
def right_counts(dataset):
    counts = Counter()
    for command in dataset.examples["command"]:
        counts.update(parse_command(dataset.task, str(command)))
    return dict(counts)


def first_colour_only(dataset):
    return dict(Counter(parse_command(dataset.task, str(c))[0] for c in dataset.examples["command"]))


def every_sample(dataset):
    counts = Counter()
    for i in range(len(dataset)):
        counts.update(parse_command(dataset.task, dataset[i]["command"]))
    return dict(counts)


def test_colour_roles_agree_with_dataset_stats(stacks):
    from lgm_lite.commands.build import _pair_histograms
    from lgm_lite.commands.plots import colour_roles

    ordered, unordered = _pair_histograms(stacks.examples)
    roles = colour_roles(stacks)
    for colour, r in roles.items():
        assert r["grasped"] == sum(n for k, n in ordered.items() if k.split(">")[0] == colour)
        assert r["target"] == sum(n for k, n in ordered.items() if k.split(">")[1] == colour)
        assert r["pairs"] == sum(n for k, n in unordered.items() if colour in k.split("+"))
    assert sum(r["pairs"] for r in roles.values()) == 2 * stacks.base_size
    assert sum(r["uniform"] for r in roles.values()) == pytest.approx(2 * stacks.base_size)


def test_colour_counts_right(capsys, stacks):
    assert check.colour_counts(right_counts, stacks)
    assert "✓" in capsys.readouterr().out


def test_colour_counts_first_colour_only_is_caught(capsys, stacks):
    assert not check.colour_counts(first_colour_only, stacks)
    assert "count both" in capsys.readouterr().out


def test_colour_counts_every_augmented_sample_is_caught(capsys, stacks):
    assert not check.colour_counts(every_sample, stacks)
    assert "augmented" in capsys.readouterr().out


def test_colour_counts_open(capsys, stacks):
    assert not check.colour_counts(open_answer, stacks)
    assert "not answered yet" in capsys.readouterr().out
