"""``masker train|eval|table1|table3`` at tiny sizes, the dataset-folder rules, and the table cells."""

from __future__ import annotations

import json

import pytest

from lgm_lite.cli import main
from lgm_lite.commands.storage import DatasetError
from lgm_lite.masker.experiments import dataset_folders, table1_cells, table3_cells, tasks_of


@pytest.fixture(scope="module")
def data(oracle_commands):
    return oracle_commands


def run(capsys, *argv) -> tuple[int, dict | None, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    lines = out.strip().splitlines()
    return status, (json.loads(lines[-1]) if status == 0 and lines else None), err


def test_dataset_folders_accept_a_parent_or_one_build_and_name_what_is_wrong(data, tmp_path):
    assert dataset_folders(data, tasks_of("both")) == {"rows": data / "rows", "stacks": data / "stacks"}
    assert dataset_folders(data / "rows", ["rows"]) == {"rows": data / "rows"}
    with pytest.raises(DatasetError, match="is a rows dataset; expected a folder holding stacks"):
        dataset_folders(data / "rows", ["stacks"])
    with pytest.raises(DatasetError, match=r"is not a `commands build` folder; expected .*/rows for rows"):
        dataset_folders(tmp_path, ["rows"])
    with pytest.raises(ValueError, match="unknown --train-on 'all'"):
        tasks_of("all")


def test_train_both_then_eval_per_task_and_on_one(data, tmp_path, capsys):
    ckpt = tmp_path / "m"
    status, metrics, _ = run(capsys, "masker", "train", "--model", "transformer", "--train-on", "both",
                             "--data", str(data), "--out", str(ckpt), "--steps", "3", "--threads", "1",
                             "--json", "--no-progress")  # fmt: skip
    assert status == 0 and metrics["steps"] == 3
    status, both, _ = run(capsys, "masker", "eval", "--checkpoint", str(ckpt), "--data", str(data), "--json")
    assert status == 0 and set(both["per_task"]) == {"rows", "stacks"}
    assert both["block_accuracy"] == pytest.approx(
        (both["per_task"]["rows"]["block_accuracy"] + both["per_task"]["stacks"]["block_accuracy"]) / 2
    )
    status, one, _ = run(capsys, "masker", "eval", "--checkpoint", str(ckpt), "--data", str(data / "stacks"), "--json")
    assert status == 0 and one["task"] == "stacks" and one["examples"] == both["per_task"]["stacks"]["examples"]
    status, singular, _ = run(capsys, "masker", "eval", "--checkpoint", str(ckpt), "--data", str(data), "--task",
                              "stack", "--json")  # fmt: skip
    assert status == 0 and singular["task"] == "stacks" and singular["examples"] == one["examples"]
    assert {"block_accuracy", "ies", "ms_per_example"} <= set(one)
    low, high = one["ies_ci95"]
    assert low <= one["ies"] <= high


def test_bad_arguments_get_one_line_errors(data, tmp_path, capsys):
    status, _, err = run(capsys, "masker", "eval", "--checkpoint", str(tmp_path / "missing"), "--data", str(data))
    assert status == 2 and "missing" in err and len(err.strip().splitlines()) == 1
    status, _, err = run(capsys, "masker", "train", "--model", "unet", "--train-on", "stacks",
                         "--data", str(data / "rows"), "--out", str(tmp_path / "x"))  # fmt: skip
    assert status == 2 and "is a rows dataset" in err
    for option, value, message in (("--dropout", "1.5", "'1.5' is out of range; expected a dropout rate in [0, 1)"),
                                   ("--dropout", "lots", "'lots' is not a finite number"),
                                   ("--batch", "0", "0 is too small; expected a whole number >= 1")):  # fmt: skip
        with pytest.raises(SystemExit):
            main(["masker", "train", "--model", "unet", "--train-on", "stacks", "--out", "x", option, value])
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1


def test_train_takes_the_batch_and_dropout_it_is_given(data, tmp_path, capsys):
    status, _, _ = run(capsys, "masker", "train", "--model", "transformer", "--train-on", "stacks", "--data",
                       str(data), "--out", str(tmp_path / "m"), "--steps", "2", "--threads", "1", "--batch", "3",
                       "--dropout", "0", "--json", "--no-progress")  # fmt: skip
    card = json.loads((tmp_path / "m.json").read_text())
    assert status == 0 and card["train_config"]["batch"] == 3 and card["train_config"]["dropout"] == 0.0
    assert card["shape"]["dropout"] == 0.0


def test_table3_runs_every_fold_design_and_writes_fold_means(data, tmp_path, capsys):
    results = tmp_path / "table3.json"
    status, summary, _ = run(capsys, "masker", "table3", "--data", str(data), "--steps", "2", "--folds", "1",
                             "--jobs", "1", "--out", str(tmp_path / "runs"), "--results", str(results),
                             "--json", "--no-progress")  # fmt: skip
    assert status == 0
    record = json.loads(results.read_text())
    assert {"command", "seed", "git_commit", "wall_seconds", "machine", "created"} <= set(record)
    cells = {(c["task"], c["design"]): c for c in record["metrics"]["cells"]}
    assert set(cells) == {(t, d) for t in ("rows", "stacks") for d in ("random", "unseen")}
    assert all(c["folds"] == 1 and len(c["block_accuracy_per_fold"]) == 1 for c in cells.values())
    assert len(record["metrics"]["runs"]) == 4 and summary["cells"] == record["metrics"]["cells"]
    assert record["metrics"]["data"]["rows"]["command"].startswith("python -m lgm_lite commands build --task rows")


def test_one_table_run_at_a_time_trains_with_every_core(tmp_path, monkeypatch):
    from lgm_lite.masker import experiments
    from lgm_lite.provenance import usable_cores

    seen = []

    def fake_execute(run, folders, out_dir):
        seen.append(run.config.threads)
        return {"name": run.name, "seconds": 0.0, "test": {}}

    monkeypatch.setattr(experiments, "execute", fake_execute)
    runs = experiments.table1_runs(steps=1, minutes=1.0)[:2]
    assert {r.config.threads for r in runs} == {1}  # two at a time: one thread each
    experiments.run_table(runs, {}, tmp_path, jobs=1)
    assert seen == [usable_cores()] * 2


def test_table1_cells_follow_the_papers_rows():
    def result(name, tests):
        metrics = {t: {"block_accuracy": acc, "ies": 1.0, "ms_per_example": 2.0} for t, acc in tests.items()}
        return {"name": name, "seconds": 1.0, "test": metrics}

    results = [result("unet_rows", {"rows": 0.1}), result("transformer_rows", {"rows": 0.2}),
               result("unet_stacks", {"stacks": 0.3}), result("transformer_stacks", {"stacks": 0.4}),
               result("unet_both", {"rows": 0.5, "stacks": 0.6}),
               result("transformer_both", {"rows": 0.7, "stacks": 0.8})]  # fmt: skip
    cells = table1_cells(results)
    assert [(c["model"], c["train"], c["test"], c["block_accuracy"]) for c in cells] == [
        ("unet", "rows", "rows", 0.1), ("transformer", "rows", "rows", 0.2),
        ("unet", "both", "rows", 0.5), ("transformer", "both", "rows", 0.7),
        ("unet", "stacks", "stacks", 0.3), ("transformer", "stacks", "stacks", 0.4),
        ("unet", "both", "stacks", 0.6), ("transformer", "both", "stacks", 0.8),
    ]  # fmt: skip
    fold = [{"train_on": ["rows"], "train_split": f"{d}{k}_train", "test": {"rows": {"block_accuracy": a, "ies": i}}}
            for d, k, a, i in (("unseen", 0, 0.5, 1.0), ("unseen", 1, 0.7, 2.0), ("random", 0, 0.9, 0.5))]  # fmt: skip
    means = {c["design"]: c for c in table3_cells(fold)}
    assert means["unseen"]["block_accuracy"] == pytest.approx(0.6) and means["unseen"]["ies"] == pytest.approx(1.5)
    assert means["random"]["folds"] == 1


def test_row_sides_splits_the_rows_ies_that_eval_reports(data, tmp_path, capsys):
    shipped = "data/checkpoints/masker_transformer.safetensors"
    status, whole, _ = run(capsys, "masker", "eval", "--checkpoint", shipped, "--data", str(data), "--task", "rows",
                           "--json")  # fmt: skip
    results = tmp_path / "sides.json"
    status, sides, _ = run(capsys, "masker", "row-sides", "--checkpoint", shipped, "--data", str(data),
                           "--results", str(results), "--json")  # fmt: skip
    assert status == 0 and sides["examples"] == whole["examples"]
    assert sides["ies"] == pytest.approx(whole["ies"])
    counts = sum(c["examples"] for c in sides["contexts"].values())
    assert counts == whole["examples"] and set(sides["policy_sides"]) == {"train", "test"}
    assert sides["row_start"] == "policy" and sides["rule"]["reach_blocks"] > 0.5
    rule = sum(c["rule_ies"] * c["examples"] for c in sides["contexts"].values()) / counts
    assert sides["rule"]["ies"] == pytest.approx(rule)
    assert json.loads(results.read_text())["metrics"]["ies"] == pytest.approx(whole["ies"])
    status, _, err = run(capsys, "masker", "row-sides", "--checkpoint", shipped, "--data", str(tmp_path))
    assert status == 2 and "is not a `commands build` folder" in err and len(err.strip().splitlines()) == 1


def test_a_bad_split_is_refused_before_any_data_loads(tmp_path, capsys, monkeypatch):
    """``masker row-sides --split``: a name no dataset holds is one line before the (default) data is read or
    built, so it costs nothing on a fresh cache."""
    from lgm_lite.commands.dataset import check_split_name
    from lgm_lite.masker import experiments

    assert [check_split_name(s) for s in ("test", "unseen0_test", "random3_dev")] == ["test", "unseen0_test",
                                                                                     "random3_dev"]
    monkeypatch.setattr(experiments, "dataset_folders", lambda *a, **k: pytest.fail("the data was read first"))
    status, _, err = run(capsys, "masker", "row-sides", "--checkpoint", str(tmp_path / "m"), "--split", "!?")
    assert status == 2 and err.strip().splitlines()[-1].startswith("error: unknown split '!?'; expected one of")
    with pytest.raises(DatasetError, match="unknown split 'fold7'"):
        check_split_name("fold7")
