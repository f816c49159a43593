"""The data-efficiency curve (``masker efficiency``): seeded, nested shares of the training pairs, each kept pair
augmented exactly as in the whole split, and the per-share means and spreads over seeds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lgm_lite.cli import main
from lgm_lite.commands.dataset import load_split
from lgm_lite.masker.experiments import efficiency_cells, efficiency_runs


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    from lgm_lite.commands.build import build_dataset

    root = tmp_path_factory.mktemp("commands")
    for task in ("rows", "stacks"):
        build_dataset(task, root / task, seed=0, pairs=16, source="oracle", progress=False)
    return root


def test_a_share_keeps_whole_examples_with_all_their_augmentation(data):
    full = load_split(data / "stacks", "train")
    part = full.subset(0.5, seed=3)
    assert part.base_size == math.ceil(0.5 * full.base_size) and part.per_example == full.per_example
    uid = int(part.examples["uid"][0])
    row = int(np.flatnonzero(full.examples["uid"] == uid)[0])
    for copy in range(full.copies):  # the same noise copy of the same example, whichever split it is read from
        assert np.array_equal(part.inputs(0, full.variants[-1], copy), full.inputs(row, full.variants[-1], copy))


def test_smaller_shares_are_subsets_of_larger_ones_for_one_seed(data):
    full = load_split(data / "rows", "train")
    uids = {f: set(full.subset(f, seed=1).examples["uid"].tolist()) for f in (0.05, 0.25, 0.5, 1.0)}
    assert uids[0.05] <= uids[0.25] <= uids[0.5] <= uids[1.0] == set(full.examples["uid"].tolist())
    assert len(uids[0.05]) >= 1
    assert uids[0.5] != set(full.subset(0.5, seed=2).examples["uid"].tolist())  # another seed, other pairs


@pytest.mark.parametrize("fraction", [0.0, -0.1, 1.5])
def test_a_share_out_of_range_is_refused(data, fraction):
    with pytest.raises(ValueError, match=f"training fraction {fraction!r} is out of range"):
        load_split(data / "rows", "train").subset(fraction, seed=0)


def test_the_runs_cover_every_model_share_and_seed():
    runs = efficiency_runs(steps=5, minutes=1.0, fractions=(0.1, 1.0), seeds=(0, 1))
    assert len(runs) == 8 and len({r.name for r in runs}) == 8
    assert {(r.model, r.config.train_fraction, r.config.seed) for r in runs} == {
        (m, f, s) for m in ("unet", "transformer") for f in (0.1, 1.0) for s in (0, 1)}
    assert all(r.tasks == ["rows", "stacks"] and r.config.max_steps == 5 for r in runs)


def test_cells_give_the_mean_and_spread_over_seeds():
    def result(model, fraction, seed, acc, ies):
        return {"model": model, "config": {"train_fraction": fraction, "seed": seed},
                "train_pairs": {"rows": 2, "stacks": 3},
                "test": {t: {"block_accuracy": acc, "ies": ies} for t in ("rows", "stacks")}}  # fmt: skip

    results = [result("unet", 0.5, 0, 0.4, 2.0), result("unet", 0.5, 1, 0.6, 1.0),
               result("transformer", 0.5, 0, 0.9, 0.5), result("transformer", 0.5, 1, 0.9, 0.7)]  # fmt: skip
    cells = {(c["model"], c["test"]): c for c in efficiency_cells(results)}
    unet = cells["unet", "rows"]
    assert unet["block_accuracy"] == pytest.approx(0.5) and unet["block_accuracy_std"] == pytest.approx(0.1)
    assert unet["ies"] == pytest.approx(1.5) and unet["seeds"] == [0, 1] and unet["pairs"] == {"rows": 2, "stacks": 3}
    assert cells["transformer", "stacks"]["ies_per_seed"] == [0.5, 0.7]


def test_masker_efficiency_writes_a_results_file(data, tmp_path, capsys):
    results = tmp_path / "eff.json"
    status = main(["masker", "efficiency", "--data", str(data), "--steps", "1", "--fractions", "0.25", "1",
                   "--seeds", "0", "--jobs", "1", "--out", str(tmp_path / "runs"), "--results", str(results),
                   "--json", "--no-progress"])  # fmt: skip
    assert status == 0
    record = json.loads(results.read_text())
    cells = record["metrics"]["cells"]
    assert {(c["model"], c["fraction"], c["test"]) for c in cells} == {
        (m, f, t) for m in ("unet", "transformer") for f in (0.25, 1.0) for t in ("rows", "stacks")}
    pairs = {c["fraction"]: c["pairs"] for c in cells}
    assert all(pairs[0.25][t] < pairs[1.0][t] for t in ("rows", "stacks"))
    assert all(r["config"]["train_fraction"] in (0.25, 1.0) for r in record["metrics"]["runs"])
    capsys.readouterr()


def test_masker_efficiency_refuses_a_share_out_of_range(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["masker", "efficiency", "--fractions", "0"])
    assert exit_info.value.code == 2
    assert "0.0 is out of range; expected a share of the pairs in (0, 1]" in capsys.readouterr().err
