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
def data(oracle_commands):
    return oracle_commands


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
    assert "'0' is out of range; expected a share of the pairs in (0, 1]" in capsys.readouterr().err


def efficiency(data, out, results, *extra) -> int:
    return main(["masker", "efficiency", "--data", str(data), "--steps", "1", "--seeds", "0", "--jobs", "1",
                 "--out", str(out), "--results", str(results), "--json", "--no-progress", *extra])  # fmt: skip


def test_extend_reuses_finished_runs_of_the_same_config_and_runs_the_rest(data, tmp_path, capsys):
    first = tmp_path / "first.json"
    assert efficiency(data, tmp_path / "a", first, "--fractions", "0.25") == 0
    both = tmp_path / "both.json"
    assert efficiency(data, tmp_path / "b", both, "--fractions", "0.25", "1", "--extend", str(first)) == 0
    old, new = json.loads(first.read_text()), json.loads(both.read_text())
    kept = {r["name"]: r for r in old["metrics"]["runs"]}
    runs = {r["name"]: r for r in new["metrics"]["runs"]}
    assert all(runs[name] == result for name, result in kept.items())  # taken over as they were
    assert sorted(p.stem for p in (tmp_path / "b").glob("*.json")) == sorted(set(runs) - set(kept))  # only the rest ran
    assert new["metrics"]["extends"] == [{"command": old["command"], "git_commit": old["git_commit"],
                                          "created": old["created"], "wall_seconds": old["wall_seconds"],
                                          "runs": list(kept)}]  # fmt: skip
    assert "reusing 2 of 4 runs from 1 earlier record(s)" in capsys.readouterr().err
    from lgm_lite.tables import masker_efficiency

    rendered = tmp_path / "rendered"
    rendered.mkdir()
    (rendered / "masker_efficiency.json").write_text(both.read_text())
    page = masker_efficiency(rendered)
    assert "from the runs of 1 earlier records (`--extend`)" in page
    assert f"  * 2 runs: `{old['command']}`" in page and "  * 2 runs trained by the assembling command itself" in page


def test_extend_reruns_a_run_whose_config_differs(data, tmp_path, capsys):
    first = tmp_path / "first.json"
    assert efficiency(data, tmp_path / "a", first, "--fractions", "0.25") == 0
    again = tmp_path / "again.json"
    assert main(["masker", "efficiency", "--data", str(data), "--steps", "2", "--seeds", "0", "--jobs", "1",
                 "--fractions", "0.25", "--out", str(tmp_path / "b"), "--results", str(again), "--json",
                 "--no-progress", "--extend", str(first)]) == 0  # fmt: skip
    record = json.loads(again.read_text())
    assert "extends" not in record["metrics"] and all(r["config"]["max_steps"] == 2 for r in record["metrics"]["runs"])
    assert "reusing 0 of 2 runs" in capsys.readouterr().err


def test_extend_refuses_a_file_that_holds_no_table_runs(data, tmp_path, capsys):
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"metrics": [1, 2], "command": "x", "seed": 0, "git_commit": "x", "wall_seconds": 1,
                                 "machine": "x", "created": "x"}))  # fmt: skip
    assert efficiency(data, tmp_path / "a", tmp_path / "r.json", "--fractions", "1", "--extend", str(other)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: results file {other} holds no table runs; expected one that `masker efficiency` wrote"]
    assert not (tmp_path / "r.json").exists()


def test_an_out_folder_holding_the_runs_is_refused_before_any_run_unless_force(data, tmp_path, capsys):
    out = tmp_path / "a"
    assert efficiency(data, out, tmp_path / "first.json", "--fractions", "0.25") == 0
    capsys.readouterr()
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert efficiency(data, out, tmp_path / "again.json", "--fractions", "0.25") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already holds" in err[0] and "--force" in err[0], err
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before  # no run replaced, none started
    assert not (tmp_path / "again.json").exists()
    assert efficiency(data, out, tmp_path / "again.json", "--fractions", "0.25", "--force") == 0
